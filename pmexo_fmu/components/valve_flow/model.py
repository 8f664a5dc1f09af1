"""Stage 1: flow through the proportional valves (eq 10-11, 51).

Each side of the antagonistic pair has one 3/5 proportional valve. Its signed
equivalent area ``A`` connects the muscle to the supply (``A > 0``, inflation) or
to the atmosphere (``A < 0``, deflation). The mass flow is compressible orifice
flow, choked or unchoked by the pressure ratio (eq 11 in its standard form,
D8). Flow runs from the higher to the lower pressure whatever the
sign of ``A``, so reverse flow (muscle above supply, or below atmosphere) is
handled by the same law.

Standard library only: this module travels inside the FMUs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ...errors import ModelDomainError
from ..shared.common import P_GAUGE_MAX, GasParams, require, require_finite

VALVE_MODELS = ("ideal", "deadband")


@dataclass(frozen=True)
class ValveParams:
    """Valve and supply constants (TABLE I, eq 51, D7, D8, D13)."""

    A_max: float = 2.84e-5
    """Largest equivalent orifice area, m^2 (TABLE I)."""
    P_s: float = 606.0e3
    """Supply pressure, Pa **gauge** (TABLE I read as gauge: D7)."""
    C_f: float = 0.7
    """Discharge coefficient, - (not in the paper: D8)."""
    C_r: float = 0.528
    """Critical pressure ratio between choked and unchoked flow, - (TABLE I)."""
    laminar_ratio: float = 0.999
    """Pressure ratio above which the unchoked law is replaced by its linear
    interpolation to zero flow at ratio 1. The printed law has an infinite slope
    at ratio 1 (D8), which makes the pressure ODE non-Lipschitz; the
    linear piece removes that with a flow change of < 0.1 % of the choked flow.
    Set to 1.0 for the printed law."""
    model: str = "ideal"
    """``"ideal"``: the plant takes the commanded area. ``"deadband"``: the area
    follows the voltage of eq 51 through its outer branches only, with no flow
    between 4.745 V and 5.255 V (D13)."""
    U_slope: float = 178592.0
    """Slope of the outer branches of eq 51, V/m^2."""
    U_open: float = 5.255
    """Offset of the supply branch of eq 51 (start of inflation), V."""
    U_exhaust: float = 4.745
    """Offset of the exhaust branch of eq 51 (start of deflation), V."""
    U_center_slope: float = 1.0e6
    """Slope of the centre branch of eq 51, V/m^2."""
    U_center: float = 5.0
    """Voltage of the closed valve, V (eq 51)."""
    center_band: float = 0.02
    """Half-width of the centre branch of eq 51 as a fraction of ``A_max``."""
    U_min: float = 0.0
    """Lowest valve voltage, V (D13)."""
    U_max: float = 10.0
    """Highest valve voltage, V (D13)."""

    def __post_init__(self):
        require_finite(self)
        o = "ValveParams"
        require(o, "A_max", self.A_max, self.A_max > 0.0, "must be > 0 m^2")
        require(o, "P_s", self.P_s, 0.0 < self.P_s <= P_GAUGE_MAX,
                f"must be > 0 and at most {P_GAUGE_MAX:g} Pa gauge (the models' pressure range)")
        require(o, "C_f", self.C_f, 0.0 < self.C_f <= 1.0, "must be in (0, 1]")
        require(o, "C_r", self.C_r, 0.0 < self.C_r < 1.0, "must be in (0, 1)")
        require(
            o, "laminar_ratio", self.laminar_ratio,
            self.C_r < self.laminar_ratio <= 1.0, "must be in (C_r, 1]",
        )
        require(o, "model", self.model, self.model in VALVE_MODELS, f"must be one of {VALVE_MODELS}")
        require(o, "U_max", self.U_max, self.U_max > self.U_min, "must be > U_min")
        require(o, "U_exhaust", self.U_exhaust, self.U_exhaust <= self.U_open, "must be <= U_open")


def _unchoked(ratio: float, p_up_abs: float, gas: GasParams, valve: ValveParams) -> float:
    g = gas.gamma
    root = ratio ** (2.0 / g) - ratio ** ((g + 1.0) / g)
    return (
        valve.C_f * p_up_abs * math.sqrt(2.0 * g / (gas.R * gas.T * (g - 1.0)))
        * math.sqrt(max(root, 0.0))
    )


def flow_function(p_up_abs: float, p_down_abs: float, gas: GasParams, valve: ValveParams) -> float:
    """Mass flux per unit area Lambda(P_u, P_d), kg/(s m^2) (eq 11, D8).

    ``p_up_abs >= p_down_abs > 0``, both absolute Pa.
    Choked (P_d/P_u <= C_r): C_f P_u sqrt(g/(RT)) (2/(g+1))^((g+1)/(2(g-1))).
    Unchoked: C_f P_u sqrt(2g/(RT(g-1))) sqrt((P_d/P_u)^(2/g) - (P_d/P_u)^((g+1)/g)),
    linearised to zero above ``valve.laminar_ratio``.
    """
    if not p_down_abs > 0.0:
        raise ModelDomainError("p_down_abs", p_down_abs, "absolute pressure must be > 0 Pa", "valve")
    if p_up_abs < p_down_abs:
        raise ModelDomainError("p_up_abs", p_up_abs, f"must be >= p_down_abs = {p_down_abs!r}", "valve")
    ratio = p_down_abs / p_up_abs
    g = gas.gamma
    if ratio <= valve.C_r:
        return (
            valve.C_f * p_up_abs * math.sqrt(g / (gas.R * gas.T))
            * (2.0 / (g + 1.0)) ** ((g + 1.0) / (2.0 * (g - 1.0)))
        )
    b = valve.laminar_ratio
    if ratio <= b:
        return _unchoked(ratio, p_up_abs, gas, valve)
    return _unchoked(b, p_up_abs, gas, valve) * (1.0 - ratio) / (1.0 - b)


def orifice_mass_flow(area: float, p1_abs: float, p2_abs: float, gas: GasParams, valve: ValveParams) -> float:
    """Signed mass flow from port 1 to port 2 through an orifice, kg/s.

    ``area >= 0`` (m^2); pressures absolute Pa. Negative when p2 > p1.
    """
    if p1_abs >= p2_abs:
        return area * flow_function(p1_abs, p2_abs, gas, valve)
    return -area * flow_function(p2_abs, p1_abs, gas, valve)


def saturate_area(A: float, valve: ValveParams) -> float:
    """Clip a signed area to [-A_max, A_max], m^2."""
    return max(-valve.A_max, min(valve.A_max, A))


def valve_mass_flow(A: float, P_muscle: float, gas: GasParams, valve: ValveParams) -> float:
    """Mass flow into one side's muscles, kg/s (eq 10).

    ``A`` is the signed equivalent area (m^2), saturated at +-A_max: > 0 opens the
    muscle to the supply, < 0 to the atmosphere. ``P_muscle`` is gauge Pa.
    """
    A = saturate_area(A, valve)
    p_m = P_muscle + gas.P_atm
    if not (p_m > 0.0 and math.isfinite(p_m)):
        raise ModelDomainError(
            "P_muscle", P_muscle, f"must be finite with a positive absolute pressure (> {-gas.P_atm:g} Pa gauge)",
            "valve",
        )
    if not math.isfinite(A):
        raise ModelDomainError("A", A, "valve area must be finite", "valve")
    if A >= 0.0:
        return orifice_mass_flow(A, valve.P_s + gas.P_atm, p_m, gas, valve)
    return orifice_mass_flow(-A, gas.P_atm, p_m, gas, valve)


def valve_voltage(A: float, valve: ValveParams) -> float:
    """Valve voltage for a commanded area, V (eq 51), clipped to [U_min, U_max].

    As printed, eq 51 jumps backwards at +-center_band*A_max and exceeds 10 V at
    A_max (D13); the clip keeps the voltage in the valve's range.
    """
    band = valve.center_band * valve.A_max
    if A > band:
        U = valve.U_slope * A + valve.U_open
    elif A < -band:
        U = valve.U_slope * A + valve.U_exhaust
    else:
        U = valve.U_center_slope * A + valve.U_center
    return max(valve.U_min, min(valve.U_max, U))


def area_from_voltage(U: float, valve: ValveParams) -> float:
    """Physical area of a dead-band valve at voltage U, m^2 (D13).

    The outer branches of eq 51 inverted; no flow between ``U_exhaust`` and
    ``U_open``. Saturated at +-A_max.
    """
    if U >= valve.U_open:
        A = (U - valve.U_open) / valve.U_slope
    elif U <= valve.U_exhaust:
        A = (U - valve.U_exhaust) / valve.U_slope
    else:
        A = 0.0
    return saturate_area(A, valve)


def effective_area(A_cmd: float, valve: ValveParams) -> float:
    """Area the valve actually opens for a commanded area, m^2.

    ``valve.model == "ideal"``: the saturated command. ``"deadband"``: the command
    goes through the voltage map (eq 51) and back through the dead-band valve.
    """
    if valve.model == "ideal":
        return saturate_area(A_cmd, valve)
    return area_from_voltage(valve_voltage(A_cmd, valve), valve)
