"""Stage 3: force of the muscles and the net joint torque (eq 2, 4-7).

Each muscle follows the modified Reynolds model fitted in the paper (eq 6), read
as ``L = F(P) + B(P) dx/dt + K(P) x`` (D2) with ``P`` in gauge bar,
``x`` the contraction (m) and ``L`` the cable force (N). The muscle mass term
``M x''`` of eq 4 is dropped, as the paper does (moving mass < 5 % of the shank).

- ``K(P)`` is piecewise linear with a jump at 2 bar as printed, or switched at the
  intersection of its pieces (~1.818 bar) where it is continuous (D3).
- ``B(P)`` uses the inflation or deflation coefficients by the side's flow
  direction, keeping the last one while the flow is zero (D5).
- A cable cannot push: ``L >= 0`` (D4).

Net torque (eq 7): ``tau = n r (L_F - L_E)`` with ``n`` muscles per side.

Standard library only: this module travels inside the FMUs.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..shared.common import PA_PER_BAR, MuscleGeometry, require, require_finite
from ..muscle_pressure.model import contraction_rates, contractions

K_SWITCHES = ("paper", "continuous")


@dataclass(frozen=True)
class ForceParams:
    """Fitted coefficients of the muscle force law (eq 6), P in gauge bar."""

    F0: float = 194.8
    """Force at zero contraction and pressure, N."""
    F1: float = 204.0
    """Force per bar, N/bar."""
    K0_low: float = -63382.0
    """Stiffness of the low-pressure piece (0.6-2 bar), N/m."""
    K1_low: float = 25085.0
    """Stiffness per bar of the low-pressure piece, N/(m bar)."""
    K0_high: float = -16352.0
    """Stiffness of the high-pressure piece (2-6 bar), N/m."""
    K1_high: float = -787.9
    """Stiffness per bar of the high-pressure piece, N/(m bar)."""
    B0_inflation: float = -6275.0
    """Damping while inflating, N s/m."""
    B1_inflation: float = 946.4
    """Damping per bar while inflating, N s/(m bar)."""
    B0_deflation: float = 763.9
    """Damping while deflating, N s/m."""
    B1_deflation: float = -91.04
    """Damping per bar while deflating, N s/(m bar)."""
    k_switch: str = "paper"
    """Where K(P) changes piece: ``"paper"`` at ``k_switch_bar`` (2 bar, a jump of
    ~4.7 kN/m), ``"continuous"`` where the pieces intersect (D3)."""
    k_switch_bar: float = 2.0
    """Switch pressure of the ``"paper"`` K(P), gauge bar (eq 6)."""
    cable_slack: bool = True
    """Clip each muscle's force at >= 0: a cable cannot push (D4)."""

    def __post_init__(self):
        require_finite(self)
        require("ForceParams", "k_switch", self.k_switch, self.k_switch in K_SWITCHES,
                f"must be one of {K_SWITCHES}")
        if self.k_switch == "continuous":
            require("ForceParams", "K1_low", self.K1_low, self.K1_low != self.K1_high,
                    "the K(P) pieces must not be parallel for a continuous switch")

    @property
    def switch_bar(self) -> float:
        """Gauge bar at which K(P) changes from the low to the high piece."""
        if self.k_switch == "paper":
            return self.k_switch_bar
        return (self.K0_high - self.K0_low) / (self.K1_low - self.K1_high)


def stiffness(p_bar: float, fp: ForceParams) -> tuple[float, float]:
    """K(P) in N/m and dK/dP in N/(m bar) at gauge ``p_bar`` (eq 6)."""
    if p_bar <= fp.switch_bar:
        return fp.K0_low + fp.K1_low * p_bar, fp.K1_low
    return fp.K0_high + fp.K1_high * p_bar, fp.K1_high


def damping(p_bar: float, inflating: bool, fp: ForceParams) -> tuple[float, float]:
    """B(P) in N s/m and dB/dP in N s/(m bar) at gauge ``p_bar`` (eq 6)."""
    if inflating:
        return fp.B0_inflation + fp.B1_inflation * p_bar, fp.B1_inflation
    return fp.B0_deflation + fp.B1_deflation * p_bar, fp.B1_deflation


def force_law(P: float, x: float, dx: float, inflating: bool, fp: ForceParams) -> float:
    """Unclipped force of one muscle, N: F(P) + B(P) dx + K(P) x (eq 4-6).

    ``P`` gauge Pa, ``x`` contraction m, ``dx`` contraction speed m/s.
    """
    p = P / PA_PER_BAR
    K, _ = stiffness(p, fp)
    B, _ = damping(p, inflating, fp)
    return fp.F0 + fp.F1 * p + B * dx + K * x


def force_law_dP(P: float, x: float, dx: float, inflating: bool, fp: ForceParams) -> float:
    """d(force_law)/dP of one muscle, N/Pa, on the current K and B pieces."""
    p = P / PA_PER_BAR
    _, dK = stiffness(p, fp)
    _, dB = damping(p, inflating, fp)
    return (fp.F1 + dB * dx + dK * x) / PA_PER_BAR


def muscle_force(P: float, x: float, dx: float, inflating: bool, fp: ForceParams) -> float:
    """Cable force of one muscle, N: the force law, clipped at >= 0 if ``fp.cable_slack``."""
    L = force_law(P, x, dx, inflating, fp)
    if fp.cable_slack and L < 0.0:
        return 0.0
    return L


def muscle_forces(
    P_F: float, P_E: float, theta: float, dtheta: float,
    inflating_F: bool, inflating_E: bool, geo: MuscleGeometry, fp: ForceParams,
) -> tuple[float, float]:
    """Cable force of one flexor and one extensor muscle (L_F, L_E), N."""
    x_F, x_E = contractions(theta, geo)
    dx_F, dx_E = contraction_rates(dtheta, geo)
    return (
        muscle_force(P_F, x_F, dx_F, inflating_F, fp),
        muscle_force(P_E, x_E, dx_E, inflating_E, fp),
    )


def joint_torque(L_F: float, L_E: float, geo: MuscleGeometry) -> float:
    """Net muscle torque on the knee, N m, positive flexing (eq 7)."""
    return geo.muscles_per_side * geo.r * (L_F - L_E)


def flow_mode(mdot: float, previous: bool) -> bool:
    """Hysteresis mode of one side: True while inflating (D5).

    Decided by the sign of the mass flow into the muscles; unchanged while the
    flow is exactly zero.
    """
    if mdot > 0.0:
        return True
    if mdot < 0.0:
        return False
    return previous
