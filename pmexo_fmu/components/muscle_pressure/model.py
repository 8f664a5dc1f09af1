"""Stage 2: pressure dynamics of the muscles (eq 2, 8, 9).

Contraction from the knee angle (eq 2, with D1's angles):
``x_F = r (theta - theta_F0)``, ``x_E = r (theta_E0 - theta)``.
Volume of the two muscles of one side (eq 9): ``V = n (a1 x^2 + a2 x + a3)``.
Adiabatic filling (eq 8): ``dP/dt = (gamma R T mdot - gamma P_abs dV/dt) / V``.

Standard library only: this module travels inside the FMUs.
"""

from __future__ import annotations

from ...errors import ModelDomainError
from ..shared.common import GasParams, MuscleGeometry


def contractions(theta: float, geo: MuscleGeometry) -> tuple[float, float]:
    """Contraction of the flexor and extensor muscles (x_F, x_E), m (eq 2)."""
    return geo.r * (theta - geo.theta_F0), geo.r * (geo.theta_E0 - theta)


def contraction_rates(dtheta: float, geo: MuscleGeometry) -> tuple[float, float]:
    """Contraction speeds (dx_F/dt, dx_E/dt), m/s (time derivative of eq 2)."""
    return geo.r * dtheta, -geo.r * dtheta


def muscle_volume(x: float, geo: MuscleGeometry) -> float:
    """Air volume of one side's muscles at contraction ``x`` (m), m^3 (eq 9)."""
    V = geo.muscles_per_side * ((geo.a1 * x + geo.a2) * x + geo.a3)
    if not V > 0.0:
        raise ModelDomainError(
            "x", x, "the volume fit of eq 9 is not positive at this contraction", "muscle_pressure"
        )
    return V


def volume_rate(x: float, dx: float, geo: MuscleGeometry) -> float:
    """dV/dt of one side's muscles, m^3/s (derivative of eq 9)."""
    return geo.muscles_per_side * (2.0 * geo.a1 * x + geo.a2) * dx


def pressure_rate(P: float, mdot: float, V: float, dV: float, gas: GasParams) -> float:
    """dP/dt of one side, Pa/s (eq 8).

    ``P`` gauge Pa (the law uses the absolute pressure), ``mdot`` kg/s into the
    muscles, ``V`` m^3, ``dV`` m^3/s.
    """
    return gas.gamma * (gas.R * gas.T * mdot - (P + gas.P_atm) * dV) / V


def pressure_rates(
    P_F: float, P_E: float, mdot_F: float, mdot_E: float,
    theta: float, dtheta: float, geo: MuscleGeometry, gas: GasParams,
) -> tuple[float, float]:
    """(dP_F/dt, dP_E/dt), Pa/s, for both sides at a joint state (eq 2, 8, 9)."""
    x_F, x_E = contractions(theta, geo)
    dx_F, dx_E = contraction_rates(dtheta, geo)
    V_F = muscle_volume(x_F, geo)
    V_E = muscle_volume(x_E, geo)
    return (
        pressure_rate(P_F, mdot_F, V_F, volume_rate(x_F, dx_F, geo), gas),
        pressure_rate(P_E, mdot_E, V_E, volume_rate(x_E, dx_E, geo), gas),
    )
