"""The GaitAssessment FMU's parameters: each bound once to a field of its model dataclass (see ``shared/params.py``)."""

from __future__ import annotations

from ..shared.common import P_GAUGE_MAX
from ..shared.params import group
from .model import AssessmentParams

ASSESSMENT = group(
    AssessmentParams,
    ("P_min", "Pa", "lowest set point, gauge (the paper's 180 kPa)", 0.0, P_GAUGE_MAX),
    ("P_max", "Pa", "highest set point, gauge (the paper's 360 kPa)", 0.0, P_GAUGE_MAX),
    ("P_start", "Pa", "set point before the first assessment, gauge", 0.0, P_GAUGE_MAX),
    ("tolerance", "rad", "per-cycle RMS tracking error that asks for no assistance (assumed 1 deg, D24)", 0.0, None),
    ("gain", "Pa/rad", "target rise per rad of RMS error above the tolerance (assumed, D24)", 0.0, None),
    ("forgetting", "1", "forgetting factor per gait cycle (assumed 0.9, D24)", 0.0, 1.0),
    ("rate_limit", "Pa/s", "largest slope of the set point (assumed k2/5, D24)", 0.0, None),
    ("frequency", "Hz", "gait-cycle frequency: the assessment window is one cycle", 0.0, None,
     dict(port="gait_frequency")),
    ("period", "s", "sampling period (the controller's 100 Hz)", 0.0, None),
)
"""The assist-as-needed law of the GaitAssessment FMU (D24)."""
