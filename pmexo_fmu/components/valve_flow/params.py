"""The ValveFlow FMU's parameters: each bound once to a field of its model dataclass (see ``shared/params.py``)."""

from __future__ import annotations

from ..shared.common import P_GAUGE_MAX
from ..shared.params import choice, group
from .model import ValveParams

VALVE = group(
    ValveParams,
    ("A_max", "m2", "largest equivalent valve area (TABLE I)", 0.0, None),
    ("P_s", "Pa", "supply pressure, gauge (TABLE I, D7)", 0.0, P_GAUGE_MAX),
    ("C_f", "1", "discharge coefficient (D8)", 0.0, 1.0),
    ("C_r", "1", "critical pressure ratio, choked below (TABLE I)", 0.0, 1.0),
    ("laminar_ratio", "1", "pressure ratio above which the flow is linearised to zero (eq 11 regularised)", 0.0, 1.0),
)
"""The valve as the controller's model knows it: an ideal valve."""

VALVE_FLOW = VALVE + group(
    ValveParams,
    ("model", "", "valve opens by the voltage of eq 51 with a 4.745-5.255 V dead band (else: ideal area)", None, None,
     dict(port="deadband", **choice("deadband", "ideal"))),
)
"""The plant's valve: ideal or with a dead band (D13)."""
