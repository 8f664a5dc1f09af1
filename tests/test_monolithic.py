"""The monolithic reference engine: closed-loop behaviour, integration accuracy,
determinism and failures."""

import dataclasses
import json
import math

import numpy as np
import pytest

from orchestration.errors import SimulationError
from pmexo_fmu.errors import ScenarioError
from pmexo_fmu.engines.monolithic import run_monolithic
from pmexo_fmu.runs.metrics import tracking_metrics
from pmexo_fmu.runs.results import read_results
from pmexo_fmu.runs.runner import run_scenario
from pmexo_fmu.system.scenarios import build


def _metrics(setup, result):
    return tracking_metrics(result.columns, result.data, setup.metrics_start, setup.schedule.levels)


@pytest.mark.parametrize("p0, bound", [(360, 0.3), (270, 0.3)])
def test_tracks_on_the_nominal_plant(p0, bound):
    """Plant = the controller's model (the mechanism alone, continuous K): tight tracking."""
    s = build("compliance", {"subject": "none", "k_switch": "continuous", "p0_kpa": p0})
    m = _metrics(s, run_monolithic(s))
    assert m["rms_error_deg"] < bound
    assert m["rms_pressure_error_kpa"] < 0.5


@pytest.mark.parametrize("p0", [360, 270])
def test_tracks_a_strapped_leg_with_measured_acceleration(p0):
    s = build("compliance", {"subject": "fig3", "acceleration": "measured", "p0_kpa": p0})
    m = _metrics(s, run_monolithic(s))
    assert m["rms_error_deg"] < 2.5
    assert m["max_error_deg"] < 6.0


def test_at_180_kpa_the_pressure_is_kept_and_the_tracking_gives():
    """At 180 kPa the law asks more than the valves give in parts of every cycle. The default
    reading keeps sigma2 (D25): the average pressure stays within a few kPa of its set point
    and the tracking gives (about 3 deg RMS); the independent clip keeps the tracking (about
    1.3 deg) and lets the average pressure leave its set point by about 30 kPa."""
    m = {}
    for sat in ("pressure", "clip"):
        s = build("compliance", {"subject": "fig3", "acceleration": "measured", "p0_kpa": 180, "saturation": sat})
        m[sat] = _metrics(s, run_monolithic(s))
    assert m["pressure"]["max_pressure_error_kpa"] < 5.0 < 20.0 < m["clip"]["max_pressure_error_kpa"]
    assert m["clip"]["rms_error_deg"] < 2.0 < m["pressure"]["rms_error_deg"] < 4.0


def test_model_acceleration_yields_under_the_unmodelled_leg():
    """With theta'' from TABLE I's model, the closed loop's stiffness is ~J lam^2
    (D18): the leg's unmodelled weight pulls the knee short of the
    reference, and a larger lam stiffens it."""
    s8 = build("compliance", {"subject": "fig3", "p0_kpa": 360, "acceleration": "model"})
    r8 = run_monolithic(s8)
    m8 = _metrics(s8, r8)
    m16 = _metrics(*(lambda s: (s, run_monolithic(s)))(build("compliance", {"subject": "fig3", "p0_kpa": 360, "lam": 16, "acceleration": "model"})))
    assert m8["rms_error_deg"] > 5.0
    err = r8["knee.theta"] - r8["reference.theta_ref"]
    assert np.mean(err) < 0  # short of the reference: the leg's weight wins
    assert m16["rms_error_deg"] < 0.7 * m8["rms_error_deg"]


def test_pressure_steps_rise_at_k2_without_overshoot():
    s = build("gait", {"k_switch": "continuous"})  # Fig 3's subject strapped in, as the paper runs it
    r = run_monolithic(s)
    m = _metrics(s, r)
    seg = {round(x["p0_kpa"]): x for x in m["segments"]}
    # 200 -> 320 kPa at the robust gain's rate k2 = 50 kPa/s: 10-90 % in 0.8 * 120 / 50 s
    assert seg[320]["rise_time_s"] == pytest.approx(0.8 * 120 / 50, rel=0.15)
    for p in (320, 360):
        assert seg[p]["overshoot_kpa"] < 3.0
    t = r["time"]
    p_avg = 0.5 * (r["muscle_pressure.P_F"] + r["muscle_pressure.P_E"])
    for t_end, p in ((10, 200e3), (20, 320e3), (30, 360e3)):
        late = (t > t_end - 3) & (t < t_end)
        assert np.max(np.abs(p_avg[late] - p)) < 3e3


def test_rk4_agrees_with_a_tight_solve_ivp():
    s = build("gait", {"k_switch": "continuous"}, stop_time=5.0)  # Fig 3's subject, the default gain (D27)
    ref = run_monolithic(s, integrator="solve_ivp", rtol=1e-10)
    d1 = np.degrees(np.max(np.abs(run_monolithic(s, step=1e-3)["knee.theta"] - ref["knee.theta"])))
    d2 = np.degrees(np.max(np.abs(run_monolithic(s, step=2e-3)["knee.theta"] - ref["knee.theta"])))
    assert d1 < 2e-4  # D19: ~1e-5 deg in the smooth configuration
    assert d2 > d1


def test_rk4_with_the_paper_k_jump_stays_close():
    s = build("gait", {"subject": "none"}, stop_time=5.0)
    ref = run_monolithic(s, integrator="solve_ivp", rtol=1e-10)
    d = np.degrees(np.max(np.abs(run_monolithic(s)["knee.theta"] - ref["knee.theta"])))
    assert d < 0.1


def test_run_writes_identical_files_for_identical_inputs(tmp_path):
    a = run_scenario("gait", str(tmp_path / "a"), stop_time=2.0, figure=False, engine="monolithic")
    b = run_scenario("gait", str(tmp_path / "b"), stop_time=2.0, figure=False, engine="monolithic")
    assert (tmp_path / "a" / "results.csv").read_bytes() == (tmp_path / "b" / "results.csv").read_bytes()
    assert a["rms_error_deg"] == b["rms_error_deg"]
    cols, data = read_results(str(tmp_path / "a" / "results.csv"))
    assert cols[0] == "time" and "knee.theta" in cols and data.shape == (201, len(cols))
    assert data[-1, 0] == pytest.approx(2.0)


class _FailingHuman:
    """A human torque that turns non-finite at 0.5 s."""

    def __init__(self, base):
        self.base = base

    def __call__(self, t):
        return math.nan if t >= 0.5 else self.base(t)


def test_a_non_finite_signal_stops_the_run_and_keeps_what_was_recorded(tmp_path, monkeypatch):
    import pmexo_fmu.runs.runner as runner

    real_build = runner.build
    monkeypatch.setattr(runner, "build", lambda *a, **k: dataclasses.replace(
        real_build(*a, **k), human=_FailingHuman(real_build(*a, **k).human)))
    with pytest.raises(SimulationError, match=r"human\.tau_h = nan at t = 0\.5 s: input is not finite") as info:
        run_scenario("gait", str(tmp_path), stop_time=2.0, engine="monolithic")
    assert (info.value.component, info.value.variable, info.value.time) == ("human", "tau_h", 0.5)
    # the last RK4 stage of [0.49, 0.5] met the bad input: rows 0 .. 0.49 s are on disk
    cols, data = read_results(str(tmp_path / "results.csv"))
    assert data.shape[0] == 50 and data[-1, 0] == pytest.approx(0.49)
    assert np.all(np.isfinite(data))
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "failed" and "human.tau_h" in summary["error"] and summary["rows_recorded"] == 50


def test_a_state_that_turns_non_finite_is_named(monkeypatch):
    import pmexo_fmu.system.loop as loop

    real, calls = loop.pressure_rates, []

    def bad(*a):  # the pressure stage's law turns the extensor's rate infinite after its 4000th evaluation
        calls.append(1)
        dP_F, dP_E = real(*a)
        return dP_F, (math.inf if len(calls) > 4000 else dP_E)

    monkeypatch.setattr(loop, "pressure_rates", bad)
    with pytest.raises(SimulationError, match=r"muscle_pressure\.P_E = inf at t = 0\.\d+ s: became non-finite during "
                                              r"the step") as info:
        run_monolithic(build("gait", stop_time=5.0))
    # named at the start of the interval whose RK4 stage met it: 4000 evaluations are about 0.8 s of 1 ms steps
    assert 0.5 < info.value.time < 1.0 and (info.value.component, info.value.variable) == ("muscle_pressure", "P_E")


def test_a_pressure_outside_the_model_is_named(monkeypatch):
    s = build("gait", stop_time=1.0)
    s = dataclasses.replace(s, initial_state=s.initial_state._replace(P_F=-150e3))
    # the state's own bound (D26) names it before the valve's law would
    with pytest.raises(SimulationError, match=r"muscle_pressure\.P_F = -150000.0 at t = 0 s: a muscle pressure must "
                                              r"lie between -100 kPa gauge \(1 kPa above vacuum\)"):
        run_monolithic(s)


@pytest.mark.parametrize("kwargs, match", [
    ({"step": 0.003}, "not a whole multiple of the integration step"),
    ({"step": 0.0}, "must be > 0"),
    ({"step": -1e-3}, "must be > 0"),
    ({"integrator": "euler"}, "unknown integrator"),
])
def test_bad_engine_settings_are_refused(kwargs, match):
    with pytest.raises(ScenarioError, match=match):
        run_monolithic(build("gait", stop_time=1.0), **kwargs)


def test_stop_time_must_fit_the_controller_period():
    with pytest.raises(ScenarioError, match="stop time = 1.005 s is not a whole multiple of the controller period"):
        run_monolithic(build("gait", stop_time=1.005))
