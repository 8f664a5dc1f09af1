"""The co-simulation master: validation, exchange semantics, agreement with the
monolithic engine, determinism, time events and faults."""

import dataclasses
import json

import numpy as np
import pytest

from orchestration.errors import CosimError, OrchestrationError, SimulationError, SystemDefinitionError
from orchestration.master import Execution, Observer, TimeEvent
from orchestration.run import run_system
from pmexo_fmu.engines.cosim import run_cosim
from pmexo_fmu.engines.cosim import StepSizes, scenario_system
from orchestration.system import Component, Connection, Experiment, System, check_system
from pmexo_fmu.errors import PmexoError
from pmexo_fmu.engines.monolithic import run_monolithic
from pmexo_fmu.runs.results import read_results
from pmexo_fmu.runs.runner import run_scenario
from pmexo_fmu.system.scenarios import build


def gait_system(fmu_dir, stop=1.0, **overrides):
    return scenario_system(build("gait", overrides, stop), str(fmu_dir))


def test_gauss_seidel_agrees_with_the_monolithic_engine(fmu_dir):
    """The acceptance of the default steps: knee-angle RMS difference <= 0.1 deg and
    RMS tracking errors within 5 % of each other, over the whole of ``pmexo run gait``
    (30 s, both pressure steps). Most of the difference is made where both pressures
    cross K(P)'s 2-bar jump (D3), which the two engines resolve up to a step apart."""
    setup = build("gait")
    mono = run_monolithic(setup)
    cos = run_cosim(setup, str(fmu_dir), build=False)
    assert cos.columns == mono.columns and cos.data.shape == mono.data.shape
    np.testing.assert_allclose(cos["time"], mono["time"], rtol=0, atol=1e-12)
    d = np.degrees(cos["knee.theta"] - mono["knee.theta"])
    assert np.sqrt(np.mean(d ** 2)) <= 0.1
    rms = lambda r: np.sqrt(np.mean(np.degrees(r["knee.theta"] - r["reference.theta_ref"]) ** 2))
    assert abs(rms(cos) - rms(mono)) <= 0.05 * rms(mono)
    p = lambda r: 0.5 * (r["muscle_pressure.P_F"] + r["muscle_pressure.P_E"])
    assert np.max(np.abs(p(cos) - p(mono))) < 5e3


def test_both_engines_start_from_the_same_first_command(fmu_dir):
    """At t = 0 the acceleration sensor reads the knee's acceleration under the start's torque in
    both engines (KneeLoad's ddtheta_start): the master's second initialization pass, which
    brings the controller's first command to the valves and so changes the muscles' flow
    directions, leaves it unchanged, and the first command is the monolithic engine's."""
    setup = build("gait", stop_time=0.05)
    mono = run_monolithic(setup)
    cos = run_cosim(setup, str(fmu_dir), build=False)
    for col in ("sensors.ddtheta_meas", "controller.A_F", "controller.A_E", "controller.sigma1"):
        assert cos[col][0] == pytest.approx(mono[col][0], rel=1e-12, abs=1e-15), col
    assert cos["sensors.ddtheta_meas"][0] != 0.0


def test_cosim_converges_to_the_monolithic_engine_at_first_order(fmu_dir):
    """Before any discrete switch of the model (the continuous K), halving the steps halves the
    difference, down to the finest step: no difference of the two engines at the start outweighs
    the step's error (docs/cosimulation.md)."""
    setup = build("gait", {"k_switch": "continuous"}, stop_time=2.0)
    ref = run_monolithic(setup, integrator="solve_ivp", rtol=1e-10)
    errs = []
    for h in (1e-3, 5e-4, 2.5e-4):
        res = run_cosim(setup, str(fmu_dir), StepSizes(h, h), build=False)
        errs.append(np.max(np.abs(res["knee.theta"] - ref["knee.theta"])))
    orders = np.log(np.array(errs[:-1]) / np.array(errs[1:])) / np.log(2)
    assert np.all((0.9 < orders) & (orders < 1.1)), orders
    assert np.degrees(errs[-1]) < 0.002


def test_controller_samples_at_100_hz_and_acts_without_delay(fmu_dir):
    """Recorded every base tick: the command changes only at 10 ms multiples, and the
    valve applies it at the same instant (Gauss-Seidel) or one controller period later (Jacobi)."""
    system = gait_system(fmu_dir, stop=0.2)
    sig = ["controller.A_F", "valve.A_F_eff"]
    gs, _ = run_system(system, "gauss-seidel", sig)
    jc, _ = run_system(gait_system(fmu_dir, stop=0.2), "jacobi", sig)
    t = gs["time"]
    a = gs["controller.A_F"]
    changes = t[1:][np.diff(a) != 0]
    assert len(changes) > 5
    assert np.allclose(np.round(changes / 0.01) * 0.01, changes, atol=1e-12)
    assert np.array_equal(gs["valve.A_F_eff"], a)  # same instant
    # Jacobi (libcosim): a component's outputs are published when its step ends. The
    # command computed from the plant at 10 ms is published at 20 ms, transferred then,
    # and the valve's step from 20 ms publishes at 21 ms: one controller period late.
    k = 10
    assert jc["controller.A_F"][2 * k] != jc["controller.A_F"][2 * k - 1]
    assert np.array_equal(jc["valve.A_F_eff"][2 * k + 1:3 * k + 1], np.full(k, jc["controller.A_F"][2 * k]))
    assert jc["valve.A_F_eff"][2 * k] == jc["controller.A_F"][2 * k - 1]


def test_jacobi_time_events_act_like_gauss_seidel_ones(fmu_dir, probe_fmu):
    """An override at t is seen by the component stepping from t, and a reset restores the
    start value, in both algorithms."""
    def system():
        return System("ev", [Component("p", probe_fmu, 1e-3)], [], Experiment(0.0, 0.01, 1e-3))

    ev = [TimeEvent(0.003, "p.u", "override", 3.0), TimeEvent(0.006, "p.u", "reset")]
    gs, _ = run_system(system(), "gauss-seidel", ["p.y"], events=ev)
    jc, _ = run_system(system(), "jacobi", ["p.y"], events=ev)
    assert list(gs["p.y"]) == [0, 0, 0, 6, 6, 6, 0, 0, 0, 0, 0]
    # Jacobi publishes y after the step that used u: one tick later, and back to 0 after the reset
    assert list(jc["p.y"]) == [0, 0, 0, 0, 6, 6, 6, 0, 0, 0, 0]


def test_a_slow_component_may_not_step_past_the_stop_time(fmu_dir):
    system = gait_system(fmu_dir, stop=1.0)
    system.experiment.stop = 1.005
    with pytest.raises(SystemDefinitionError, match="component 'controller': the duration 1.005 s is not a whole "
                                                    "multiple of its step 0.01 s"):
        check_system(system)


def test_identical_runs_give_identical_files(fmu_dir, tmp_path):
    kw = dict(stop_time=1.0, figure=False, fmu_dir=str(fmu_dir))
    run_scenario("gait", str(tmp_path / "a"), **kw)
    run_scenario("gait", str(tmp_path / "b"), **kw)
    assert (tmp_path / "a" / "results.csv").read_bytes() == (tmp_path / "b" / "results.csv").read_bytes()


def test_run_scenario_cosim_writes_the_same_files_as_monolithic(fmu_dir, tmp_path):
    s = run_scenario("compliance", str(tmp_path), {"human": "obstruct"}, stop_time=6.0, fmu_dir=str(fmu_dir))
    assert s["engine"] == "cosim" and s["algorithm"] == "gauss-seidel"
    assert s["step_sizes_s"] == {"pneumatics": 1e-3, "mechanics": 1e-3, "sensors": 1e-3, "controller": 0.01,
                                 "base": 1e-3}
    cols, data = read_results(str(tmp_path / "results.csv"))
    assert cols[0] == "time" and "knee.theta" in cols and data.shape[0] == 601
    assert np.min(data[:, cols.index("human.tau_h")]) == pytest.approx(-15.0)
    assert (tmp_path / "tracking.png").exists()


# -- validation --------------------------------------------------------------------------------

def _with(system, **changes):
    return dataclasses.replace(system, **changes)


def test_validation_errors_name_what_is_wrong(fmu_dir, probe_fmu):
    base = gait_system(fmu_dir)
    extra_connection = [
        (Connection("valve.mdot_X", "knee.tau_h"), "component 'valve' has no variable 'mdot_X'"),
        (Connection("pump.out", "knee.tau_h"), "unknown component 'pump'"),
        (Connection("knee.tau", "valve.P_F"), "source has causality 'input', not 'output'"),
        (Connection("human.tau_h", "knee.theta"), "target has causality 'output', not 'input'"),
        (Connection("human.tau_h", "muscle_force.P_F"),
         "input muscle_force.P_F is driven twice: by muscle_pressure.P_F and by human.tau_h"),
        (Connection("human.tau_h", "valve.P_F"), "unit 'N.m' does not match 'Pa'"),
    ]
    cases = [(_with(base, connections=base.connections + [c]), m) for c, m in extra_connection]
    probe = Component("probe", probe_fmu, 1e-3)
    cases.append((_with(base, components=base.components + [probe],
                        connections=base.connections + [Connection("probe.count", "probe.u")]),
                  "type Integer does not match Real"))
    comps = [dataclasses.replace(c, step=1.5e-3) if c.name == "knee" else c for c in base.components]
    cases.append((_with(base, components=comps), "component 'knee': step size 0.0015 s is not a whole multiple"))
    comps = [dataclasses.replace(c, parameters={"J_typo": 1.0}) if c.name == "knee" else c for c in base.components]
    cases.append((_with(base, components=comps), "component 'knee': no variable 'J_typo' to set"))
    comps = [dataclasses.replace(c, parameters={"theta": 1.0}) if c.name == "knee" else c for c in base.components]
    cases.append((_with(base, components=comps), "'theta' has causality 'output' and cannot be set"))
    comps = [dataclasses.replace(c, fmu="/nowhere/KneeLoad.fmu") if c.name == "knee" else c for c in base.components]
    cases.append((_with(base, components=comps), "FMU file '/nowhere/KneeLoad.fmu' does not exist"))
    cases.append((_with(base, experiment=Experiment(0.0, 1.0005, 1e-3)), "is not a whole multiple of the base step"))
    cases.append((_with(base, components=base.components + [base.components[0]]), "defined twice"))
    for system, message in cases:
        with pytest.raises(SystemDefinitionError) as info:
            check_system(system)
        assert any(message in p for p in info.value.problems), (message, info.value.problems)


def test_an_algebraic_loop_is_named(fmu_dir):
    base = gait_system(fmu_dir)
    conns = [Connection("knee.ddtheta", "controller.ddtheta") if c.target == "controller.ddtheta" else c
             for c in base.connections]
    with pytest.raises(SystemDefinitionError, match="algebraic loop") as info:
        check_system(_with(base, connections=conns))
    cycle = info.value.problems[0]
    for node in ("controller.A_F", "valve.A_F", "valve.mdot_F", "muscle_force.tau", "knee.ddtheta",
                 "controller.ddtheta"):
        assert node in cycle


def test_an_unconnected_input_is_a_warning(fmu_dir):
    base = gait_system(fmu_dir)
    conns = [c for c in base.connections if c.target != "knee.tau_h"]
    warnings = check_system(_with(base, connections=conns))
    assert warnings == ["input knee.tau_h is not connected: it keeps its start value"]


def test_a_foreign_fmu_without_declared_dependencies_is_ordered_conservatively(fmu_dir, probe_fmu):
    """The probe declares no dependencies: y is taken to depend on every input, and
    feedthrough resolves at the same instant."""
    system = System("probe", [Component("h", str(fmu_dir / "HumanTorque.fmu"), 1e-3, {"obstruct": True}),
                              Component("p", probe_fmu, 1e-3)],
                    [Connection("h.tau_h", "p.u", factor=-1.0, offset=1.0)], Experiment(0.0, 3.5, 1e-3))
    res, warnings = run_system(system)
    assert warnings == ["input p.flag is not connected: it keeps its start value"]
    np.testing.assert_allclose(res["p.y"], 2.0 * (1.0 - res["h.tau_h"]), rtol=1e-15)
    assert res["p.count"][-1] == 3500


# -- time events --------------------------------------------------------------------------------

def test_time_events_override_bias_and_reset_an_input(fmu_dir):
    system = gait_system(fmu_dir, stop=1.5)
    base, _ = run_system(system, signals=["knee.theta", "human.tau_h"])
    ev = [TimeEvent(0.5, "knee.tau_h", "override", -8.0), TimeEvent(0.8, "knee.tau_h", "reset"),
          TimeEvent(1.0, "knee.tau_h", "bias", 4.0)]
    mod, _ = run_system(gait_system(fmu_dir, stop=1.5), signals=["knee.theta", "human.tau_h"], events=ev)
    t = base["time"]
    before = t <= 0.5
    assert np.array_equal(base["knee.theta"][before], mod["knee.theta"][before])
    assert mod["knee.theta"][np.searchsorted(t, 0.8)] < base["knee.theta"][np.searchsorted(t, 0.8)] - 1e-3
    assert np.array_equal(mod["human.tau_h"], base["human.tau_h"])  # the source is untouched
    with pytest.raises(OrchestrationError, match="not an input"):
        Execution(gait_system(fmu_dir), events=[TimeEvent(0.1, "knee.theta", "override", 1.0)])


# -- faults -------------------------------------------------------------------------------------

class _Spy(Observer):
    def __init__(self, stop_at=None):
        self.stop_at = stop_at
        self.execution = None

    def start(self, execution):
        self.execution = execution

    def observe(self, tick, t, values):
        if self.stop_at is not None and t >= self.stop_at:
            raise KeyboardInterrupt


def _probe_system(probe_fmu, fmu_dir, **params):
    return System("probe", [Component("h", str(fmu_dir / "HumanTorque.fmu"), 1e-3),
                            Component("p", probe_fmu, 1e-3, params)],
                  [Connection("h.tau_h", "p.u")], Experiment(0.0, 1.0, 1e-3))


@pytest.mark.parametrize("params, error, match", [
    ({"nan_at": 0.25}, SimulationError, r"p\.y = nan at t = 0\.25 s: output is not finite"),
    ({"discard_at": 0.5}, CosimError, r"p: fmi2DoStep at t = 0\.5 s returned discard: probe discards"),
    ({"raise_at": 0.4}, CosimError, r"p: fmi2DoStep at t = 0\.4 s returned fatal"),
])
def test_fmu_faults_stop_the_run_with_a_clear_message_and_free_everything(fmu_dir, probe_fmu, params,
                                                                           error, match):
    spy = _Spy()
    ex = Execution(_probe_system(probe_fmu, fmu_dir, **params), observers=[spy])
    with pytest.raises(error, match=match) as info:
        ex.run()
    assert info.value.component == "p"
    if error is CosimError:  # the function and the status in their own fields, not in a variable's
        assert info.value.function == "fmi2DoStep" and info.value.status in ("discard", "fatal")
    assert all(inst._freed for inst in ex.instances.values())


def test_a_parameter_outside_its_declared_range_is_refused_before_any_instance(fmu_dir):
    system = gait_system(fmu_dir)
    system.component("knee").parameters["J"] = -1.0
    with pytest.raises(SystemDefinitionError, match=r"component 'knee': 'J' = -1\.0 is below its min 0\.0"):
        Execution(system)  # checked as the execution is made: no FMU instantiated


def test_a_bad_parameter_inside_its_declared_range_discards_at_the_first_step(fmu_dir):
    system = gait_system(fmu_dir)
    system.component("knee").parameters["J"] = 0.0  # the range allows 0; the model needs J > 0
    ex = Execution(system)
    with pytest.raises(CosimError, match=r"knee: fmi2DoStep at t = 0 s returned discard: "
                                         r".*J = 0\.0 is invalid: must be > 0") as info:
        ex.run()
    assert any("KneeLoad 'knee'" in m and "J = 0.0" in m for m in info.value.messages)
    assert len(info.value.messages) == len(set(info.value.messages)) == 2  # each said once, though logged at each call
    assert all(inst._freed for inst in ex.instances.values())


def test_ctrl_c_frees_every_instance_and_keeps_the_rows(fmu_dir, tmp_path, monkeypatch):
    import orchestration.run as orun

    real = orun.Execution

    class Interrupting(real):
        def __init__(self, *a, observers=(), **k):
            super().__init__(*a, observers=list(observers) + [_Spy(stop_at=0.3)], **k)
            Interrupting.last = self

    monkeypatch.setattr(orun, "Execution", Interrupting)
    with pytest.raises(KeyboardInterrupt):
        run_scenario("gait", str(tmp_path), stop_time=1.0, fmu_dir=str(fmu_dir))
    assert all(inst._freed for inst in Interrupting.last.instances.values())
    cols, data = read_results(str(tmp_path / "results.csv"))
    assert data[-1, 0] == pytest.approx(0.3) and data.shape[0] == 31
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["error"] == "interrupted by SIGINT at t = 0.3 s"
    assert summary["rows_recorded"] == 31


def test_the_convergence_study(fmu_dir, tmp_path):
    from pmexo_fmu.studies.converge import run_study

    rep = run_study("gait", str(tmp_path), {"k_switch": "continuous", "robust_gain": "table"}, stop_time=1.0,
                    steps=(5e-4, 1e-3),
                    tolerance=0.1, fmu_dir=str(fmu_dir))
    sweeps = rep["sweeps"]
    assert set(sweeps) == {"pneumatics", "mechanics", "together"}
    assert 0.7 < sweeps["together"]["observed_orders"][0] < 1.4  # first-order coupling
    assert sweeps["together"]["largest_step_ms_within_tolerance"] == 1.0
    assert rep["recommended"]["within_tolerance"] is True
    assert rep["monolithic_rk4_1ms_rms_diff_deg"] < 1e-3
    for f in ("converge.json", "converge.csv", "converge.png"):
        assert (tmp_path / f).stat().st_size > 100
    with pytest.raises(PmexoError, match="does not divide the controller period"):
        run_study("gait", str(tmp_path), stop_time=1.0, steps=(3e-3,), fmu_dir=str(fmu_dir))


def test_a_scenario_run_keeps_the_masters_warnings(fmu_dir, tmp_path, monkeypatch):
    """What the master and the FMUs warn of during a scenario's co-simulation reaches its summary
    (summary.json, the printed summary, Result.summary): cosim.run_cosim once dropped them."""
    import pmexo_fmu.engines.cosim as cosim

    real = cosim.run_system

    def warned(*args, **kwargs):
        result, warnings = real(*args, **kwargs)
        return result, [*warnings, "controller: a planted warning"]

    monkeypatch.setattr(cosim, "run_system", warned)
    s = run_scenario("gait", str(tmp_path / "run"), stop_time=0.5, fmu_dir=str(fmu_dir), figure=False)
    assert s["warnings"] == ["controller: a planted warning"]
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["warnings"] == s["warnings"]
