"""The GaitReference FMU's parameters: each bound once to a field of its model dataclass (see ``shared/params.py``)."""

from __future__ import annotations

from ..shared.params import INT, group
from .model import HARMONICS, GaitReference, PressureSchedule

REFERENCE = group(
    GaitReference,
    ("frequency", "Hz", "gait-cycle frequency (Fig 3: 0.2 Hz)", 0.0, None, dict(port="gait_frequency")),
    ("harmonics", "", "Fourier harmonics of the fit", 1, 24, INT),
    factory=GaitReference.fit, defaults={"frequency": GaitReference().frequency, "harmonics": HARMONICS},
)
"""The gait reference, fitted in the FMU to the curve it carries (D15)."""

SCHEDULE = group(
    PressureSchedule,
    ("levels", "", "set points as TIME_S:PA pairs, comma separated", None, None,
     dict(port="p0_schedule", type="String", encode=PressureSchedule.levels_text,
          decode=PressureSchedule.parse_levels)),
    ("ramp", "s", "duration of each set-point change (0: a step)", 0.0, None, dict(port="p0_ramp")),
)
