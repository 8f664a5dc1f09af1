"""The built FMUs: validated clean, run by fmpy against the pure model, bad input
handled at the FMI boundary, instances independent."""

import math
import subprocess
import sys

import numpy as np
import pytest
from fmpy import simulate_fmu
from scipy.integrate import solve_ivp

from orchestration.errors import CosimError
from orchestration.fmi import FmuInstance
from pmexo_fmu.components import FMU_CLASSES
from pmexo_fmu.components.shared.common import GasParams, MuscleGeometry
from pmexo_fmu.components.muscle_force.model import ForceParams, flow_mode, joint_torque, muscle_forces
from pmexo_fmu.components.knee_load.model import LoadParams, knee_acceleration
from pmexo_fmu.components.muscle_pressure.model import pressure_rates
from pmexo_fmu.components.valve_flow.model import ValveParams, valve_mass_flow
from pmexo_fmu.engines.monolithic import run_monolithic
from pmexo_fmu.system.scenarios import build
from pmexo_fmu.build.validate import validate

from helpers import rewritten_archive

GAS, VALVE, GEO, FP, LOAD = GasParams(), ValveParams(), MuscleGeometry(), ForceParams(), LoadParams()
H = 1e-3
T_END = 0.5


def signals(**columns):
    """A structured input array for fmpy: time plus the named columns."""
    t = np.arange(0.0, T_END + H / 2, H)
    dtype = [("time", float)] + [(k, float) for k in columns]
    arr = np.zeros(len(t), dtype=dtype)
    arr["time"] = t
    for k, f in columns.items():
        arr[k] = f(t)
    return arr


def sim(fmu_dir, name, inputs, outputs, **start):
    return simulate_fmu(str(fmu_dir / f"{name}.fmu"), stop_time=T_END, step_size=H, output_interval=H,
                        input=inputs, output=outputs, start_values=start)


@pytest.mark.parametrize("name", list(FMU_CLASSES))
def test_built_fmus_validate_clean(fmu_dir, name):
    path = str(fmu_dir / f"{name}.fmu")
    assert validate(path) == []
    r = subprocess.run([sys.executable, "-m", "fmpy", "validate", path], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_pmexo_validate_reports_problems_of_a_bare_pythonfmu_description(tmp_path, fmu_dir):
    """The project's checks fail where pythonfmu alone leaves gaps."""
    bad = rewritten_archive(fmu_dir / "KneeLoad.fmu", tmp_path / "KneeLoad.fmu", "modelDescription.xml",
                            lambda d: d.replace(b' unit="N.m"', b"").replace(b'dependencies="1 2"', b""))
    problems = validate(str(bad))
    assert "variable 'tau' has no unit" in problems
    assert "output 'ddtheta' declares no dependencies" in problems



@pytest.mark.parametrize("member", ["/tmp/pmexo-evil.txt", "../evil.txt", "C:/evil.txt"])
def test_pmexo_validate_refuses_an_fmu_a_master_would_not_extract(tmp_path, fmu_dir, member):
    """An archive member outside the FMU's folder: the run refuses the FMU, so validate does not call it ok."""
    bad = rewritten_archive(fmu_dir / "KneeLoad.fmu", tmp_path / "KneeLoad.fmu", "", extra=[(member, b"x")])
    problems = validate(str(bad))
    assert len(problems) == 1 and f"member {member!r} has a path outside the archive's folder" in problems[0], problems

def test_valve_flow_fmu_against_the_model(fmu_dir):
    u = signals(A_F=lambda t: 2.84e-5 * np.sin(20 * t), A_E=lambda t: -2.0e-5 * np.cos(15 * t),
                P_F=lambda t: 50e3 + 1000e3 * t, P_E=lambda t: 500e3 - 600e3 * t)
    r = sim(fmu_dir, "ValveFlow", u, ["mdot_F", "mdot_E"])
    # the row after a step holds the outputs of the inputs applied at its start
    for k in range(1, len(r)):
        j = k - 1
        assert r["mdot_F"][k] == pytest.approx(valve_mass_flow(u["A_F"][j], u["P_F"][j], GAS, VALVE), rel=1e-12)
        assert r["mdot_E"][k] == pytest.approx(valve_mass_flow(u["A_E"][j], u["P_E"][j], GAS, VALVE), rel=1e-12)


def _zoh_reference(f, y0, u, n_out):
    """Integrate y' = f(y, inputs at the step start) tightly over every step."""
    ys = [np.asarray(y0, float)]
    y = ys[0]
    for k in range(n_out - 1):
        args = {name: u[name][k] for name in u.dtype.names[1:]}
        sol = solve_ivp(lambda _t, yy: f(yy, args), (0, H), y, method="DOP853", rtol=1e-12, atol=1e-12)
        y = sol.y[:, -1]
        ys.append(y)
    return np.array(ys)


def test_muscle_pressure_fmu_against_the_model(fmu_dir):
    u = signals(mdot_F=lambda t: 3e-3 * np.sin(10 * t), mdot_E=lambda t: -2e-3 * np.sin(7 * t),
                theta=lambda t: 0.3 + 0.5 * np.sin(4 * t), dtheta=lambda t: 2.0 * np.cos(4 * t))
    r = sim(fmu_dir, "MusclePressure", u, ["P_F", "P_E"], P_F_start=250e3, P_E_start=150e3)
    f = lambda y, a: pressure_rates(y[0], y[1], a["mdot_F"], a["mdot_E"], a["theta"], a["dtheta"], GEO, GAS)
    ref = _zoh_reference(f, [250e3, 150e3], u, len(r))
    assert np.max(np.abs(r["P_F"] - ref[:, 0])) < 1e-3  # Pa: RK4 at 1 ms against a tight integrator
    assert np.max(np.abs(r["P_E"] - ref[:, 1])) < 1e-3
    assert np.ptp(r["P_F"]) > 10e3  # the run did move the pressure


def test_knee_load_fmu_against_the_model(fmu_dir):
    u = signals(tau=lambda t: 8.0 * np.sin(6 * t), tau_h=lambda t: -2.0 * (t > 0.2))
    r = sim(fmu_dir, "KneeLoad", u, ["theta", "dtheta", "ddtheta"], theta_start=0.2, J=0.6)
    lp = LoadParams(J=0.6)
    f = lambda y, a: (y[1], knee_acceleration(y[0], y[1], a["tau"], a["tau_h"], lp))
    ref = _zoh_reference(f, [0.2, 0.0], u, len(r))
    assert np.max(np.abs(r["theta"] - ref[:, 0])) < 1e-9
    assert np.max(np.abs(r["dtheta"] - ref[:, 1])) < 1e-8


def test_muscle_force_fmu_against_the_model(fmu_dir):
    u = signals(P_F=lambda t: 100e3 + 800e3 * t, P_E=lambda t: 450e3 - 500e3 * t,
                theta=lambda t: 0.2 + 1.5 * t, dtheta=lambda t: 1.5 + 0 * t,
                mdot_F=lambda t: np.where(t < 0.25, 1e-3, -1e-3), mdot_E=lambda t: np.where(t < 0.1, 0.0, -1e-3))
    r = sim(fmu_dir, "MuscleForce", u, ["F_F", "F_E", "tau"])
    modes = (True, True)
    for k in range(1, len(r)):
        j = k - 1
        modes_now = (flow_mode(u["mdot_F"][j], modes[0]), flow_mode(u["mdot_E"][j], modes[1]))
        L_F, L_E = muscle_forces(u["P_F"][j], u["P_E"][j], u["theta"][j], u["dtheta"][j], *modes_now, GEO, FP)
        assert (r["F_F"][k], r["F_E"][k]) == pytest.approx((L_F, L_E), rel=1e-12, abs=1e-9)
        assert r["tau"][k] == pytest.approx(joint_torque(L_F, L_E, GEO), rel=1e-12, abs=1e-9)
        modes = modes_now


@pytest.mark.parametrize("saturation", ["pressure", "scale", "clip"])
def test_controller_fmu_reproduces_the_pure_controller(fmu_dir, saturation):
    """Driven by fmpy with the inputs a monolithic run recorded, the SMC FMU gives
    the commands that run computed, sample for sample, under each saturation reading
    (D25), in a run whose 30 N m push at 180 kPa asks more than the valves can give."""
    over = {"subject": "S1", "p0_kpa": 180, "human": "obstruct", "obstruct_torque_nm": 30.0, "settle_cycles": 0,
            "saturation": saturation}
    setup = build("compliance", over, stop_time=4.0)
    res = run_monolithic(setup)
    names = {"theta": "sensors.theta_meas", "dtheta": "sensors.dtheta_meas", "ddtheta": "sensors.ddtheta_meas",
             "P_F": "sensors.P_F_meas", "P_E": "sensors.P_E_meas", "theta_ref": "reference.theta_ref",
             "dtheta_ref": "reference.dtheta_ref", "ddtheta_ref": "reference.ddtheta_ref",
             "dddtheta_ref": "reference.dddtheta_ref", "P0_ref": "reference.P0_ref", "dP0_ref": "reference.dP0_ref"}
    u = np.zeros(len(res["time"]), dtype=[("time", float)] + [(k, float) for k in names])
    u["time"] = res["time"]
    for k, col in names.items():
        u[k] = res[col]
    out = ["A_F", "A_E", "U_F", "U_E", "sigma1", "sigma2"]
    r = simulate_fmu(str(fmu_dir / "SlidingModeController.fmu"), stop_time=4.0, step_size=0.01,
                     output_interval=0.01, input=u, output=out, start_values={"saturation": saturation})
    # outputs computed at sample k are held through the step, so they appear in row k + 1
    for name in out:
        mono = res[f"controller.{name}"]
        assert r[name][0] == mono[0]
        np.testing.assert_allclose(r[name][1:], mono[:-1], rtol=1e-12, atol=1e-18)
    assert np.ptp(r["A_F"]) > 1e-6  # the commands did move
    # the FMU's own parameter decides: the same inputs under another reading give other commands
    other = {"pressure": "clip", "scale": "pressure", "clip": "scale"}[saturation]
    r2 = simulate_fmu(str(fmu_dir / "SlidingModeController.fmu"), stop_time=4.0, step_size=0.01,
                      output_interval=0.01, input=u, output=["A_F", "A_E"], start_values={"saturation": other})
    assert max(np.max(np.abs(r2[n][1:] - res[f"controller.{n}"][:-1])) for n in ("A_F", "A_E")) > 1e-7


def test_an_unknown_saturation_is_refused_by_the_controller_fmu(fmu_dir):
    with FmuInstance(str(fmu_dir / "SlidingModeController.fmu"), "probe") as inst:
        inst.setup(0.0)
        inst.set({"saturation": "clamp"})
        inst.enter_initialization()
        inst.exit_initialization()
        with pytest.raises(CosimError) as info:  # invalid parameters: the first step discards, as for any
            inst.step(0.0, 0.01)
        assert info.value.status == "discard"
        text = " ".join(info.value.messages)
        assert "saturation" in text and "'pressure'" in text and "'scale'" in text and "'clip'" in text


def test_two_fmu_instances_in_one_process_stay_independent(fmu_dir):
    path = str(fmu_dir / "KneeLoad.fmu")
    with FmuInstance(path, "light") as a, FmuInstance(path, "heavy") as b:
        for inst, J in ((a, 0.2), (b, 0.8)):
            inst.set({"J": J, "G": 0.0})
            inst.setup(0.0)
            inst.enter_initialization()
            inst.exit_initialization()
            inst.set({"tau": 1.0})
        for k in range(100):
            a.step(k * H, H)
            b.step(k * H, H)
        ta, tb = a.get(["theta"])["theta"], b.get(["theta"])["theta"]
    assert ta == pytest.approx(1.0 * 0.1 ** 2 / (2 * 0.2), rel=1e-12)
    assert ta == pytest.approx(4 * tb, rel=1e-12)


def test_all_fmus_coexist_in_one_process(fmu_dir):
    """Different FMUs (each with its own script module) load side by side."""
    insts = [FmuInstance(str(fmu_dir / f"{n}.fmu"), n.lower()) for n in FMU_CLASSES]
    try:
        for inst in insts:
            inst.setup(0.0)
            inst.enter_initialization()
            inst.exit_initialization()
            inst.step(0.0, 0.01)
        assert insts[0].get(["mdot_F"])["mdot_F"] == 0.0
    finally:
        for inst in insts:
            inst.free()


@pytest.mark.parametrize("fmu, values, expected", [
    ("ValveFlow", {"P_F": math.nan}, "input P_F = nan at t = 0 s is not finite"),
    ("MusclePressure", {"P_F_start": 0.0, "theta": 3.5}, "input theta = 3.5 at t = 0 s is outside the model's range"),
    ("SlidingModeController", {"P_E": -5e5}, "input P_E = -500000.0 at t = 0 s is outside the model's range"),
    ("KneeLoad", {"tau": math.inf}, "input tau = inf at t = 0 s is not finite"),
])
def test_bad_input_through_fmi_is_a_discard_with_a_message(fmu_dir, fmu, values, expected):
    with FmuInstance(str(fmu_dir / f"{fmu}.fmu"), "probe") as inst:
        fixed = {k: v for k, v in values.items() if inst.variables[k].causality == "parameter"}
        inst.set(fixed)  # parameters before initialization ends (after it, a misuse: fmi2Error)
        inst.setup(0.0)
        inst.enter_initialization()
        inst.exit_initialization()
        inst.set({k: v for k, v in values.items() if k not in fixed})  # setReal itself succeeds: the host is not crashed
        with pytest.raises(CosimError) as info:
            inst.step(0.0, 1e-3)
        assert info.value.status == "discard"
        assert any(expected in m and f"{fmu} 'probe'" in m for m in info.value.messages)
        outs = [v.name for v in inst.md.modelVariables if v.causality == "output" and v.type == "Real"]
        assert all(math.isfinite(x) for x in inst.get(outs).values())  # never NaN silently


def test_area_beyond_a_max_through_fmi_is_a_warning_and_saturates(fmu_dir):
    with FmuInstance(str(fmu_dir / "ValveFlow.fmu"), "probe") as inst:
        inst.setup(0.0)
        inst.enter_initialization()
        inst.exit_initialization()
        inst.set({"A_F": 1e-4, "P_F": 0.0})
        assert inst.get(["mdot_F"])["mdot_F"] == pytest.approx(valve_mass_flow(VALVE.A_max, 0.0, GAS, VALVE))
        inst.step(0.0, 1e-3)
        warnings = [r.message for r in inst.log if r.status == "warning"]
        assert any("input A_F = 0.0001" in w and "beyond A_max" in w for w in warnings)


def test_many_instances_of_one_fmu_in_one_process(fmu_dir):
    """pythonfmu 0.7.0 drops a reference to the entry module's namespace on every
    instantiation; the built entry module balances it, so instances can come and go."""
    path = str(fmu_dir / "MuscleForce.fmu")
    live = [FmuInstance(path, f"side{i}") for i in range(3)]
    try:
        for k, inst in enumerate(live):
            inst.setup(0.0)
            inst.enter_initialization()
            inst.exit_initialization()
            inst.set({"P_F": 100e3 * (k + 1), "theta": 0.3})
        taus = [inst.get(["tau"])["tau"] for inst in live]
        assert len(set(taus)) == 3
    finally:
        for inst in live:
            inst.free()
    for i in range(30):
        with FmuInstance(path, f"again{i}") as inst:
            inst.setup(0.0)
            inst.enter_initialization()
            inst.exit_initialization()
            inst.step(0.0, 1e-3)


def test_fmus_carry_their_own_model(fmu_dir, tmp_path):
    """With pmexo-fmu hidden from the host interpreter, the FMU imports the model it carries,
    under a private name, and leaves the host's names (and sys.path) as they were."""
    code = f"""
import sys
sys.meta_path[:] = [f for f in sys.meta_path if "pmexo" not in repr(f).lower() and "editable" not in repr(f).lower()]
sys.path[:] = [p for p in sys.path if p not in ("", ".") and "pmexo" not in p.lower()]
try:
    import pmexo_fmu
    raise SystemExit("pmexo_fmu is still importable from the host")
except ImportError:
    pass
path = list(sys.path)
from fmpy import simulate_fmu
r = simulate_fmu({str(fmu_dir / 'KneeLoad.fmu')!r}, stop_time=0.1, step_size=0.001, start_values={{'theta_start': 0.5}})
print("pmexo_fmu" in sys.modules, sys.path == path)
print(*[m.__file__ for n, m in sys.modules.items() if n.startswith("_pmexo_fmu_") and "." not in n])
print(r['theta'][-1])
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    names, origin, theta = r.stdout.splitlines()
    assert names == "False True"  # no pmexo_fmu for the host, no FMU folder left on sys.path
    assert origin.endswith("/resources/pmexo_fmu/__init__.py")  # the copy inside the unzipped FMU
    assert float(theta) < 0.5  # gravity pulled it down


def test_cli_build_and_validate(tmp_path, capsys):
    from pmexo_fmu.interfaces.cli import main

    assert main(["build", "--out", str(tmp_path), "KneeLoad", "HumanTorque"]) == 0
    assert sorted(p.name for p in tmp_path.glob("*.fmu")) == ["HumanTorque.fmu", "KneeLoad.fmu"]
    assert main(["validate", str(tmp_path / "KneeLoad.fmu"), str(tmp_path / "HumanTorque.fmu")]) == 0
    out = capsys.readouterr().out
    assert "KneeLoad.fmu: ok" in out and "HumanTorque.fmu: ok" in out
    # the Python versions the FMU runs on, and the one it was built with
    built = f"{sys.version_info.major}.{sys.version_info.minor}"
    assert f"KneeLoad.fmu: ok (runs on Python 3.8 to 3.13, built with {built})" in out
    assert main(["build", "--out", str(tmp_path), "Pump"]) == 2
    assert "unknown FMU 'Pump'" in capsys.readouterr().err
    assert main(["validate", str(tmp_path / "missing.fmu")]) == 2  # bad input, not an FMU with problems
    assert "no such FMU file" in capsys.readouterr().err
