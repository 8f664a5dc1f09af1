"""The HumanTorque FMU's parameters: each bound once to a field of its model dataclass (see ``shared/params.py``)."""

from __future__ import annotations

from ..shared.params import INT, choice, group
from .model import HumanTorque

HUMAN = group(
    HumanTorque,
    ("mode", "", "obstruct the flexion in the window (else relaxed)", None, None,
     dict(port="obstruct", **choice("obstruct", "relaxed"))),
    ("magnitude", "N.m", "resisting torque at full effort", 0.0, None),
    ("start", "1", "window start, fraction of the gait cycle", 0.0, 1.0, dict(port="window_start")),
    ("end", "1", "window end, fraction of the gait cycle", 0.0, 1.0, dict(port="window_end")),
    ("ramp", "1", "rise and fall, fraction of the gait cycle", 0.0, 0.5),
    ("frequency", "Hz", "gait-cycle frequency", 0.0, None, dict(port="gait_frequency")),
    ("active_gain", "1", "share of the leg's own torque along the reference at full activity (D24)", 0.0, 2.0),
    ("active_start", "s", "time the subject starts to become active", 0.0, None),
    ("active_end", "s", "time the subject reaches active_gain", 0.0, None),
    ("leg_inertia", "kg.m2", "the subject's shank and foot about the knee (D17)", 0.0, None),
    ("leg_gravity", "N.m", "their largest gravity torque (D17)", 0.0, None),
    ("theta_h", "rad", "thigh angle from the vertical (D6)", None, None),
    ("harmonics", "", "Fourier harmonics of the reference the subject follows", 1, 24, INT),
)
