"""The pmexo FMUs: one pythonfmu slave class per plant stage, the controller and
the scenario sources.

Importing this package needs pythonfmu (every built FMU carries a copy of it)
and the standard library only.
"""

import importlib

FMU_CLASSES = {
    "ValveFlow": "stages",
    "MusclePressure": "stages",
    "MuscleForce": "stages",
    "KneeLoad": "stages",
    "Sensors": "control",
    "SlidingModeController": "control",
    "GaitReference": "control",
    "HumanTorque": "control",
    "GaitAssessment": "control",
}
"""FMU model name -> module of ``pmexo_fmu.slaves`` that defines its class."""


def fmu_class(name: str):
    """The slave class of an FMU by its model name."""
    if name not in FMU_CLASSES:
        raise KeyError(f"unknown FMU {name!r}; the pmexo FMUs are {sorted(FMU_CLASSES)}")
    return getattr(importlib.import_module(f"{__name__}.{FMU_CLASSES[name]}"), name)
