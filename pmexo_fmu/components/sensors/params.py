"""The Sensors FMU's parameters: each bound once to a field of its model dataclass (see ``shared/params.py``)."""

from __future__ import annotations

from ..shared.params import INT, choice, group
from .model import SensorParams

SENSORS = group(
    SensorParams,
    ("mode", "", "quantise, add noise and estimate by filtered differences (else: the plant's own values)",
     None, None, dict(port="realistic", **choice("realistic", "ideal"))),
    ("period", "s", "sampling period (1 kHz, section IV)", 0.0, None),
    ("angle_quantum", "rad", "encoder resolution (assumed: 12 bits per turn, D21)", 0.0, None),
    ("pressure_noise", "Pa", "standard deviation of the pressure noise (assumed, D21)", 0.0, None),
    ("velocity_cutoff", "Hz", "cutoff of the velocity filter (assumed, D21)", 0.0, None),
    ("acceleration_cutoff", "Hz", "cutoff of the acceleration filter (assumed, D21)", 0.0, None),
    ("seed", "", "seed of the pressure noise", 0, None, INT),
)
