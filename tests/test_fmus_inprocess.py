"""The FMU classes run in-process, without building: each against the pure model
or an analytic solution, and their handling of bad input."""

import math

import pytest
from helpers import InProcess

from pmexo_fmu.components import FMU_CLASSES, fmu_class
from pmexo_fmu.components.gait_reference.slave import GaitReference
from pmexo_fmu.components.human_torque.slave import HumanTorque
from pmexo_fmu.components.sliding_mode_controller.slave import SlidingModeController
from pmexo_fmu.components.knee_load.slave import KneeLoad
from pmexo_fmu.components.muscle_force.slave import MuscleForce
from pmexo_fmu.components.muscle_pressure.slave import MusclePressure
from pmexo_fmu.components.valve_flow.slave import ValveFlow
from pmexo_fmu.components.shared.common import GasParams, MuscleGeometry
from pmexo_fmu.components.sliding_mode_controller.model import ControllerParams, Reference, smc_control
from pmexo_fmu.components.muscle_force.model import ForceParams, joint_torque, muscle_forces
from pmexo_fmu.components.muscle_pressure.model import muscle_volume
from pmexo_fmu.components.gait_reference.model import GaitReference as RefModel
from pmexo_fmu.components.human_torque.model import HumanTorque as HumanModel
from pmexo_fmu.components.valve_flow.model import ValveParams, valve_mass_flow

GAS, VALVE, GEO, FP = GasParams(), ValveParams(), MuscleGeometry(), ForceParams()


@pytest.mark.parametrize("name", list(FMU_CLASSES))
def test_every_real_port_has_a_unit_and_every_dependency_is_an_input(name):
    cls = fmu_class(name)
    inputs = {p.name for p in cls.PORTS if p.causality == "input"}
    for p in cls.PORTS:
        assert p.description
        if p.type == "Real":
            assert p.unit, p.name
    for out, deps in cls.DEPENDENCIES.items():
        assert cls.port(out).causality in ("output", "local")
        assert set(deps) <= inputs


@pytest.mark.parametrize("A_F, P_F, A_E, P_E", [
    (1.0e-5, 0.0, -1.0e-5, 300e3),      # choked fill, choked exhaust
    (2.0e-5, 400e3, -2.0e-5, 50e3),     # unchoked both ways
    (1.0e-5, 650e3, -1.0e-5, -20e3),    # reverse flows
])
def test_valve_flow_outputs_are_the_model_at_the_same_instant(A_F, P_F, A_E, P_E):
    v = InProcess(ValveFlow)
    v.set(A_F=A_F, P_F=P_F, A_E=A_E, P_E=P_E)
    # read before any step: a feedthrough output follows its inputs at once
    assert v.get("mdot_F") == valve_mass_flow(A_F, P_F, GAS, VALVE)
    assert v.get("mdot_E") == valve_mass_flow(A_E, P_E, GAS, VALVE)


def test_valve_deadband_parameter():
    v = InProcess(ValveFlow, deadband=True)
    v.set(A_F=1.0e-7, P_F=100e3)
    assert v.get("A_F_eff") == 0.0 and v.get("mdot_F") == 0.0
    w = InProcess(ValveFlow)
    w.set(A_F=1.0e-7, P_F=100e3)
    assert w.get("mdot_F") > 0


def test_valve_area_beyond_a_max_is_saturated_with_a_warning():
    v = InProcess(ValveFlow)
    v.set(A_F=5 * VALVE.A_max, P_F=100e3)
    assert v.get("mdot_F") == valve_mass_flow(VALVE.A_max, 100e3, GAS, VALVE)
    assert v.get("A_F_eff") == VALVE.A_max
    assert any("input A_F = 0.0001419" in m and "beyond A_max = 2.84e-05 m2" in m for m in v.messages)
    assert v.step(1e-3)  # a warning, not a fault


def test_muscle_pressure_fills_at_the_rate_of_eq8():
    """Closed geometry (theta fixed): P rises linearly at gamma R T mdot / V."""
    p = InProcess(MusclePressure, P_F_start=100e3, P_E_start=200e3)
    p.set(mdot_F=2e-3, mdot_E=0.0, theta=0.5, dtheta=0.0)
    assert p.get("P_F") == 100e3
    V = muscle_volume(GEO.r * 0.5, GEO)
    rate = 1.4 * 287.0 * 293.15 * 2e-3 / V
    assert p.get("dP_F") == pytest.approx(rate, rel=1e-12)
    for _ in range(10):
        assert p.step(1e-3)
    assert p.get("P_F") == pytest.approx(100e3 + rate * 0.01, rel=1e-12)
    assert p.get("P_E") == pytest.approx(200e3, rel=1e-15)


def test_muscle_pressure_compresses_adiabatically():
    """No flow, the joint moving: P_abs V^gamma stays constant along the motion."""
    p = InProcess(MusclePressure, P_F_start=200e3, P_E_start=200e3, max_step=1e-4)
    p.set(mdot_F=0.0, mdot_E=0.0, theta=0.5, dtheta=0.0)
    inv0 = (200e3 + 101e3) * muscle_volume(GEO.r * 0.5, GEO) ** 1.4
    # hold theta, move dtheta: the FMU integrates with its inputs held, so drive it
    # with small steps and update theta as the motion goes
    theta, w = 0.5, 1.0
    for _ in range(100):
        p.set(theta=theta, dtheta=w)
        assert p.step(1e-3)
        theta += w * 1e-3
    inv = (p.get("P_F") + 101e3) * muscle_volume(GEO.r * theta, GEO) ** 1.4
    assert inv == pytest.approx(inv0, rel=1e-4)
    assert p.get("P_F") < 200e3  # the flexors' volume grows with flexion


def test_muscle_force_is_eq7_and_remembers_the_flow_direction():
    f = InProcess(MuscleForce)
    f.set(P_F=300e3, P_E=250e3, theta=0.6, dtheta=0.8, mdot_F=1e-3, mdot_E=-1e-3)
    L_F, L_E = muscle_forces(300e3, 250e3, 0.6, 0.8, True, False, GEO, FP)
    assert f.get("F_F", "F_E") == [L_F, L_E]
    assert f.get("tau") == joint_torque(L_F, L_E, GEO)
    assert f.step(1e-3)
    f.set(mdot_F=0.0, mdot_E=0.0)  # no flow: each side keeps its mode
    assert f.get("F_F", "F_E") == [L_F, L_E]
    f.set(mdot_E=1e-3)  # the extensors now fill: inflation damping
    assert f.get("F_E") == muscle_forces(300e3, 250e3, 0.6, 0.8, True, True, GEO, FP)[1]


def test_knee_load_free_motion_under_constant_torque_is_exact():
    """G = 0: theta = theta0 + w0 t + tau t^2 / (2 J), which RK4 integrates exactly."""
    k = InProcess(KneeLoad, G=0.0, J=0.5, theta_start=0.1, dtheta_start=0.2)
    k.set(tau=3.0, tau_h=-1.0)
    assert k.get("ddtheta") == pytest.approx(2.0 / 0.5)
    for _ in range(200):
        assert k.step(1e-3)
    t = 0.2
    assert k.get("theta") == pytest.approx(0.1 + 0.2 * t + 2.0 * t * t / (2 * 0.5), rel=1e-12)
    assert k.get("dtheta") == pytest.approx(0.2 + 4.0 * t, rel=1e-12)


def test_knee_load_gravity_restores():
    k = InProcess(KneeLoad, theta_start=0.5)
    k.set(tau=0.0, tau_h=0.0)
    assert k.get("ddtheta") == pytest.approx(-20.0 * math.sin(0.5) / 0.2, rel=1e-12)


def test_knee_load_substeps_follow_max_step():
    a = InProcess(KneeLoad, theta_start=0.5, max_step=1e-3)
    b = InProcess(KneeLoad, theta_start=0.5, max_step=1e-4)
    for k in (a, b):
        k.set(tau=1.0)
        assert k.step(0.01)
    assert a.get("theta") != b.get("theta")
    assert a.get("theta") == pytest.approx(b.get("theta"), abs=1e-8)


def _controller_inputs(t=1.3):
    ref = RefModel.fit(0.2)(t)
    return dict(theta=ref.theta + 0.01, dtheta=ref.dtheta - 0.05, P_F=330e3, P_E=300e3,
                theta_ref=ref.theta, dtheta_ref=ref.dtheta, ddtheta_ref=ref.ddtheta,
                dddtheta_ref=ref.dddtheta, P0_ref=320e3, dP0_ref=0.0, ddtheta=1.3)


def test_controller_outputs_are_the_pure_law():
    c = InProcess(SlidingModeController)
    u_in = _controller_inputs()
    c.set(**u_in)
    ref = Reference(u_in["theta_ref"], u_in["dtheta_ref"], u_in["ddtheta_ref"], u_in["dddtheta_ref"],
                    u_in["P0_ref"], u_in["dP0_ref"])
    u = smc_control(u_in["theta"], u_in["dtheta"], u_in["P_F"], u_in["P_E"], ref, ControllerParams(),
                    ddtheta_measured=u_in["ddtheta"])
    assert c.get("A_F", "A_E", "U_F", "U_E", "sigma1", "sigma2") == list(u[:6])


def test_controller_holds_between_samples():
    """Stepped at 1 ms, the 100 Hz controller changes its outputs only at 10 ms multiples."""
    c = InProcess(SlidingModeController)
    c.set(**_controller_inputs())
    first = c.get("A_F", "A_E")
    for k in range(1, 10):
        assert c.step(1e-3)
        c.set(theta=0.3 + 0.01 * k, P_F=300e3 + 1e3 * k)
        assert c.get("A_F", "A_E") == first  # held
    assert c.step(1e-3)  # t = 10 ms: a sample
    c.set(theta=0.42)
    assert c.get("A_F", "A_E") != first


def test_controller_measured_acceleration_switch():
    """The measured acceleration (the default) enters sigma1 one to one; with
    acceleration_measured = false the input is ignored and the model's is used."""
    c = InProcess(SlidingModeController)
    c.set(**{**_controller_inputs(), "ddtheta": 5.0})
    s5 = c.get("sigma1")
    c.set(ddtheta=6.0)
    assert c.get("sigma1") == pytest.approx(s5 + 1.0, rel=1e-12)
    m = InProcess(SlidingModeController, acceleration_measured=False)
    u_in = _controller_inputs()
    m.set(**u_in)
    s_model = m.get("sigma1")
    m.set(ddtheta=100.0)
    assert m.get("sigma1") == s_model
    ref = Reference(*(u_in[k] for k in ("theta_ref", "dtheta_ref", "ddtheta_ref", "dddtheta_ref", "P0_ref",
                                        "dP0_ref")))
    u = smc_control(u_in["theta"], u_in["dtheta"], u_in["P_F"], u_in["P_E"], ref,
                    ControllerParams(acceleration="model"))
    assert s_model == u.sigma1


def test_controller_parameters_reach_the_law():
    c = InProcess(SlidingModeController, lam=16.0, J=0.5)
    u_in = _controller_inputs()
    c.set(**u_in)
    cp = ControllerParams(lam=16.0)
    cp = ControllerParams(lam=16.0, model=cp.model.with_changes(load={"J": 0.5}))
    ref = Reference(*(u_in[k] for k in ("theta_ref", "dtheta_ref", "ddtheta_ref", "dddtheta_ref", "P0_ref",
                                        "dP0_ref")))
    u = smc_control(u_in["theta"], u_in["dtheta"], u_in["P_F"], u_in["P_E"], ref, cp,
                    ddtheta_measured=u_in["ddtheta"])
    assert c.get("A_F") == u.A_F and c.get("sigma1") == u.sigma1


def test_gait_reference_source():
    g = InProcess(GaitReference, gait_frequency=0.5, p0_schedule="0:200000,0.05:320000")
    ref = RefModel.fit(0.5)
    assert g.get("theta_ref", "dtheta_ref", "ddtheta_ref", "dddtheta_ref") == list(ref(0.0))
    assert g.get("P0_ref") == 200e3
    for _ in range(6):
        assert g.step(0.01)
    assert g.get("theta_ref") == pytest.approx(ref(0.06).theta, rel=1e-12)
    assert g.get("P0_ref") == 320e3 and g.get("dP0_ref") == 0.0


def test_human_torque_source():
    h = InProcess(HumanTorque, obstruct=True, magnitude=12.0)
    model = HumanModel(mode="obstruct", magnitude=12.0)
    for _ in range(330):
        assert h.step(0.01)
    assert h.get("tau_h") == pytest.approx(model(3.3), rel=1e-12)
    assert h.get("tau_h") == pytest.approx(-12.0)
    r = InProcess(HumanTorque)
    for _ in range(330):
        r.step(0.01)
    assert r.get("tau_h") == 0.0


@pytest.mark.parametrize("cls, name, value, expected", [
    (ValveFlow, "P_F", math.nan, "input P_F = nan at t = 0 s is not finite"),
    (ValveFlow, "P_E", -2.0e5, "input P_E = -200000.0 at t = 0 s is outside the model's range"),
    (KneeLoad, "tau", math.inf, "input tau = inf at t = 0 s is not finite"),
    (SlidingModeController, "theta", math.nan, "input theta = nan at t = 0 s is not finite"),
    (MusclePressure, "theta", 4.0, "input theta = 4.0 at t = 0 s is outside the model's range"),
])
def test_bad_input_is_a_fault_that_discards_the_step(cls, name, value, expected):
    s = InProcess(cls)
    s.set(**{name: value})
    assert name in s.slave.faults
    assert any(expected in m and "'under_test'" in m and cls.__name__ in m for m in s.messages)
    assert s.step(1e-3) is False
    assert any("discarded" in m and expected in m for m in s.messages)
    # the bad value never reaches the model: outputs stay finite
    for p in cls.PORTS:
        if p.causality == "output" and p.type == "Real":
            assert math.isfinite(s.get(p.name))
    s.set(**{name: 0.1})  # a valid value clears the fault
    assert s.step(1e-3) is True


def test_bad_parameter_is_a_fault_naming_it():
    k = InProcess(KneeLoad, J=-1.0)
    assert k.step(1e-3) is False
    assert any("KneeLoad 'under_test': parameter J = -1.0 is outside its range [0.0, inf] kg.m2" in m for m in k.messages)
    m = InProcess(MusclePressure, max_step=0.0)
    assert m.step(1e-3) is False
    assert any("MusclePressure.max_step = 0.0 is invalid" in msg for msg in m.messages)
    g = InProcess(GaitReference, p0_schedule="0:200000,junk")
    assert g.step(0.01) is False
    assert any("PressureSchedule.levels = 'junk' is invalid: must be TIME_S:PRESSURE" in msg for msg in g.messages)


def test_a_state_that_blows_up_is_reported():
    k = InProcess(KneeLoad, J=1e-300, G=0.0)
    k.set(tau=1e300)
    assert k.step(1.0) is False
    assert any("step at t = 0 s failed: state.dtheta = inf" in m and "non-finite" in m for m in k.messages)


def test_two_instances_keep_their_own_parameters():
    a = InProcess(KneeLoad, J=0.2, G=0.0)
    b = InProcess(KneeLoad, J=0.8, G=0.0)
    for k in (a, b):
        k.set(tau=1.0)
    for _ in range(100):
        a.step(1e-3)
        b.step(1e-3)
    assert a.get("theta") == pytest.approx(4 * b.get("theta"), rel=1e-12)


def _sample_times(step, n):
    c = InProcess(SlidingModeController)
    times, prev = [], None
    for k in range(n):
        c.set(**{**_controller_inputs(), "theta": 0.3 + 0.01 * k})
        a = c.get("sigma1")
        if a != prev:
            times.append(round(c.time, 9))
            prev = a
        assert c.step(step)
    return times, [m for m in c.messages if "sampling period" in m]


def test_a_host_step_that_does_not_divide_the_period_samples_late_with_one_warning():
    times, warnings = _sample_times(0.003, 30)
    assert times[:7] == [0.0, 0.012, 0.021, 0.03, 0.042, 0.051, 0.06]  # the first point at or after each 10 ms
    assert len(warnings) == 1 and "0.003 s does not divide the sampling period 0.01 s" in warnings[0]
    assert "100 Hz on average" in warnings[0]
    times, warnings = _sample_times(0.02, 5)
    assert times == [0.0, 0.02, 0.04, 0.06, 0.08] and "at 50 Hz instead of 100 Hz" in warnings[0]
    times, warnings = _sample_times(0.002, 20)
    assert times[:4] == [0.0, 0.01, 0.02, 0.03] and warnings == []
