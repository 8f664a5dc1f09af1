"""The release of a push (D27): sigma1's robust gain sized by eq 43-49 for the strapped legs keeps
the knee from springing past its reference, TABLE I's literal gain does not; and the safety
metrics every run reports measure what happens after the release."""

import math

import numpy as np
import pytest

import pmexo_fmu as pm
from pmexo_fmu.errors import ParameterError, PmexoError, ScenarioError
from pmexo_fmu.runs.metrics import SAFE_OVERSHOOT_DEG, safety_metrics
from pmexo_fmu.components.sliding_mode_controller.model import HEAVIEST_LEG_J, MECHANISM_J, ControllerParams
from pmexo_fmu.components.human_torque.model import SUBJECTS, leg_segment
from pmexo_fmu.engines.monolithic import run_monolithic
from pmexo_fmu.system.scenarios import build
from pmexo_fmu.runs.metrics import run_metrics

PUSH = {"subject": "S4", "p0_kpa": 360, "obstruct_torque_nm": 30.0}


def _run(**overrides):
    setup = build("compliance", {**PUSH, **overrides})
    r = run_monolithic(setup)
    return setup, r, safety_metrics(r.columns, r.data, setup.metrics_start, setup.plant.valve.A_max)


@pytest.fixture(scope="module")
def relaxed():
    setup, r, _ = _run(human="relaxed")
    return run_metrics(setup, r)["window_end_overshoot_deg"]


def test_table_i_gain_springs_past_the_reference_after_the_release(relaxed):
    _, _, m = _run(human="obstruct", robust_gain="table")
    assert m["releases"] == 2
    assert m["release_overshoot_deg"] - relaxed > 15.0
    assert m["release_excess_speed_deg_s"] > m["reference_peak_speed_deg_s"]
    assert any("past its reference" in w for w in m["safety_warnings"])


def test_the_default_gain_keeps_the_release_within_the_bar(relaxed):
    setup, r, m = _run(human="obstruct")
    assert setup.controller.robust_gain == "eq49"
    assert m["release_overshoot_deg"] - relaxed <= SAFE_OVERSHOOT_DEG
    assert m["release_excess_speed_deg_s"] <= m["reference_peak_speed_deg_s"]
    assert m["valve_reversals_per_s"] <= 10.0
    assert m["safety_warnings"] == []
    # the push is still felt: the knee lags in the window (the compliance the paper reports)
    assert run_metrics(setup, r)["window_max_lag_deg"] > 3.0


def test_the_gain_factor_is_the_inverse_zeta_at_the_centre_of_the_range():
    """eq 43-44: the estimate at the geometric centre of the plants the gain serves; zeta1 = J/J_plant."""
    c = ControllerParams()
    assert c.gain_factor == pytest.approx(math.sqrt(MECHANISM_J * (MECHANISM_J + HEAVIEST_LEG_J)) / MECHANISM_J)
    assert c.gain_factor > 2.0  # a heavier plant needs more gain, never less
    assert ControllerParams(robust_gain="table").gain_factor == 1.0
    # the heaviest subject's leg, as the tables give it
    assert HEAVIEST_LEG_J == leg_segment(SUBJECTS["S1"]).inertia


def test_a_controller_modelling_the_leg_has_the_subjects_inertia_and_weight():
    setup = build("compliance", {**PUSH, "controller_leg": "subject"})
    leg = leg_segment(SUBJECTS["S4"])
    assert setup.controller.model.load.J == pytest.approx(MECHANISM_J + leg.inertia)
    assert setup.controller.model.load.J == setup.plant.load.J
    assert setup.controller.model.load.G == setup.plant.load.G
    assert setup.controller.J_plant_min < setup.controller.model.load.J < setup.controller.J_plant_max
    _, _, m = _run(human="obstruct", controller_leg="subject", robust_gain="table")
    assert m["release_overshoot_deg"] < SAFE_OVERSHOOT_DEG


@pytest.mark.parametrize("overrides, names", [
    ({"robust_gain": "eq50"}, "robust_gain"),
    ({"controller_leg": "subject", "subject": "none"}, "controller_leg"),
    ({"controller_leg": "leg"}, "controller_leg"),
])
def test_bad_readings_are_refused_by_name(overrides, names):
    with pytest.raises(ScenarioError, match=names):
        build("compliance", overrides)
    with pytest.raises(PmexoError, match=names):
        pm.run("compliance", engine="monolithic", set=overrides, stop_time=1.0)


@pytest.mark.parametrize("kw, name", [({"J_plant_min": -0.1}, "J_plant_min"), ({"J_plant_max": math.nan}, "J_plant_max"),
                                      ({"J_plant_min": 0.5, "J_plant_max": 0.3}, "J_plant_max"),
                                      ({"k1": -1.0}, "k1"), ({"robust_gain": "EQ49"}, "robust_gain")])
def test_bad_gain_parameters_are_refused_by_name(kw, name):
    with pytest.raises(ParameterError, match=name):
        ControllerParams(**kw)


def _synthetic(before_deg: float, after_deg: float):
    """Two seconds at 100 Hz: a push from 0.5 to 1.0 s released at 1.0 s; the error bumps by
    ``before_deg`` inside the push and by ``after_deg`` 0.3 s after the release."""
    t = np.arange(0.0, 2.5, 0.01)
    tau = np.where((t >= 0.5) & (t < 1.0), -30.0, 0.0)
    e = np.zeros_like(t)
    e[np.argmin(abs(t - 0.8))] = math.radians(before_deg)
    e[np.argmin(abs(t - 1.3))] = math.radians(after_deg)
    ref = 0.5 + 0.0 * t
    cols = ("time", "knee.theta", "knee.dtheta", "reference.theta_ref", "reference.dtheta_ref", "human.tau_h",
            "controller.A_F", "controller.A_E")
    a = 2.84e-5 * np.where(np.arange(t.size) % 2 == 0, 0.5, -0.5)  # a reversal every row on the flexor valve
    data = np.column_stack([t, ref + e, 0.0 * t, ref, 0.0 * t + 1.0, tau, a, 0.01 * 2.84e-5 * np.sign(a)])
    return cols, data


def test_the_overshoot_is_measured_after_the_release_not_before():
    m = safety_metrics(*_synthetic(3.0, 8.0))
    assert m["releases"] == 1
    assert m["release_overshoot_deg"] == pytest.approx(8.0)
    m = safety_metrics(*_synthetic(9.0, 2.0))
    assert m["release_overshoot_deg"] == pytest.approx(2.0)


def test_valve_reversals_count_only_swings_across_the_band():
    m = safety_metrics(*_synthetic(0.0, 0.0))
    assert m["flexor_valve_reversals_per_s"] == pytest.approx((250 - 1) / 2.49)
    assert m["extensor_valve_reversals_per_s"] == 0.0  # inside eq 51's +-2 % band: the valve's null
    assert any("flexor valve reversed" in w for w in m["safety_warnings"])


def test_a_run_with_no_push_reports_no_release():
    m = safety_metrics(*_synthetic(0.0, 0.0)[:1], _synthetic(0.0, 0.0)[1] * np.array([1, 1, 1, 1, 1, 0, 1, 1]))
    assert m["releases"] == 0 and m["release_overshoot_deg"] is None


def test_the_window_metrics_read_exactly_the_window_s_samples():
    """A trace whose error is +2 deg on the obstruction window's samples (60-72 % of each cycle) and
    -1 deg elsewhere: the window's metrics see only the +2, wherever the window starts, and the
    release's baseline starts where the torque starts to fall."""
    from pmexo_fmu.runs.metrics import window_mask

    setup = build("compliance", {"human": "obstruct"})
    t = np.round(np.arange(0.0, setup.stop_time + 1e-9, setup.controller.period), 12)
    inside = window_mask(t, setup)
    phase = np.round((t * setup.human.frequency) % 1.0, 9)
    assert np.array_equal(inside, (phase >= 0.60) & (phase <= 0.72))
    assert inside.sum() == 3 * 61  # 0.6 s of each 5 s cycle at 100 Hz, both ends included
    err = np.where(inside, math.radians(2.0), math.radians(-1.0))
    ref = 0.3 + 0.0 * t
    result = {"time": t, "knee.theta": ref + err, "reference.theta_ref": ref,
              "muscle_pressure.P_F": 360e3 + 0.0 * t, "muscle_pressure.P_E": 360e3 + 0.0 * t,
              "reference.P0_ref": 360e3 + 0.0 * t}
    m = run_metrics(setup, result)
    assert m["window_mean_error_deg"] == pytest.approx(2.0)
    assert m["window_rms_error_deg"] == pytest.approx(2.0)
    assert m["window_max_lag_deg"] == pytest.approx(-2.0)  # never behind: the error is +2 throughout
    # from the start of the torque's fall (0.72 - 0.02 of the cycle), inside the window: +2
    assert m["window_end_overshoot_deg"] == pytest.approx(2.0)


def test_the_window_pressure_metrics_use_the_set_point_the_controller_received():
    """With the GaitAssessment module on (D24), the controller's set point is the module's, not the
    reference's: the average pressure is measured against that."""
    from orchestration.run import RunResult
    from pmexo_fmu.system.loop import columns_for

    setup = build("assist", {"assessment": "on", "human": "obstruct"})
    cols = columns_for(setup)
    t = np.round(np.arange(0.0, 20.0 + 1e-9, 0.01), 12)
    data = np.zeros((t.size, len(cols)))
    data[:, 0] = t
    c = {n: i for i, n in enumerate(cols)}
    data[:, c["muscle_pressure.P_F"]] = data[:, c["muscle_pressure.P_E"]] = 250e3
    data[:, c["reference.P0_ref"]] = 180e3  # what the schedule says
    data[:, c["assessment.P0_ref"]] = 245e3  # what the controller received
    m = run_metrics(setup, RunResult(cols, data, 0.0))
    assert m["window_max_pressure_deviation_kpa"] == pytest.approx(5.0)


def test_a_run_that_ends_on_a_set_point_step_measures_no_zero_length_segment():
    """gait cut at 10 s ends on the 200 -> 320 kPa step: the 320 kPa level is too short to measure
    (no RMS, max or rise), and its one instant, the step itself, is no pressure error of the run."""
    from pmexo_fmu.runs.metrics import tracking_metrics

    setup = build("gait", stop_time=10.0)
    r = run_monolithic(setup)
    m = tracking_metrics(r.columns, r.data, setup.metrics_start, setup.schedule.levels, setup.controller.period)
    first, last = m["segments"]
    assert last == {"start_s": 10.0, "end_s": 10.0, "p0_kpa": 320.0, "too_short": True}
    assert first["rms_error_deg"] == pytest.approx(m["rms_error_deg"])
    assert m["max_pressure_error_kpa"] < 10.0  # the 120 kPa step at the last instant is not counted
    one = tracking_metrics(r.columns, r.data[:1], 0.0, setup.schedule.levels, setup.controller.period)
    assert one["too_short"] and "rms_error_deg" not in one
