"""Stage 4: load dynamics of the knee joint (eq 3, D6).

``J theta'' = tau + tau_h - xi theta' - G sin(theta - theta_h)``

``theta`` is the knee flexion angle (0 with thigh and shank aligned, positive
flexing), ``tau`` the muscles' net torque, ``tau_h`` the torque the human applies
to the joint (positive flexing), ``theta_h`` the thigh's angle from the vertical
(0 standing). Gravity restores the shank towards hanging straight: this is eq 3
read with ``theta_h`` measured from the upward vertical, and ``G`` is a torque
(TABLE I prints N).

Standard library only: this module travels inside the FMUs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .common import require, require_finite


@dataclass(frozen=True)
class LoadParams:
    """Inertia, friction and gravity of the moving joint (TABLE I, D6, D17)."""

    J: float = 0.2
    """Moment of inertia about the knee axis, kg m^2 (TABLE I: the mechanism alone)."""
    xi: float = 0.0
    """Viscous friction, N m s/rad (neglected in the paper)."""
    G: float = 20.0
    """Largest gravity torque, N m (TABLE I, read as a torque: D6)."""
    theta_h: float = 0.0
    """Thigh angle from the vertical, rad (0 standing)."""

    def __post_init__(self):
        require_finite(self)
        require("LoadParams", "J", self.J, self.J > 0.0, "must be > 0 kg m^2")
        require("LoadParams", "xi", self.xi, self.xi >= 0.0, "must be >= 0 N m s/rad")
        require("LoadParams", "G", self.G, self.G >= 0.0, "must be >= 0 N m")


def gravity_torque(theta: float, lp: LoadParams) -> float:
    """Gravity torque on the knee, N m, positive flexing: -G sin(theta - theta_h)."""
    return -lp.G * math.sin(theta - lp.theta_h)


def knee_acceleration(theta: float, dtheta: float, tau: float, tau_h: float, lp: LoadParams) -> float:
    """Angular acceleration of the knee, rad/s^2 (eq 3)."""
    return (tau + tau_h - lp.xi * dtheta + gravity_torque(theta, lp)) / lp.J
