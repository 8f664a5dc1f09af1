"""The GaitAssessment law (D24) against hand-computed steps, its bounds and rate limit,
the active subject, and the module in both engines."""

import math

import numpy as np
import pytest

from pmexo_fmu.errors import ModelDomainError, ParameterError, ScenarioError
from pmexo_fmu.components.gait_assessment.model import AssessmentParams, assess
from pmexo_fmu.components.gait_reference.model import GaitReference
from pmexo_fmu.components.human_torque.model import HumanTorque
from pmexo_fmu.system.scenarios import build

# 0.25 Hz at 100 Hz: 400 samples per gait cycle
P = AssessmentParams(frequency=0.25, P_start=300e3)
DEG = math.radians(1.0)


def _run(p, errors):
    state, out = None, []
    for e in errors:
        o, state = assess(state, 0.4 + e, 0.4, p)
        out.append(o)
    return out


def test_error_above_threshold_raises_the_set_point_at_its_rate_limit():
    n = P.samples_per_cycle
    assert n == 400
    out = _run(P, [2.0 * DEG] * (3 * n))  # a steady 2 deg error: 1 deg above the tolerance
    # first cycle: the set point holds at P_start; the target is computed at its last sample
    assert all(o.P0 == 300e3 and o.dP0 == 0.0 for o in out[:n - 1])
    target = 180e3 + 0.9 * (300e3 - 180e3) + 90e3 * 1.0  # = 378 kPa, clamped at P_max
    assert out[n - 1].target == 360e3 and target > 360e3
    assert out[n - 1].rms == pytest.approx(2.0 * DEG, rel=1e-12)
    # then it rises at 10 kPa/s, i.e. 100 Pa per 10 ms sample, and stops at P_max
    assert out[n - 1].dP0 == pytest.approx(10e3, rel=1e-12)
    for k in range(n, n + 600):
        assert out[k].P0 == pytest.approx(min(360e3, 300e3 + 100.0 * (k - n + 1)), rel=1e-12)
    assert out[n + 598].P0 < 360e3 and out[n + 599].P0 == 360e3 and out[n + 599].dP0 == 0.0
    assert max(o.P0 for o in out) == 360e3


def test_error_below_threshold_forgets_towards_the_lowest_set_point():
    n = P.samples_per_cycle
    out = _run(P, [0.5 * DEG] * (40 * n))  # always below the 1 deg tolerance
    t1 = 180e3 + 0.9 * (300e3 - 180e3)  # 288 kPa
    assert out[n - 1].target == pytest.approx(t1, rel=1e-12)
    assert out[n - 1].dP0 == pytest.approx(-10e3, rel=1e-12)
    assert out[2 * n - 1].target == pytest.approx(180e3 + 0.9 * (t1 - 180e3), rel=1e-12)
    assert min(o.P0 for o in out) >= 180e3
    assert out[-1].target == pytest.approx(180e3 + 120e3 * 0.9 ** 40, rel=1e-9)
    # the rate limit holds throughout
    steps = np.diff([o.P0 for o in out])
    assert np.max(np.abs(steps)) <= 100.0 + 1e-9


def test_a_mixed_cycle_uses_its_rms_and_the_bounds_hold_for_any_error():
    n = P.samples_per_cycle
    errs = [3.0 * DEG] * (n // 2) + [1.0 * DEG] * (n // 2)
    out = _run(P, errs)
    rms = math.sqrt((9.0 + 1.0) / 2.0) * DEG
    expected = 180e3 + 0.9 * 120e3 + 90e3 * (rms / DEG - 1.0)
    assert out[-1].target == pytest.approx(min(360e3, expected), rel=1e-12)
    huge = _run(AssessmentParams(frequency=0.25, gain=1e12), [0.5] * (3 * n))
    assert all(180e3 <= o.P0 <= 360e3 and 180e3 <= o.target <= 360e3 for o in huge)


def test_bad_parameters_and_inputs_are_refused_by_name():
    with pytest.raises(ParameterError, match=r"GaitAssessment.P_start = 400000.0"):
        AssessmentParams(P_start=400e3)
    with pytest.raises(ParameterError, match="GaitAssessment.forgetting"):
        AssessmentParams(forgetting=1.5)
    with pytest.raises(ParameterError, match="GaitAssessment.frequency"):
        AssessmentParams(frequency=0.3)  # 333.3 samples per cycle
    with pytest.raises(ModelDomainError, match="GaitAssessment"):
        assess(None, float("nan"), 0.4, P)
    with pytest.raises(ScenarioError, match="assist.*P_start"):
        build("assist", {"p0_kpa": 100.0})


def test_the_active_subject_carries_their_leg_along_the_reference():
    ref = GaitReference.fit(0.2)
    h = HumanTorque(active_gain=0.8, active_start=10.0, active_end=30.0, leg_inertia=0.3, leg_gravity=7.0,
                    frequency=0.2)
    assert h(5.0) == 0.0 and h(10.0) == 0.0
    r = ref(40.0)
    assert h(40.0) == pytest.approx(0.8 * (0.3 * r.ddtheta + 7.0 * math.sin(r.theta)), rel=1e-12)
    r = ref(20.0)
    assert h(20.0) == pytest.approx(0.4 * (0.3 * r.ddtheta + 7.0 * math.sin(r.theta)), rel=1e-12)  # half-way


def test_the_module_in_both_engines(fmu_dir):
    """The GaitAssessment FMU in the co-simulation sets the set point as the model's law
    does in the monolithic engine, within the coupling error."""
    from pmexo_fmu.engines.cosim import run_cosim
    from pmexo_fmu.engines.monolithic import run_monolithic

    setup = build("assist", {"active_start_cycles": 0.0, "active_end_cycles": 1.0}, stop_time=15.0)
    c = run_cosim(setup, str(fmu_dir), build=False)
    m = run_monolithic(setup)
    assert c.columns == m.columns and "assessment.P0_ref" in c.columns
    # the controller gets the assessment's set point, which moves (an active subject: assistance falls)
    assert m["assessment.P0_ref"][-1] < 360e3 - 5e3
    # the same set point sample for sample (read before or after the inputs of a sample, it is
    # that sample's: one sample late would be one rate-limit step, 100 Pa, off)
    assert np.max(np.abs(c["assessment.P0_ref"] - m["assessment.P0_ref"])) < 1.0
    assert np.max(np.abs(c["assessment.dP0_ref"] - m["assessment.dP0_ref"])) < 1.0
    assert np.max(np.abs(np.diff(c["assessment.P0_ref"]))) <= 100.0 + 1e-6
    # the fixed set point stays where it is
    f = run_monolithic(build("assist", {"assessment": "off"}, stop_time=10.0))
    assert "assessment.P0_ref" not in f.columns and np.all(f["reference.P0_ref"] == 360e3)
