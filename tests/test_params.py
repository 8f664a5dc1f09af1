"""Each FMU parameter group declares its port <-> field bindings once; both directions
(the FMU's object from its parameters, the parameters of a host's object) agree."""

from dataclasses import replace
from types import SimpleNamespace

import pytest

from pmexo_fmu.components import params as P
from pmexo_fmu.components.gait_reference.model import GaitReference, PressureSchedule
from pmexo_fmu.components.human_torque.model import HumanTorque
from pmexo_fmu.system.scenarios import build

SETUP = build("gait", {"subject": "S2", "human": "obstruct", "obstruct_torque_nm": 31.0, "obstruct_end": 0.7,
                       "valve": "deadband", "k_switch": "continuous", "acceleration": "model",
                       "sensors": "realistic", "sensor_seed": 4, "p0_ramp_s": 0.4, "harmonics": 5, "lam": 11.0})

OBJECTS = [
    (P.GAS, SETUP.plant.gas), (P.VALVE_FLOW, SETUP.plant.valve), (P.GEOMETRY, SETUP.plant.geometry),
    (P.FORCE, SETUP.plant.force), (P.LOAD, SETUP.plant.load), (P.SENSORS, SETUP.sensors),
    (P.HUMAN, SETUP.human), (P.SCHEDULE, SETUP.schedule), (P.REFERENCE, SETUP.reference),
]


@pytest.mark.parametrize("group, obj", OBJECTS, ids=lambda x: getattr(x, "cls", type(x)).__name__)
def test_a_group_builds_back_the_object_it_gives_values_for(group, obj):
    assert group.build(SimpleNamespace(**group.values(obj))) == obj


def test_the_controller_and_its_model_round_trip():
    cp = SETUP.controller
    ns = SimpleNamespace(**P.CONTROLLER.values(cp), **P.model_values(cp.model))
    assert P.CONTROLLER.build(ns, model=P.model_params(ns)) == cp


def test_start_values_are_the_dataclass_defaults_in_their_fmu_form():
    start = {b.port.name: b.port.start for b in P.HUMAN.bindings}
    assert start == P.HUMAN.values(HumanTorque())
    assert {b.port.name: b.port.start for b in P.SCHEDULE.bindings} == P.SCHEDULE.values(PressureSchedule())
    assert {b.port.name: b.port.start for b in P.REFERENCE.bindings} == {"gait_frequency": 0.2, "harmonics": 6}
    assert P.REFERENCE.build(SimpleNamespace(gait_frequency=0.2, harmonics=6)) == GaitReference.fit(0.2, 6)


def test_choices_are_booleans_at_the_fmu_boundary():
    assert P.VALVE_FLOW.values(SETUP.plant.valve)["deadband"] is True
    assert P.VALVE_FLOW.values(replace(SETUP.plant.valve, model="ideal"))["deadband"] is False
    assert P.CONTROLLER.values(SETUP.controller)["acceleration_measured"] is False
    assert P.HUMAN.values(SETUP.human)["obstruct"] is True
    assert P.SENSORS.values(SETUP.sensors)["realistic"] is True
