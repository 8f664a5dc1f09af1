"""Constants and parameters shared by several stages of the plant.

Units are SI throughout: m, kg, s, rad, Pa, K. Pressures named ``P_*`` without
qualification are **gauge** Pa (D7); functions that need absolute
pressure say so in their argument names (``p_abs``). The force law alone works in
gauge bar, as the paper's fit does (eq 6).

``Dn`` in this package's docstrings and in the FMUs' descriptions names decision n
of the model documentation (``docs/model.md``, section Decisions): each place
where the project reads the paper's garbled or contradictory text, with its reason.

Standard library only: this module travels inside the FMUs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from ...errors import ParameterError

PA_PER_BAR = 1.0e5
"""Pa in one bar: the force law (eq 6) is fitted in gauge bar."""

P_GAUGE_MIN = -1.0e5
"""Lowest gauge pressure the models take, Pa (1 kPa absolute: below it the gas laws of eq 8-11 break down)."""
P_GAUGE_MAX = 1.0e6
"""Highest gauge pressure the models take, Pa (10 bar: far above the supply; the force fit stops at 6 bar)."""

G_ACCEL = 9.81
"""Standard gravity, m/s^2 (used only for the subjects' leg weight)."""


def require(owner: str, name: str, value: float, ok: bool, requirement: str) -> None:
    """Raise :class:`ParameterError` naming ``owner.name`` unless ``ok``."""
    if not ok:
        raise ParameterError(owner, name, value, requirement)


def require_finite(obj) -> None:
    """Every float field of a parameter dataclass must be finite."""
    for f in fields(obj):
        v = getattr(obj, f.name)
        if isinstance(v, float) and not math.isfinite(v):
            raise ParameterError(type(obj).__name__, f.name, v, "must be finite")


@dataclass(frozen=True)
class GasParams:
    """Air and ambient conditions (TABLE I, D8)."""

    gamma: float = 1.4
    """Ratio of specific heats, - (TABLE I)."""
    R: float = 287.0
    """Specific gas constant of air, J/(kg K) (TABLE I)."""
    T: float = 293.15
    """Gas temperature, K (not in the paper: D8)."""
    P_atm: float = 101.0e3
    """Atmospheric pressure, Pa absolute (TABLE I)."""

    def __post_init__(self):
        require_finite(self)
        o = "GasParams"
        require(o, "gamma", self.gamma, self.gamma > 1.0, "must be > 1")
        require(o, "R", self.R, self.R > 0.0, "must be > 0 J/(kg K)")
        require(o, "T", self.T, self.T > 0.0, "must be > 0 K")
        require(o, "P_atm", self.P_atm, self.P_atm > 0.0, "must be > 0 Pa")


@dataclass(frozen=True)
class MuscleGeometry:
    """Kinematics and volume of the antagonistic muscle pairs (eq 2, 9; TABLE I).

    Two identical muscles act on each side (flexion F, extension E), pulling a
    cable over a pulley of radius ``r``.
    """

    r: float = 0.03
    """Moment arm of the cables, m (TABLE I)."""
    theta_F0: float = 0.0
    """Knee angle at which the flexor pair has no contraction, rad (TABLE I, D1)."""
    theta_E0: float = math.pi / 2.0
    """Knee angle at which the extensor pair has no contraction, rad (TABLE I, D1)."""
    a1: float = -0.01172
    """Volume fit, m (eq 9, TABLE I)."""
    a2: float = 2.803e-3
    """Volume fit, m^2 (eq 9, TABLE I)."""
    a3: float = 9.21e-5
    """Volume fit, m^3 (eq 9, TABLE I)."""
    muscles_per_side: int = 2
    """Muscles in parallel on each side (section II-A: four muscles, two valves)."""

    def __post_init__(self):
        require_finite(self)
        o = "MuscleGeometry"
        require(o, "r", self.r, self.r > 0.0, "must be > 0 m")
        require(o, "a3", self.a3, self.a3 > 0.0, "must be > 0 m^3 (volume at zero contraction)")
        require(
            o, "muscles_per_side", self.muscles_per_side,
            isinstance(self.muscles_per_side, int) and self.muscles_per_side >= 1,
            "must be an integer >= 1",
        )
