"""The lean FMI path of the FMUs (fmi2GetReal / fmi2SetReal / fmi2DoStep over value
references mapped once) gives what the checked per-variable path gives, refuses what it
refuses with the same messages, and computes outputs when, and only when, they can change."""

import math
import random

import pytest
from helpers import InProcess

from pmexo_fmu.components import FMU_CLASSES, fmu_class
from pmexo_fmu.components.sensors.slave import Sensors
from pmexo_fmu.components.knee_load.slave import KneeLoad
from pmexo_fmu.components.muscle_pressure.slave import MusclePressure
from pmexo_fmu.components.valve_flow.slave import ValveFlow


def _vrs(s, causality):
    return [v.value_reference for v in s.slave.vars.values() if v.causality.name == causality
            and type(v).__name__ == "Real"]


def _valid_inputs(cls, rng):
    out = {}
    for p in cls.PORTS:
        if p.causality == "input":
            lo = -1.0e-3 if p.min is None else p.min
            hi = 1.0e-3 if p.max is None else p.max
            out[p.name] = lo + (hi - lo) * (0.45 + 0.1 * rng.random())  # well inside the range
    if cls is ValveFlow:
        out["A_F"], out["A_E"] = 1.0e-5 * rng.random(), -1.0e-5 * rng.random()
    return out


@pytest.mark.parametrize("name", list(FMU_CLASSES))
def test_batched_calls_give_what_the_variable_getters_and_setters_give(name):
    """Two instances, one driven through set_real/get_real, one through each variable's
    own setter and getter: the same outputs at every step, bit for bit."""
    cls = fmu_class(name)
    rng = random.Random(7)
    lean, ref = InProcess(cls), InProcess(cls)
    ins, outs = _vrs(lean, "input"), _vrs(lean, "output") + _vrs(lean, "local")
    names = {v.value_reference: v.name for v in lean.slave.vars.values()}
    h = cls.DEFAULT_STEP
    for k in range(30):
        values = _valid_inputs(cls, rng)
        if ins:
            lean.slave.set_real(ins, [values[names[vr]] for vr in ins])
            ref.set(**{names[vr]: values[names[vr]] for vr in ins})
        # the outputs in two reads, states first, as a master that resolves an instant does
        got = lean.slave.get_real(outs[::-1]) + lean.slave.get_real(outs)
        want = [ref.by_name[names[vr]].getter() for vr in outs[::-1] + outs]
        assert got == want, (name, k)
        assert all(type(x) is float for x in got)
        assert lean.step(h) and ref.step(h)
    assert lean.slave.get_real(ins + outs) == [ref.by_name[names[vr]].getter() for vr in ins + outs]


@pytest.mark.parametrize("cls, name, value, expected", [
    (ValveFlow, "P_F", math.nan, "input P_F = nan at t = 0 s is not finite"),
    (ValveFlow, "P_E", -2.0e5, "input P_E = -200000.0 at t = 0 s is outside the model's range"),
    (KneeLoad, "tau", math.inf, "input tau = inf at t = 0 s is not finite"),
    (MusclePressure, "theta", 4.0, "input theta = 4.0 at t = 0 s is outside the model's range"),
])
def test_a_bad_value_in_a_batch_is_refused_by_name_and_the_others_are_taken(cls, name, value, expected):
    s = InProcess(cls)
    ins = _vrs(s, "input")
    names = [s.slave.vars[vr].name for vr in ins]
    values = [0.1 if n != name else value for n in names]
    s.slave.set_real(ins, values)
    assert list(s.slave.faults) == [name]
    assert any(expected in m and "'under_test'" in m and cls.__name__ in m for m in s.messages)
    for n, v in zip(names, values):
        if n != name:
            assert s.get(n) == v
    assert s.get(name) == cls.port(name).start  # the bad value never reached the model
    assert s.step(1e-3) is False and any("discarded" in m and expected in m for m in s.messages)
    s.slave.set_real(ins, [0.1] * len(ins))  # a valid batch clears the fault
    assert s.slave.faults == {} and s.step(1e-3) is True


def test_parameters_outputs_and_unknown_references_in_a_batch_take_the_checked_path():
    s = InProcess(KneeLoad)
    by = s.by_name
    # an input and a parameter together: the parameter is refused after initialization, by name
    s.slave.set_real([by["tau"].value_reference, by["J"].value_reference], [1.0, 0.5])
    assert "J" in s.slave.faults and any("parameter J is fixed" in m for m in s.messages)
    assert s.get("tau") == 1.0 and s.get("J") != 0.5
    s2 = InProcess(KneeLoad)
    s2.slave.set_real([s2.by_name["tau"].value_reference, s2.by_name["theta"].value_reference], [1.0, 0.5])
    assert any("'theta' is an output: it cannot be set" in m for m in s2.messages)
    assert s2.get("tau") == 0.0  # a batch with a reference that cannot be set sets nothing
    bad = max(s2.slave.vars) + 1
    assert math.isnan(s2.slave.get_real([by["theta"].value_reference, bad])[1])
    assert any(f"value reference {bad}: no variable" in m for m in s2.messages)


def test_an_output_read_after_an_input_changed_is_of_that_input():
    """KneeLoad after a step: the states (set by the step) read without recomputing, the
    acceleration (computed from the torque) follows a torque set after that read."""
    k = InProcess(KneeLoad)
    vr = {n: k.by_name[n].value_reference for n in ("tau", "theta", "dtheta", "ddtheta", "ddtheta_meas")}
    assert k.step(1e-3)
    k.slave.get_real([vr["theta"], vr["dtheta"], vr["ddtheta_meas"]])
    J = k.get("J")
    before = k.slave.get_real([vr["ddtheta"]])[0]
    k.slave.set_real([vr["tau"]], [2.0])
    theta, = k.slave.get_real([vr["theta"]])
    after = k.slave.get_real([vr["ddtheta"]])[0]
    assert after - before == pytest.approx(2.0 / J, rel=1e-9)
    assert theta == k.slave.theta


def test_a_state_read_does_not_recompute_the_outputs_and_a_step_computes_only_what_it_needs():
    calls = []

    class Counting(MusclePressure):
        def compute_outputs(self):
            calls.append(self.time)
            super().compute_outputs()

    p = InProcess(Counting)
    vr = {v.name: v.value_reference for v in p.slave.vars.values()}
    ins = [vr[n] for n in ("mdot_F", "mdot_E", "theta", "dtheta")]
    assert p.step(1e-3)
    calls.clear()
    for _ in range(5):
        p.slave.get_real([vr["P_F"], vr["P_E"]])
        p.slave.set_real(ins, [1e-3, -1e-3, 0.2, 0.1])
        assert p.step(1e-3)
    assert calls == []  # nobody read dP_F/dP_E: the RK4 stages are the only evaluations
    p.slave.set_real(ins, [1e-3, -1e-3, 0.2, 0.1])
    dP = p.slave.get_real([vr["dP_F"]])[0]
    assert len(calls) == 1 and dP > 0


def test_a_sampled_stage_samples_once_per_step_whether_or_not_it_is_read():
    calls = []

    class Counting(Sensors):
        def sample(self):
            calls.append(self.time)
            return super().sample()

    s = InProcess(Counting)
    ins = _vrs(s, "input")
    outs = _vrs(s, "output")
    for k in range(6):
        s.slave.set_real(ins, [0.1 * (k + 1)] * len(ins))
        if k % 2 == 0:
            s.slave.get_real(outs)
        assert s.step(1e-3)
    assert len(calls) == 6 and len(set(calls)) == 6


def test_before_the_first_step_the_states_follow_their_start_parameters():
    s = KneeLoad(instance_name="under_test")
    vr = {v.name: v.value_reference for v in s.vars.values()}
    s.setup_experiment(0.0)
    s.enter_initialization_mode()
    s.set_real([vr["theta_start"], vr["dtheta_start"], vr["ddtheta_start"]], [0.4, -0.2, 1.5])
    assert s.get_real([vr["theta"], vr["dtheta"], vr["ddtheta_meas"]]) == [0.4, -0.2, 1.5]
    s.set_real([vr["theta_start"]], [0.7])
    assert s.get_real([vr["theta"]]) == [0.7]
    s.exit_initialization_mode()
    s.set_real([vr["tau"]], [3.0])
    ddtheta, meas = s.get_real([vr["ddtheta"], vr["ddtheta_meas"]])
    # until the first step the acceleration sensor reads its start parameter, never the inputs of the
    # instant (it has no feedthrough); after it, the acceleration at the step's end
    assert meas == 1.5 and ddtheta != 1.5
    assert s.do_step(0.0, 1e-3)
    ddtheta, meas = s.get_real([vr["ddtheta"], vr["ddtheta_meas"]])
    assert meas == ddtheta


def test_the_unrolled_two_state_rk4_is_the_general_one_bit_for_bit():
    from pmexo_fmu.components.shared.base import rk4

    def f2(t, y):
        return [y[1] * math.cos(t) - 0.3 * y[0] ** 3, -math.sin(y[0]) + 1e-3 * y[1] * t]

    def f3(t, y):  # the same two states and a third that stays put: takes the general loop
        return f2(t, y[:2]) + [0.0]

    rng = random.Random(3)
    for _ in range(200):
        y0, h, n = [rng.uniform(-2, 2), rng.uniform(-5, 5)], rng.choice([1e-3, 0.05, 0.5]), rng.randint(1, 4)
        assert rk4(f2, y0, 0.2, h, n) == rk4(f3, y0 + [0.0], 0.2, h, n)[:2]
