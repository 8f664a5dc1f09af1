"""The MuscleForce FMU's parameters: each bound once to a field of its model dataclass (see ``shared/params.py``)."""

from __future__ import annotations

from ..shared.params import BOOL, choice, group
from .model import ForceParams

FORCE = group(
    ForceParams,
    ("F0", "N", "force law: force at zero contraction and pressure (eq 6)", None, None),
    ("F1", "N/bar", "force law: force per gauge bar (eq 6)", None, None),
    ("K0_low", "N/m", "force law: stiffness, low-pressure piece (eq 6)", None, None),
    ("K1_low", "N/(m.bar)", "force law: stiffness per bar, low-pressure piece (eq 6)", None, None),
    ("K0_high", "N/m", "force law: stiffness, high-pressure piece (eq 6)", None, None),
    ("K1_high", "N/(m.bar)", "force law: stiffness per bar, high-pressure piece (eq 6)", None, None),
    ("B0_inflation", "N.s/m", "force law: damping while inflating (eq 6)", None, None),
    ("B1_inflation", "N.s/(m.bar)", "force law: damping per bar while inflating (eq 6)", None, None),
    ("B0_deflation", "N.s/m", "force law: damping while deflating (eq 6)", None, None),
    ("B1_deflation", "N.s/(m.bar)", "force law: damping per bar while deflating (eq 6)", None, None),
    ("k_switch_bar", "bar", "gauge pressure of the K(P) switch as printed (eq 6)", None, None),
    ("k_switch", "", "switch K(P) where its pieces meet (~1.818 bar) instead of at k_switch_bar", None, None,
     dict(port="k_switch_continuous", **choice("continuous", "paper"))),
    ("cable_slack", "", "clip each muscle's force at >= 0 (a cable cannot push)", None, None, BOOL),
)
