"""The KneeLoad FMU's parameters: each bound once to a field of its model dataclass (see ``shared/params.py``)."""

from __future__ import annotations

from ..shared.params import group
from .model import LoadParams

LOAD = group(
    LoadParams,
    ("J", "kg.m2", "moment of inertia about the knee (TABLE I: the mechanism)", 0.0, None),
    ("xi", "N.m.s/rad", "viscous friction (neglected in the paper)", 0.0, None),
    ("G", "N.m", "largest gravity torque (TABLE I, D6)", 0.0, None),
    ("theta_h", "rad", "thigh angle from the vertical (0 standing)", None, None),
    ("stop_extension", "rad", "end stop in extension (assumed: -5 deg, D20)", None, None),
    ("stop_flexion", "rad", "end stop in flexion (assumed: 110 deg, D20)", None, None),
    ("stop_stiffness", "N.m/rad", "stiffness of the end stops (assumed, D20)", 0.0, None),
    ("stop_damping", "N.m.s/rad", "damping of an engaged end stop (assumed, D20)", 0.0, None),
)
