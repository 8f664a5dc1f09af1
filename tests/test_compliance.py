"""The average pressure sets the compliance (D25): Fig 4's trends on the monolithic engine,
subjects S1-S5, under the default saturation reading, against the independent clip."""

import numpy as np
import pytest

from pmexo_fmu.studies.paper import FIG4_SUBJECTS
from pmexo_fmu.studies.sweep import Task, run_batch

PUSH = 30.0


@pytest.fixture(scope="module")
def fig4():
    tasks = []
    for p in (180, 270, 360):
        for s in FIG4_SUBJECTS:
            tasks.append(Task(f"{s}-{p}-relaxed", "compliance", {"subject": s, "p0_kpa": p}, engine="monolithic"))
            tasks.append(Task(f"{s}-{p}-push", "compliance", {"subject": s, "p0_kpa": p, "human": "obstruct",
                                                              "obstruct_torque_nm": PUSH}, engine="monolithic"))
    for s in FIG4_SUBJECTS:
        tasks.append(Task(f"clip-{s}-180-push", "compliance", {"subject": s, "p0_kpa": 180, "human": "obstruct",
                                                              "obstruct_torque_nm": PUSH, "saturation": "clip"},
                          engine="monolithic"))
    out = {o.name: o for o in run_batch(tasks, jobs=2)}
    assert all(o.status == "ok" for o in out.values()), [o.error for o in out.values() if o.status != "ok"]
    return out


def _mean(out, kind, p, key, pre=""):
    return float(np.mean([out[f"{pre}{s}-{p}-{kind}"].metrics[key] for s in FIG4_SUBJECTS]))


def test_accuracy_falls_with_the_average_pressure(fig4):
    rms = [_mean(fig4, "relaxed", p, "rms_error_deg") for p in (180, 270, 360)]
    assert rms[0] > rms[1] > rms[2]


def test_the_deviation_under_a_push_grows_as_the_pressure_falls(fig4):
    window = [_mean(fig4, "push", p, "window_rms_error_deg") for p in (180, 270, 360)]
    assert window[0] > window[1] > window[2]
    # at 180 kPa the subjects back-drive the joint much further (the paper's section IV)
    assert _mean(fig4, "push", 180, "window_max_error_deg") > 1.5 * _mean(fig4, "push", 360, "window_max_error_deg")


def test_the_average_pressure_is_regulated_while_the_subjects_push(fig4):
    """Within 20 kPa of 180 kPa in every subject's window, where the independent clip lets it
    rise by more than 60 kPa."""
    for s in FIG4_SUBJECTS:
        assert fig4[f"{s}-180-push"].metrics["window_max_pressure_deviation_kpa"] < 20.0, s
    assert max(fig4[f"clip-{s}-180-push"].metrics["window_max_pressure_excess_kpa"] for s in FIG4_SUBJECTS) > 60.0
