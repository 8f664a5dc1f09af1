"""A scenario's co-simulation system carries every value of the scenario into its FMUs,
and both engines record the same signals under the same names."""

import numpy as np
import pytest
from helpers import InProcess

from pmexo_fmu.engines.cosim import StepSizes, run_cosim, scenario_system
from pmexo_fmu.components import fmu_class
from pmexo_fmu.engines.monolithic import run_monolithic
from pmexo_fmu.system.scenarios import build
from pmexo_fmu.system.loop import COMPONENTS

# every value away from its default, so that a value not passed on shows
OVERRIDES = {
    "subject": "S4", "human": "obstruct", "obstruct_torque_nm": 23.0, "obstruct_start": 0.55,
    "obstruct_end": 0.70, "obstruct_ramp": 0.03, "gait_frequency_hz": 0.25, "valve": "deadband",
    "k_switch": "continuous", "supply_kpa": 580.0, "harmonics": 5, "lam": 9.0, "k1": 2e7, "phi1": 4e5,
    "k2": 4e4, "phi2": 7e3, "controller_rate_hz": 50.0, "acceleration": "model", "sensors": "realistic",
    "angle_quantum_deg": 0.05, "pressure_noise_kpa": 2.0, "velocity_cutoff_hz": 40.0,
    "acceleration_cutoff_hz": 20.0, "sensor_seed": 9, "p0_schedule_kpa": "0:210,3:300", "p0_ramp_s": 0.5,
}


@pytest.fixture(scope="module")
def setup_and_system(fmu_dir):
    setup = build("gait", OVERRIDES, stop_time=4.0)
    return setup, scenario_system(setup, str(fmu_dir))


def _slave(system, name):
    """The component's FMU class in-process, with the system's parameter values."""
    c = system.component(name)
    return InProcess(fmu_class(COMPONENTS[name]), **c.parameters)


def test_the_sources_are_the_scenarios(setup_and_system):
    setup, system = setup_and_system
    ref, human = _slave(system, "reference"), _slave(system, "human")
    for k in range(400):
        t = k * 0.01
        r = setup.reference(t)
        P0, dP0 = setup.schedule(t)
        assert ref.get("theta_ref", "dtheta_ref", "ddtheta_ref", "dddtheta_ref") == pytest.approx(
            list(r), rel=1e-9, abs=1e-12)
        # (the helper accumulates its time in floats: a ramp may end 1e-15 s later)
        assert (ref.get("P0_ref"), ref.get("dP0_ref")) == pytest.approx((P0, dP0), rel=1e-9, abs=1e-3)
        assert human.get("tau_h") == pytest.approx(setup.human(t), rel=1e-9, abs=1e-12)
        assert ref.step(0.01) and human.step(0.01)


def test_every_model_object_of_the_fmus_is_the_scenarios(setup_and_system):
    setup, system = setup_and_system
    plant, cp = setup.plant, setup.controller
    assert _slave(system, "controller").slave.params == cp
    assert _slave(system, "sensors").slave.params == setup.sensors
    v = _slave(system, "valve").slave
    assert (v.gas, v.valve) == (plant.gas, plant.valve)
    p = _slave(system, "muscle_pressure").slave
    assert (p.gas, p.geo) == (plant.gas, plant.geometry)
    f = _slave(system, "muscle_force").slave
    assert (f.geo, f.fp) == (plant.geometry, plant.force)
    k = _slave(system, "knee").slave
    assert k.lp == plant.load
    x0 = setup.initial_state
    assert (k.theta, k.dtheta, p.P_F, p.P_E) == (x0.theta, x0.dtheta, x0.P_F, x0.P_E)
    # the plant has the subject's leg, the controller TABLE I's mechanism
    assert plant.load.J > cp.model.load.J


def test_both_engines_record_every_signal_alike(fmu_dir):
    """Signal for signal, the co-simulation and the monolithic engine agree (within 10 %
    RMS), while a signal recorded under another's name (a swapped pair) is off by about its
    whole size. Both run at 0.25 ms: the push's release drives the valves to their limits
    (D25), where at the default 1 ms the fast signals (accelerations, flows, commands) of
    the two engines differ by up to about 27 % RMS, the co-simulation's 1 ms exchange delay;
    at 0.25 ms both have converged (within about 4 %)."""
    setup = build("gait", {"human": "obstruct"}, stop_time=4.0)
    mono = run_monolithic(setup, step=2.5e-4)
    cos = run_cosim(setup, str(fmu_dir), StepSizes(pneumatics=2.5e-4, mechanics=2.5e-4, sensors=2.5e-4), build=False)
    assert cos.columns == mono.columns
    for name in mono.columns[1:]:
        a, b = cos[name], mono[name]
        scale = max(np.sqrt(np.mean(b ** 2)), 1e-12)
        assert np.sqrt(np.mean((a - b) ** 2)) <= 0.1 * scale + 1e-9, name
    # the pairs that would hide a swap are far apart
    for x, y in (("muscle_force.F_F", "muscle_force.F_E"), ("valve.mdot_F", "valve.mdot_E"),
                 ("muscle_pressure.P_F", "muscle_pressure.P_E"), ("controller.A_F", "controller.A_E")):
        assert np.sqrt(np.mean((mono[x] - mono[y]) ** 2)) > 0.5 * np.sqrt(np.mean(mono[x] ** 2)), (x, y)


def test_wiring_by_name_and_its_exceptions():
    from pmexo_fmu.engines.cosim import CONNECTIONS, WIRING_EXCEPTIONS
    from pmexo_fmu.system.loop import wire_by_name
    from pmexo_fmu.errors import PmexoError
    from pmexo_fmu.components.shared.base import Port

    def ports(*spec):
        return tuple(Port(n, c, "1", "") for n, c in spec)

    wires = wire_by_name({"a": ports(("x", "output")), "b": ports(("x", "input"), ("y", "input"))}, {})
    assert wires == [("a.x", "b.x")]  # y: no source, left unconnected
    with pytest.raises(PmexoError, match="b.x could be driven by a.x, c.x"):
        wire_by_name({"a": ports(("x", "output")), "c": ports(("x", "output")), "b": ports(("x", "input"))}, {})
    assert wire_by_name({"a": ports(("x", "output")), "c": ports(("x", "output")), "b": ports(("x", "input"))},
                        {"b.x": "c.x"}) == [("c.x", "b.x")]
    # in the closed loop: every input of every FMU is driven, the controller only by the sensors
    targets = [t for _, t in CONNECTIONS]
    assert len(targets) == len(set(targets))
    assert all(s.startswith(("sensors.", "reference.")) for s, t in CONNECTIONS if t.startswith("controller."))
    assert set(WIRING_EXCEPTIONS.items()) <= set((t, s) for s, t in CONNECTIONS)
    for name, model in COMPONENTS.items():
        for p in fmu_class(model).PORTS:
            if p.causality == "input":
                assert f"{name}.{p.name}" in targets, p.name
