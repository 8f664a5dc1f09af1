"""Stage 4: load dynamics of the knee joint (eq 3, D6).

``J theta'' = tau + tau_h - xi theta' - G sin(theta - theta_h)``

``theta`` is the knee flexion angle (0 with thigh and shank aligned, positive
flexing), ``tau`` the muscles' net torque, ``tau_h`` the torque the human applies
to the joint (positive flexing), ``theta_h`` the thigh's angle from the vertical
(0 standing). End stops (D20) bound the joint: a stiff spring-damper acts
beyond a slight hyperextension and beyond full flexion. Gravity restores the shank towards hanging straight: this is eq 3
read with ``theta_h`` measured from the upward vertical, and ``G`` is a torque
(TABLE I prints N).

Standard library only: this module travels inside the FMUs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..shared.common import require, require_finite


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
    stop_extension: float = math.radians(-5.0)
    """End stop in extension, rad (assumption, D20: a slight hyperextension, -5 deg)."""
    stop_flexion: float = math.radians(110.0)
    """End stop in flexion, rad (assumption, D20: ~110 deg, beyond the gait's 61 deg)."""
    stop_stiffness: float = 1000.0
    """Stiffness of either end stop, N m/rad (assumption, D20: 50 N m push in 2.9 deg)."""
    stop_damping: float = 30.0
    """Damping of either end stop while it is engaged, N m s/rad (assumption, D20)."""

    def __post_init__(self):
        require_finite(self)
        require("LoadParams", "J", self.J, self.J > 0.0, "must be > 0 kg m^2")
        require("LoadParams", "xi", self.xi, self.xi >= 0.0, "must be >= 0 N m s/rad")
        require("LoadParams", "G", self.G, self.G >= 0.0, "must be >= 0 N m")
        require("LoadParams", "stop_flexion", self.stop_flexion, self.stop_flexion > self.stop_extension,
                "must be above stop_extension")
        require("LoadParams", "stop_stiffness", self.stop_stiffness, self.stop_stiffness >= 0.0,
                "must be >= 0 N m/rad")
        require("LoadParams", "stop_damping", self.stop_damping, self.stop_damping >= 0.0,
                "must be >= 0 N m s/rad")


def gravity_torque(theta: float, lp: LoadParams) -> float:
    """Gravity torque on the knee, N m, positive flexing: -G sin(theta - theta_h)."""
    return -lp.G * math.sin(theta - lp.theta_h)


def stop_torque(theta: float, dtheta: float, lp: LoadParams) -> float:
    """Torque of the end stops on the knee, N m, positive flexing (D20).

    Zero between the stops; beyond one, a spring-damper that only pushes back
    towards the range (it never pulls the joint into the stop).
    """
    if theta < lp.stop_extension:
        return max(0.0, lp.stop_stiffness * (lp.stop_extension - theta) - lp.stop_damping * dtheta)
    if theta > lp.stop_flexion:
        return min(0.0, -lp.stop_stiffness * (theta - lp.stop_flexion) - lp.stop_damping * dtheta)
    return 0.0


def knee_acceleration(theta: float, dtheta: float, tau: float, tau_h: float, lp: LoadParams) -> float:
    """Angular acceleration of the knee, rad/s^2 (eq 3, with the end stops of D20)."""
    return (tau + tau_h - lp.xi * dtheta + gravity_torque(theta, lp) + stop_torque(theta, dtheta, lp)) / lp.J
