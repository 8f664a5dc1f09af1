"""The pmexo FMUs, one folder each: its physics (``model.py``), its FMU class
(``slave.py``), its parameters (``params.py``), its page and its reference CSV; the C
controller's folder holds its C sources. ``shared/`` holds what they share.

Importing this package needs pythonfmu (every built FMU carries a copy of it)
and the standard library only.
"""

import importlib

FMU_CLASSES = {
    "ValveFlow": "valve_flow.slave",
    "MusclePressure": "muscle_pressure.slave",
    "MuscleForce": "muscle_force.slave",
    "KneeLoad": "knee_load.slave",
    "Sensors": "sensors.slave",
    "SlidingModeController": "sliding_mode_controller.slave",
    "GaitReference": "gait_reference.slave",
    "HumanTorque": "human_torque.slave",
    "GaitAssessment": "gait_assessment.slave",
}
"""FMU model name -> module of ``pmexo_fmu.components`` that defines its class."""


def fmu_class(name: str):
    """The slave class of an FMU by its model name."""
    if name not in FMU_CLASSES:
        raise KeyError(f"unknown FMU {name!r}; the pmexo FMUs are {sorted(FMU_CLASSES)}")
    return getattr(importlib.import_module(f"{__name__}.{FMU_CLASSES[name]}"), name)
