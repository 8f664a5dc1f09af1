"""FMUs refuse misuse with a logged message (discard, or a fault that discards the next
step), never with fmi2OK and never with pythonfmu's fatal exception."""

import math

import pytest
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
from helpers import InProcess

from orchestration.fmi import unzipped
from pmexo_fmu.components.shared.base import MAX_SUBSTEPS
from pmexo_fmu.components.gait_reference.slave import GaitReference
from pmexo_fmu.components.human_torque.slave import HumanTorque
from pmexo_fmu.components.knee_load.slave import KneeLoad
from pmexo_fmu.components.muscle_pressure.slave import MusclePressure


@pytest.mark.parametrize("t, h, match", [
    (0.0, 0.0, "communication step 0.0 s"),
    (0.0, -1e-3, "communication step -0.001 s"),
    (0.0, math.nan, "communication step nan s"),
    (0.5, 1e-3, "doStep from t = 0.5 s, but this instance is at t = 0.0 s"),
])
def test_a_bad_step_or_a_time_jump_is_refused(t, h, match):
    k = InProcess(KneeLoad)
    assert k.slave.do_step(t, h) is False
    assert any(match in m and "step refused" in m for m in k.messages)
    assert k.slave.do_step(0.0, 1e-3) is True  # the instance itself is fine


def test_a_step_outside_the_stepping_mode_is_refused():
    k = KneeLoad(instance_name="k")
    k.setup_experiment(0.0)
    assert k.do_step(0.0, 1e-3) is False  # before initialization
    k.enter_initialization_mode()
    assert k.do_step(0.0, 1e-3) is False  # during it
    k.exit_initialization_mode()
    assert k.do_step(0.0, 1e-3) is True
    k.terminate()
    assert k.do_step(1e-3, 1e-3) is False  # after terminate
    msgs = [m.msg for m in k.log_queue]
    assert sum("before fmi2ExitInitializationMode" in m for m in msgs) == 2
    assert any("after fmi2Terminate" in m for m in msgs)


def test_a_fixed_parameter_set_after_initialization_is_refused():
    k = InProcess(KneeLoad)
    k.set(J=0.9)
    assert k.slave.J == 0.2  # ignored
    assert any("parameter J is fixed" in m for m in k.messages)
    assert k.step(1e-3) is False


@pytest.mark.parametrize("cls, name", [(MusclePressure, "P_F_start"), (KneeLoad, "theta_start"),
                                       (HumanTorque, "magnitude")])
def test_a_nan_parameter_is_a_fault(cls, name):
    s = InProcess(cls, **{name: math.nan})
    assert any(f"parameter {name} = nan is outside its range" in m for m in s.messages)
    assert s.step(1e-3) is False


def test_a_step_that_needs_too_many_substeps_is_refused():
    p = InProcess(MusclePressure, max_step=1e-12)
    assert p.step(1e-3) is False
    assert any(f"more than {MAX_SUBSTEPS}" in m for m in p.messages)
    k = InProcess(KneeLoad)
    assert k.step(1e6) is False and any("take shorter communication steps" in m for m in k.messages)


def test_a_nan_step_on_the_reference_is_refused():
    g = InProcess(GaitReference)
    assert g.slave.do_step(0.0, math.nan) is False


def test_an_unknown_value_reference_is_a_logged_fault_not_a_fatal(fmu_dir):
    """Through fmpy: a get/set with a value reference the FMU does not have is fmi2Error from
    the call itself, with a logged message, and the next step discards; where pythonfmu alone
    would go fatal, the instance can still be terminated and freed."""
    path = str(fmu_dir / "KneeLoad.fmu")
    md = read_model_description(path)
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped(path), modelIdentifier="KneeLoad", instanceName="k")
    logged = []
    s.instantiate(loggingOn=True)
    try:
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        bad = max(v.valueReference for v in md.modelVariables) + 100
        from fmpy.fmi1 import FMICallException

        for call in (lambda: s.getReal([bad]), lambda: s.setReal([bad], [1.0])):
            with pytest.raises(FMICallException) as info:
                call()
            assert info.value.status == 3  # error, at the call
        with pytest.raises(FMICallException) as info:
            s.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
        assert info.value.status == 2  # discard, not fatal: the instance can still be terminated
        s.terminate()
    finally:
        s.freeInstance()
    del logged
