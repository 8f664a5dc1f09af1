"""SlidingModeControllerC, the C source FMU of the sliding-mode law, against the Python FMU
SlidingModeController: the same outputs on recorded inputs, the same answers to bad input,
the same warning of the sampling period, and no Python in its binary."""

import math
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu

from orchestration.errors import CosimError
from orchestration.fmi import FMICallException, FmuInstance, status_label
from pmexo_fmu.engines.monolithic import run_monolithic
from pmexo_fmu.system.scenarios import build

PY, C = "SlidingModeController", "SlidingModeControllerC"
pytestmark = pytest.mark.usefixtures("c_binary")
INPUTS = {"theta": "sensors.theta_meas", "dtheta": "sensors.dtheta_meas", "ddtheta": "sensors.ddtheta_meas",
          "P_F": "sensors.P_F_meas", "P_E": "sensors.P_E_meas", "theta_ref": "reference.theta_ref",
          "dtheta_ref": "reference.dtheta_ref", "ddtheta_ref": "reference.ddtheta_ref",
          "dddtheta_ref": "reference.dddtheta_ref", "P0_ref": "reference.P0_ref", "dP0_ref": "reference.dP0_ref"}
OUTPUTS = ["A_F", "A_E", "U_F", "U_E", "sigma1", "sigma2", "e_integral"]
OBSTRUCT = {"subject": "S1", "p0_kpa": 180, "human": "obstruct", "obstruct_torque_nm": 30.0, "settle_cycles": 0}
RUNS = {
    # the recorded inputs: the controller's inputs at each of its samples in a monolithic run
    "gait": ("gait", {}, 30.0, {}),
    "gait-model-acceleration": ("gait", {"acceleration": "model"}, 10.0, {"acceleration_measured": False}),
    "obstruct-30Nm-pressure": ("compliance", OBSTRUCT, 5.0, {"saturation": "pressure"}),
    "obstruct-30Nm-scale": ("compliance", {**OBSTRUCT, "saturation": "scale"}, 5.0, {"saturation": "scale"}),
    "obstruct-30Nm-clip": ("compliance", {**OBSTRUCT, "saturation": "clip"}, 5.0, {"saturation": "clip"}),
    "obstruct-30Nm-table-gain": ("compliance", {**OBSTRUCT, "robust_gain": "table"}, 5.0, {"robust_gain_eq49": False}),
    "integral-surface": ("compliance", {**OBSTRUCT, "p0_kpa": 270, "surface": "integral"}, 5.0,
                         {"surface_integral": True}),
    "integral-surface-clamped": ("compliance", {**OBSTRUCT, "p0_kpa": 270, "surface": "integral",
                                                "integral_limit_deg_s": 2.0}, 5.0,
                                 {"surface_integral": True, "integral_limit": math.radians(2.0)}),
}


def recorded_inputs(scenario, overrides, stop):
    res = run_monolithic(build(scenario, overrides, stop_time=stop))
    u = np.zeros(len(res["time"]), dtype=[("time", float)] + [(k, float) for k in INPUTS])
    u["time"] = res["time"]
    for k, col in INPUTS.items():
        u[k] = res[col]
    return u, res


def drive(fmu_dir, model, u, stop, start_values):
    """The outputs of each sample: at each sample instant the recorded inputs of that
    instant are set, the outputs read, and the step taken (as the orchestrator does)."""
    out = {"time": u["time"], **{n: np.zeros(len(u)) for n in OUTPUTS}}
    with FmuInstance(str(fmu_dir / f"{model}.fmu"), model) as inst:
        inst.set(start_values)
        inst.setup(0.0)
        inst.enter_initialization()
        inst.exit_initialization()
        ins, outs = inst.vrs(INPUTS), inst.vrs(OUTPUTS)
        for k, row in enumerate(u):
            inst.slave.setReal(ins, [float(row[n]) for n in INPUTS])
            for n, v in zip(OUTPUTS, inst.slave.getReal(outs)):
                out[n][k] = v
            inst.step(float(row["time"]), 0.01)
    return out


def assert_equal_at_every_sample(c, py, rtol=1e-9):
    for name in OUTPUTS:
        a, b = np.asarray(py[name]), np.asarray(c[name])
        bad = np.abs(b - a) > rtol * np.abs(a)
        assert not bad.any(), (f"{name} differs at t = {py['time'][bad][:5]} s: C {b[bad][:5]}, Python {a[bad][:5]}")


@pytest.mark.parametrize("run", list(RUNS))
def test_the_c_controller_equals_the_python_controller_on_recorded_inputs(fmu_dir, run):
    scenario, overrides, stop, start = RUNS[run]
    u, res = recorded_inputs(scenario, overrides, stop)
    py = drive(fmu_dir, PY, u, stop, start)
    c = drive(fmu_dir, C, u, stop, start)
    assert len(c["A_F"]) == len(py["A_F"]) == round(stop / 0.01) + 1
    assert_equal_at_every_sample(c, py)
    # the Python FMU is the monolithic run's controller...
    for name in OUTPUTS:
        np.testing.assert_allclose(py[name], res[f"controller.{name}"], rtol=1e-12, atol=1e-18)
    # ... and the run exercises the law: the commands moved, and the valves saturated where asked
    assert np.ptp(c["A_F"]) > 1e-6 and np.ptp(c["sigma2"]) > 100.0
    if "obstruct" in run:
        assert np.max(np.abs(c["A_E"])) == pytest.approx(2.84e-5)  # a valve full open at some sample
    if "integral" in run:
        assert np.ptp(c["e_integral"]) > 1e-3
        if "clamped" in run:
            assert np.max(np.abs(c["e_integral"])) == pytest.approx(math.radians(2.0))


def test_the_fmus_own_parameter_decides_in_c_too(fmu_dir):
    """The same recorded inputs under another reading give other commands, in both FMUs alike."""
    u, _ = recorded_inputs("compliance", OBSTRUCT, 4.0)
    py, c = (drive(fmu_dir, m, u, 4.0, {"saturation": "clip"}) for m in (PY, C))
    assert_equal_at_every_sample(c, py)
    other = drive(fmu_dir, C, u, 4.0, {"saturation": "pressure"})
    assert np.max(np.abs(other["A_F"] - c["A_F"])) > 1e-7


def _session(fmu_dir, model, actions, start=0.0):
    """Run ``actions`` on an instance; return what the FMU logged and the status of each
    step, with the FMU's name left out of the messages (the two FMUs have their own)."""
    out = []
    with FmuInstance(str(fmu_dir / f"{model}.fmu"), "probe") as inst:
        for kind, arg in actions:
            mark = len(inst.log)
            status = "ok"
            try:
                if kind == "setup":
                    inst.setup(start)
                elif kind == "init":
                    inst.enter_initialization()
                    inst.exit_initialization()
                elif kind == "set":
                    inst.set(arg)
                elif kind == "set_vr":
                    inst.slave.setReal([arg], [1.0])
                elif kind == "get":
                    out.append(("values", tuple(inst.get(arg).values())))
                elif kind == "step":
                    inst.step(*arg)
                elif kind == "terminate":
                    inst.slave.terminate()
            except CosimError as exc:
                status = exc.status
            except FMICallException as exc:  # fmpy's own call (set_vr): a misuse is fmi2Error at the call
                status = status_label(exc.status)
            logged = [(r.status, r.message.replace(f"{model} 'probe': ", "", 1)) for r in inst.log[mark:]]
            out.append((kind, status, logged))
    return out


BAD = {
    "non-finite input": [("setup", None), ("init", None), ("set", {"theta": math.nan, "P_F": math.inf}),
                         ("step", (0.0, 0.01))],
    "input out of range": [("setup", None), ("init", None), ("set", {"P_E": -5e5, "P0_ref": 2e6}),
                           ("step", (0.0, 0.01)), ("set", {"P_E": 1e5, "P0_ref": 2e5}), ("step", (0.0, 0.01)),
                           ("get", ["A_F", "sigma2"])],
    "parameter out of range": [("set", {"A_max": -1.0}), ("setup", None), ("init", None), ("step", (0.0, 0.01))],
    "parameter the model refuses": [("set", {"lam": 0.0}), ("setup", None), ("init", None), ("step", (0.0, 0.01))],
    "unknown saturation": [("set", {"saturation": "clamp"}), ("setup", None), ("init", None),
                           ("step", (0.0, 0.01))],
    "muscles per side": [("set", {"muscles_per_side": 0}), ("setup", None), ("init", None), ("step", (0.0, 0.01))],
    "laminar ratio": [("set", {"laminar_ratio": 0.5}), ("setup", None), ("init", None), ("step", (0.0, 0.01))],
    "parallel K pieces": [("set", {"k_switch_continuous": True, "K1_low": 5.0, "K1_high": 5.0}), ("setup", None),
                          ("init", None), ("step", (0.0, 0.01))],
    "parameter after initialization": [("setup", None), ("init", None), ("set", {"k1": 2e7, "cable_slack": False}),
                                       ("step", (0.0, 0.01))],
    "an output set": [("setup", None), ("init", None), ("set_vr", 11), ("step", (0.0, 0.01))],
    "no such reference": [("setup", None), ("init", None), ("set_vr", 999), ("step", (0.0, 0.01))],
    "step before initialization": [("setup", None), ("step", (0.0, 0.01))],
    "step after terminate": [("setup", None), ("init", None), ("terminate", None), ("step", (0.0, 0.01))],
    "a jump in time": [("setup", None), ("init", None), ("step", (0.5, 0.01))],
    "a step of zero": [("setup", None), ("init", None), ("step", (0.0, 0.0))],
    "no control authority": [("setup", None), ("init", None), ("set", {"theta": 2.9, "P_F": 9e5, "P_E": -9e4}),
                             ("step", (0.0, 0.01)), ("get", ["A_F"])],
    "a step that does not divide the period": [("setup", None), ("init", None), ("step", (0.0, 0.003)),
                                               ("step", (0.003, 0.003))],
    "a step longer than the period": [("setup", None), ("init", None), ("step", (0.0, 0.05)),
                                      ("step", (0.05, 0.05))],
}


PARAMETER_CHECKS = {  # each check the parameter classes make beyond the ports' ranges (configure refuses them)
    "gamma": 1.0, "R": 0.0, "T": 0.0, "P_atm": 0.0, "A_max": 0.0, "P_s": 0.0, "C_f": 0.0, "C_r": 1.0, "r": 0.0,
    "a3": 0.0, "J": 0.0, "stop_flexion": -1.0, "lam": 0.0, "k1": 0.0, "phi1": 0.0, "k2": 0.0, "phi2": 0.0,
    "period": 0.0, "J_plant_min": 0.0,
}
for _name, _value in PARAMETER_CHECKS.items():
    BAD[f"parameter {_name}"] = [("set", {_name: _value}), ("setup", None), ("init", None), ("step", (0.0, 0.01))]
BAD["the robust gain's inertia range inverted"] = [
    ("set", {"J_plant_min": 0.5, "J_plant_max": 0.3}), ("setup", None), ("init", None), ("step", (0.0, 0.01))]
BAD["two bad parameters: the first class's check is said"] = [
    ("set", {"lam": 0.0, "gamma": 0.5, "J": 0.0}), ("setup", None), ("init", None), ("step", (0.0, 0.01))]


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_gets_the_python_fmus_answer_from_the_c_fmu(fmu_dir, case):
    py = _session(fmu_dir, PY, BAD[case])
    c = _session(fmu_dir, C, BAD[case])
    assert c == py
    logged = [m for step in py if step[0] != "values" for m in step[2]]
    assert logged, "the case is refused or warned of"
    steps = [s for s in py if s[0] == "step"]
    if "period" not in case:
        assert steps[0][1] in ("discard", "error")  # refused (a misused step: fmi2Error at the call), never a crash


def test_the_messages_name_variable_time_and_value(fmu_dir):
    c = _session(fmu_dir, C, BAD["input out of range"])
    text = " ".join(m for step in c if step[0] != "values" for _, m in step[2])
    assert "input P_E = -500000.0 at t = 0 s is outside the model's range [-100000.0, 1000000.0] Pa" in text
    assert "input P0_ref = 2000000.0 at t = 0 s is outside the model's range [0.0, 1000000.0] Pa" in text
    c = _session(fmu_dir, C, BAD["unknown saturation"])
    text = " ".join(m for step in c for _, m in step[2])
    assert "ControllerParams.saturation = 'clamp' is invalid: must be one of 'pressure'" in text


REPRS = [0.0, -0.0, 1.0, 0.1, 1e-05, 0.0001, 123456789.0, 1e16, 9999999999999998.0, 1.5e-300, -2.5e+300,
         5e-324, 1.7976931348623157e308, 3.0000000000000004, 100000.0, -500000.0, 2.0 / 3.0, math.pi * 1e-5]


def test_the_c_repr_of_a_float_is_pythons(fmu_dir):
    """The messages write values as Python's repr does: parameter values set out of range."""
    for x in REPRS:
        actions = [("set", {"A_max": -abs(x) if x != 0.0 else -1e-300})]
        assert _session(fmu_dir, C, actions) == _session(fmu_dir, PY, actions)


def test_the_c_fmu_has_no_python_in_it(fmu_dir, tmp_path):
    with zipfile.ZipFile(fmu_dir / f"{C}.fmu") as z:
        names = set(z.namelist())
        lib = tmp_path / "lib.so"
        lib.write_bytes(z.read(f"binaries/linux64/{C}.so"))
    assert not any(n.startswith("resources/pmexo_fmu") or n.endswith(".py") for n in names)
    assert {f"sources/{f}" for f in ("smc_fmu.c", "smc_law.c", "smc_law.h", "smc_model.h", "pmexo_fmi2.h", "pmexo_fmi2_common.h")} <= names
    readelf = shutil.which("readelf")
    if readelf is None:
        pytest.skip("needs readelf")
    dyn = subprocess.run([readelf, "-dW", str(lib)], capture_output=True, text=True, check=True).stdout
    needed = set(re.findall(r"\(NEEDED\)\s+Shared library: \[([^\]]+)\]", dyn))
    assert needed <= {"libm.so.6", "libc.so.6"} and "libc.so.6" in needed, needed
    syms = subprocess.run([readelf, "--dyn-syms", "-W", str(lib)], capture_output=True, text=True, check=True).stdout
    assert not re.search(r"\bPy\w+", syms) and "dlopen" not in syms
    assert " fmi2DoStep" in syms and " fmi2Instantiate" in syms


def test_the_c_fmus_documented_reference_result_is_the_python_fmus():
    from pmexo_fmu.docgen.fmu_pages import ROOT, csv_path
    assert (ROOT / csv_path(C)).read_bytes() == (ROOT / csv_path(PY)).read_bytes()


def test_a_reset_c_instance_starts_again_from_its_start_values(fmu_dir):
    u, _ = recorded_inputs("compliance", {**OBSTRUCT, "p0_kpa": 270, "surface": "integral"}, 1.0)
    ins = list(INPUTS)
    runs = []
    with FmuInstance(str(fmu_dir / f"{C}.fmu"), "probe") as inst:
        for _ in range(2):
            inst.set({"surface_integral": True})
            inst.setup(0.0)
            inst.enter_initialization()
            inst.exit_initialization()
            got = []
            for row in u:
                inst.set({n: float(row[n]) for n in ins})
                got.append(inst.get(["A_F", "e_integral"])["A_F"])
                inst.step(float(row["time"]), 0.01)
            runs.append(got)
            inst.slave.reset()  # the flow directions, the integral of e and the parameters as instantiated
            inst.setup(0.0)
            inst.enter_initialization()  # values are read from initialization on (FMI 2.0)
            assert not inst.get(["surface_integral"])["surface_integral"]
            inst.slave.reset()
    assert runs[0] == runs[1] and np.ptp(runs[0]) > 0


def _random_inputs(n=400, seed=7):
    """Controller inputs no run records: random states across the pressures' range, tracking errors
    up to ~20 deg, set points from 100 to 500 kPa, so that the allocation (D25) meets every bound of
    both valves' flow boxes, filling and exhausting."""
    rng = np.random.default_rng(seed)
    u = np.zeros(n, dtype=[("time", float)] + [(k, float) for k in INPUTS])
    u["time"] = 0.01 * np.arange(n)
    u["theta"] = rng.uniform(0.05, 1.1, n)
    u["dtheta"] = rng.uniform(-3.0, 3.0, n)
    u["P_F"], u["P_E"] = rng.uniform(5e3, 590e3, n), rng.uniform(5e3, 590e3, n)
    u["theta_ref"] = u["theta"] + rng.normal(0.0, 0.3, n)
    u["dtheta_ref"], u["ddtheta_ref"], u["dddtheta_ref"] = (rng.normal(0.0, s, n) for s in (2.0, 20.0, 200.0))
    u["P0_ref"], u["dP0_ref"] = rng.uniform(100e3, 500e3, n), rng.normal(0.0, 2e4, n)
    u["ddtheta"] = rng.normal(0.0, 100.0, n)
    return u


@pytest.mark.parametrize("saturation", ["pressure", "scale"])
def test_the_c_allocation_equals_the_pythons_at_every_bound_of_the_valves(fmu_dir, saturation):
    u = _random_inputs()
    start = {"saturation": saturation}
    py, c = (drive(fmu_dir, m, u, 4.0, start) for m in (PY, C))
    assert_equal_at_every_sample(c, py, rtol=1e-12)
    for name in ("A_F", "A_E"):  # each valve full open both ways, and held inside its box elsewhere
        a = np.asarray(c[name])
        assert np.any(np.isclose(a, 2.84e-5, rtol=1e-12)) and np.any(np.isclose(a, -2.84e-5, rtol=1e-12)), name
        assert np.count_nonzero(np.abs(a) < 0.99 * 2.84e-5) > 20, name


def _corner_inputs(n=60):
    """Controller inputs whose pressure command lies beyond both valves at once: the muscles near the
    supply with the set point far below them and falling (both valves must exhaust at their limit),
    then near the atmosphere with the set point far above and rising (both must fill at theirs)."""
    u = _random_inputs(n, seed=11)
    half = n // 2
    u["theta_ref"], u["dtheta_ref"], u["ddtheta_ref"], u["dddtheta_ref"] = u["theta"], 0.0, 0.0, 0.0
    u["dtheta"], u["ddtheta"] = 0.0, 0.0
    u["P_F"][:half], u["P_E"][:half], u["P0_ref"][:half], u["dP0_ref"][:half] = 560e3, 540e3, 100e3, -5e7
    u["P_F"][half:], u["P_E"][half:], u["P0_ref"][half:], u["dP0_ref"][half:] = 20e3, 30e3, 500e3, 5e7
    return u


def test_the_c_allocation_equals_the_pythons_where_the_command_misses_both_valves(fmu_dir):
    """The pressure reading's corners (D25): with sigma2's line outside the flow box, both valves
    full open the same way, exhausting below the box and filling above it."""
    u = _corner_inputs()
    py, c = (drive(fmu_dir, m, u, 0.6, {"saturation": "pressure"}) for m in (PY, C))
    assert_equal_at_every_sample(c, py, rtol=1e-12)
    half = len(u) // 2
    for name in ("A_F", "A_E"):
        a = np.asarray(c[name])
        assert np.allclose(a[:half], -2.84e-5, rtol=1e-12), (name, a[:half])
        assert np.allclose(a[half:], 2.84e-5, rtol=1e-12), (name, a[half:])
