"""The MIMO sliding-mode controller (eq 12-51, D10-D13).

Outputs: knee angle ``y1 = theta`` and average pressure ``y2 = (P_F + P_E)/2``
(eq 14). Sliding surfaces (eq 31-32):

    sigma1 = lam^2 e + 2 lam e' + e''        e = theta - theta_ref
    sigma2 = (P_F + P_E)/2 - P0_ref

or, with ``surface="integral"`` (D23), sigma1 = (d/dt + lam)^3 of the integral z of e,

    sigma1 = e'' + 3 lam e' + 3 lam^2 e + lam^3 z,   z = integral of e dt

Their derivatives (eq 34, with 2 lam where eq 34/37 print lam: D11):

    sigma1' = h1 + s1 + q1 mdot_F + q2 mdot_E
    sigma2' = h2 + s2 + q3 mdot_F + q4 mdot_E

with ``a = theta''`` the knee's acceleration: by default the measured one (an input,
from the 1 kHz sensing; eq 31 defines sigma1 on the actual tracking error, D11), or
the model's L_f^2 y1 (eq 21, ``acceleration="model"``), and

    h1 = da/dtheta theta' + da/dtheta' a + da/dP_F f_F + da/dP_E f_E   (L_f^3 y1)
    s1 = lam^2 e' + 2 lam (a - theta_ref'') - theta_ref'''
         (integral surface: 3 lam^2 e' + 3 lam (a - theta_ref'') + lam^3 e - theta_ref''')
    h2 = (f_F + f_E)/2,  s2 = -P0_ref'
    q1 = da/dP_F g_F, q2 = da/dP_E g_E, q3 = g_F/2, q4 = g_E/2

where ``dP_i/dt = f_i + g_i mdot_i`` is eq 8 split into its drift
``f_i = -gamma P_i,abs V_i'/V_i`` and gain ``g_i = gamma R T / V_i``. Every
partial derivative is taken of the plant as implemented here (eq 4-7 with the
signs of D2, the cable clip, gravity), not of the printed eq 17/26-27.

The paper's inputs are the valve areas, but ``mdot_i = A_i Lambda_i`` and Lambda
depends on the flow direction, i.e. on the sign of the command, as does B(P): the
system is not affine in A (D10). It is affine in the mass flows, so the
law (eq 38-40, 50) is solved for them,

    mdot = Qm^-1 (u_eq + u_rob),  u_eq = -H - S,
    u_rob = -[k1 f sat(sigma1/phi1), k2 sat(sigma2/phi2)],

where ``f`` is 1 with TABLE I's gain (``robust_gain="table"``) and, by default, the inverse of
eq 46's zeta1 at the geometric centre of the plants the gain serves (eq 43-49, D27),

for each assumption of the two flow directions (the previous one first) until the
signs of the solution agree with the assumption (if none does, a flow sits on
the boundary where B switches, and the assumption whose flows contradict it
least is kept). A command the valves cannot give is then brought into their
flow box by the ``saturation`` reading (D25; :func:`allocate` for the first two):

- ``"pressure"`` (the default): sigma2's equation q3 mdot_F + q4 mdot_E = v2 met
  exactly where the box allows, and sigma1's as closely as the box allows along
  it; when sigma2's line misses the box, its nearest corner;
- ``"scale"``: the mass-flow vector scaled down until both valves fit;
- ``"clip"``: each area clipped at +-A_max on its own (the printed "constrained by
  A_max", which gives sigma2 up first).

Under ``pressure`` and ``scale`` the flow-direction resolution sees the flows
after the allocation. Each mass flow is then divided by the Lambda of the
direction it produces, and the area saturated at +-A_max. The valve voltage
follows from eq 51, clipped to 0-10 V.

Standard library only: this module travels inside the FMUs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

from ...errors import ModelDomainError, ParameterError
from ..shared.common import PA_PER_BAR, require, require_finite
from ..muscle_force.model import damping, flow_mode, force_law, force_law_dP, stiffness
from ..knee_load.model import LoadParams, gravity_torque
from ..shared.plant import PlantParams
from ..human_torque.model import SUBJECTS, leg_segment
from ..muscle_pressure.model import contraction_rates, contractions, muscle_volume, volume_rate
from ..valve_flow.model import flow_function, saturate_area, valve_voltage

ACCELERATION_SOURCES = ("measured", "model")
SURFACES = ("standard", "integral")
SATURATIONS = ("pressure", "scale", "clip")
"""Readings of a command the valves cannot give (D25): sigma2 kept first, the flow vector
scaled, or each area clipped on its own."""
ROBUST_GAINS = ("eq49", "table")
"""Readings of sigma1's robust gain (D27): sized by eq 43-49 for the range of strapped legs, or
TABLE I's k1 and phi1 as printed."""
MECHANISM_J = LoadParams().J
"""The mechanism's inertia about the knee, kg m^2 (TABLE I's J, LoadParams' default)."""
HEAVIEST_LEG_J = max(leg_segment(s).inertia for s in SUBJECTS.values())
"""Shank and foot of the heaviest of the paper's subjects about the knee, kg m^2 (S1, 185 cm and
100 kg, through Winter's proportions, D17: 0.683)."""
SATURATION_REQUIREMENT = ("must be one of 'pressure' (sigma2 kept first), 'scale' (the flow vector scaled) "
                          "or 'clip' (each area clipped on its own)")
"""What a saturation reading must be (the C controller's message too)."""


@dataclass(frozen=True)
class ControllerParams:
    """Gains of the SMC (TABLE I as read in D12) and its plant model."""

    lam: float = 8.0
    """Sliding-surface bandwidth lambda, 1/s (TABLE I's 458 deg/s read as 8 rad/s)."""
    k1: float = 1.0e7
    """Robust gain of sigma1, rad/s^3 (TABLE I)."""
    phi1: float = 3.2e5
    """Boundary layer of sigma1, rad/s^2 (TABLE I; only k1/phi1 = 31.25 1/s matters)."""
    k2: float = 5.0e4
    """Robust gain of sigma2, Pa/s (TABLE I, D12)."""
    phi2: float = 8.0e3
    """Boundary layer of sigma2, Pa (TABLE I's 8 read in kPa, D12)."""
    period: float = 0.01
    """Sampling period, s (100 Hz, section IV)."""
    acceleration: str = "measured"
    """theta'' in sigma1: ``"measured"`` (an input: eq 31 is defined on the actual tracking
    error, D11) or ``"model"`` (L_f^2 y1, eq 21)."""
    surface: str = "standard"
    """sigma1: ``"standard"`` (eq 31) or ``"integral"``, (d/dt + lam)^3 of the integral of e (D23),
    the surface the paper rejects for safety; off by default."""
    integral_limit: float = 0.0
    """Anti-windup of the integral surface: |integral of e| is clamped at this, rad s; 0 (the
    default): no clamp, the accumulation the paper warns of (D23)."""
    robust_gain: str = "eq49"
    """sigma1's robust gain (D27): ``"eq49"`` multiplies k1 by 1/zeta1, the inverse of eq 46's
    control-effect ratio taken at the geometric centre of the plants the gain serves (eq 43-44:
    ``sqrt(J_plant_min J_plant_max) / J``), so that eq 48-49 hold with TABLE I's gain for every
    inertia in ``[J_plant_min, J_plant_max]`` to within eq 44's beta; ``"table"``: k1 as printed."""
    J_plant_min: float = MECHANISM_J
    """Lightest inertia about the knee the robust gain is sized for, kg m^2 (D27: the mechanism
    alone)."""
    J_plant_max: float = MECHANISM_J + HEAVIEST_LEG_J
    """Heaviest inertia about the knee the robust gain is sized for, kg m^2 (D27: the mechanism
    with the heaviest paper subject's leg strapped in)."""
    saturation: str = "pressure"
    """What the law does with mass flows the valves cannot give (D25): ``"pressure"`` keeps
    sigma2's equation first, then sigma1's as closely as the valves allow; ``"scale"`` scales
    the flow vector until both valves fit; ``"clip"`` clips each area on its own."""
    model: PlantParams = field(default_factory=PlantParams)
    """The plant model the controller inverts: TABLE I's constants by default."""

    def __post_init__(self):
        require_finite(self)
        o = "ControllerParams"
        for name in ("lam", "k1", "phi1", "k2", "phi2", "period"):
            v = getattr(self, name)
            require(o, name, v, v > 0.0, "must be > 0")
        require(o, "acceleration", self.acceleration, self.acceleration in ACCELERATION_SOURCES,
                f"must be one of {ACCELERATION_SOURCES}")
        require(o, "surface", self.surface, self.surface in SURFACES, f"must be one of {SURFACES}")
        require(o, "integral_limit", self.integral_limit, self.integral_limit >= 0.0,
                "must be >= 0 rad s (0: no anti-windup)")
        require(o, "saturation", self.saturation, self.saturation in SATURATIONS, SATURATION_REQUIREMENT)
        require(o, "robust_gain", self.robust_gain, self.robust_gain in ROBUST_GAINS,
                f"must be one of {ROBUST_GAINS}")
        require(o, "J_plant_min", self.J_plant_min, self.J_plant_min > 0.0,
                "must be > 0 kg m^2 (the lightest plant the robust gain serves: the mechanism alone)")
        require(o, "J_plant_max", self.J_plant_max, self.J_plant_max >= self.J_plant_min,
                "must be >= J_plant_min kg m^2 (the heaviest strapped leg, from its subject's height and weight)")

    @property
    def gain_factor(self) -> float:
        """What k1 is multiplied by (D27): 1/zeta1 at the geometric centre of the plants' inertia
        range, ``sqrt(J_plant_min J_plant_max) / J``, under ``robust_gain="eq49"``; 1 under ``"table"``."""
        if self.robust_gain != "eq49":
            return 1.0
        return math.sqrt(self.J_plant_min * self.J_plant_max) / self.model.load.J


class Reference(NamedTuple):
    """What the controller tracks at one instant."""

    theta: float
    """Knee angle reference, rad."""
    dtheta: float
    """Its first derivative, rad/s."""
    ddtheta: float
    """Its second derivative, rad/s^2."""
    dddtheta: float
    """Its third derivative, rad/s^3."""
    P0: float
    """Average-pressure set point, gauge Pa."""
    dP0: float
    """Its derivative, Pa/s."""


class ModelTerms(NamedTuple):
    """The controller model's acceleration, its partial derivatives and the pressure split."""

    a: float
    """Model acceleration theta'' (L_f^2 y1), rad/s^2."""
    da_dtheta: float
    """d a / d theta, 1/s^2."""
    da_ddtheta: float
    """d a / d theta', 1/s."""
    da_dP_F: float
    """d a / d P_F, rad/(s^2 Pa)."""
    da_dP_E: float
    """d a / d P_E, rad/(s^2 Pa)."""
    f_F: float
    """Drift of dP_F/dt at zero flow, Pa/s."""
    f_E: float
    """Drift of dP_E/dt at zero flow, Pa/s."""
    g_F: float
    """Gain of dP_F/dt per kg/s, Pa/kg."""
    g_E: float
    """Gain of dP_E/dt per kg/s, Pa/kg."""


class ControlOutput(NamedTuple):
    """The controller's command and diagnostics at one sample."""

    A_F: float
    """Flexor valve area, m^2 (> 0 fills from supply, < 0 exhausts)."""
    A_E: float
    """Extensor valve area, m^2."""
    U_F: float
    """Flexor valve voltage, V (eq 51)."""
    U_E: float
    """Extensor valve voltage, V (eq 51)."""
    sigma1: float
    """Trajectory sliding variable, rad/s^2 (eq 31)."""
    sigma2: float
    """Pressure sliding variable, Pa (eq 32)."""
    mdot_F: float
    """Mass flow commanded to the flexors, kg/s: after the allocation (D25) under the
    ``pressure`` and ``scale`` readings, as the law asks it under ``clip``."""
    mdot_E: float
    """Mass flow commanded to the extensors, kg/s (as ``mdot_F``)."""
    inflating_F: bool
    """Flow direction assumed for the flexors (hysteresis mode)."""
    inflating_E: bool
    """Flow direction assumed for the extensors."""
    integral: float = 0.0
    """The integral of e to carry to the next sample, rad s: ``integral + period e``, clamped
    at ``integral_limit`` if that is > 0; 0 with the standard surface."""


def model_terms(
    theta: float, dtheta: float, P_F: float, P_E: float,
    inflating_F: bool, inflating_E: bool, model: PlantParams,
) -> ModelTerms:
    """Acceleration of the model plant and its partial derivatives (eq 17-30 re-derived).

    The human torque is unknown to the controller (zero in its model). Where the
    cable clip holds a muscle's force at zero, its derivatives are zero too; if
    both sides are slack the unclipped law is used, so that Qm stays invertible.
    """
    geo, fp, lp, gas = model.geometry, model.force, model.load, model.gas
    n, r = geo.muscles_per_side, geo.r
    x_F, x_E = contractions(theta, geo)
    dx_F, dx_E = contraction_rates(dtheta, geo)
    LF = force_law(P_F, x_F, dx_F, inflating_F, fp)
    LE = force_law(P_E, x_E, dx_E, inflating_E, fp)
    cF = 0.0 if (fp.cable_slack and LF < 0.0) else 1.0
    cE = 0.0 if (fp.cable_slack and LE < 0.0) else 1.0
    tau = n * r * (cF * LF - cE * LE)
    a = (tau - lp.xi * dtheta + gravity_torque(theta, lp)) / lp.J
    if cF == 0.0 and cE == 0.0:
        cF = cE = 1.0
    pF, pE = P_F / PA_PER_BAR, P_E / PA_PER_BAR
    K_F, _ = stiffness(pF, fp)
    K_E, _ = stiffness(pE, fp)
    B_F, _ = damping(pF, inflating_F, fp)
    B_E, _ = damping(pE, inflating_E, fp)
    # d x_E / d theta = -r and tau has -L_E: both sides add with a + sign.
    da_dtheta = (n * r * r * (cF * K_F + cE * K_E) - lp.G * math.cos(theta - lp.theta_h)) / lp.J
    da_ddtheta = (n * r * r * (cF * B_F + cE * B_E) - lp.xi) / lp.J
    da_dP_F = n * r * cF * force_law_dP(P_F, x_F, dx_F, inflating_F, fp) / lp.J
    da_dP_E = -n * r * cE * force_law_dP(P_E, x_E, dx_E, inflating_E, fp) / lp.J
    V_F = muscle_volume(x_F, geo)
    V_E = muscle_volume(x_E, geo)
    g = gas.gamma
    f_F = -g * (P_F + gas.P_atm) * volume_rate(x_F, dx_F, geo) / V_F
    f_E = -g * (P_E + gas.P_atm) * volume_rate(x_E, dx_E, geo) / V_E
    g_F = g * gas.R * gas.T / V_F
    g_E = g * gas.R * gas.T / V_E
    return ModelTerms(a, da_dtheta, da_ddtheta, da_dP_F, da_dP_E, f_F, f_E, g_F, g_E)


def sat(s: float) -> float:
    """Boundary-layer saturation (eq 50): s clipped to [-1, 1]."""
    return max(-1.0, min(1.0, s))


def area_for_flow(mdot: float, P: float, model: PlantParams) -> float:
    """Signed valve area that gives mass flow ``mdot`` into a side at gauge ``P``.

    Inflow comes from the supply, outflow goes to the atmosphere; a flow the
    pressures cannot give (inflow above supply, outflow below atmosphere) gets a
    closed valve, the command nearest to it.
    """
    gas, valve = model.gas, model.valve
    if mdot == 0.0:
        return 0.0
    p = P + gas.P_atm
    if mdot > 0.0:
        p_up, p_down, sign = valve.P_s + gas.P_atm, p, 1.0
    else:
        p_up, p_down, sign = p, gas.P_atm, -1.0
    if not (p_up > p_down and p_down > 0.0):
        return 0.0
    lam = flow_function(p_up, p_down, gas, valve)
    if lam <= 0.0:
        return sign * valve.A_max
    return saturate_area(mdot / lam, valve)


def flow_box(P: float, model: PlantParams) -> tuple[float, float]:
    """The mass flows one valve can give into a side at gauge ``P``: ``(lo, hi)``, kg/s.

    ``hi = A_max Lambda(P_s, P)`` fills from the supply, only below it; ``lo = -A_max
    Lambda(P, P_atm)`` exhausts to the atmosphere, only above it (else 0). ``lo <= 0 <= hi``.
    """
    gas, valve = model.gas, model.valve
    p = P + gas.P_atm
    if not p > 0.0:
        raise ModelDomainError("P", P, f"must be above {-gas.P_atm:g} Pa gauge (a positive absolute pressure)",
                               "controller")
    p_s = valve.P_s + gas.P_atm
    hi = valve.A_max * flow_function(p_s, p, gas, valve) if p_s > p else 0.0
    lo = -valve.A_max * flow_function(p, gas.P_atm, gas, valve) if p > gas.P_atm else 0.0
    return lo, hi


def _clamp(x: float, lo: float, hi: float) -> float:
    return max(lo, min(hi, x))


def allocate(
    w_F: float, w_E: float, box_F: tuple[float, float], box_E: tuple[float, float],
    q3: float, q4: float, v2: float, saturation: str,
) -> tuple[float, float]:
    """The mass flows to command when the law asks for ``(w_F, w_E)`` (D25), under the
    ``pressure`` or ``scale`` reading (``clip`` saturates each area in :func:`area_for_flow`).

    ``box_F``/``box_E`` are the valves' flow boxes (:func:`flow_box`); ``q3 w_F + q4 w_E = v2``
    is sigma2's equation (q3, q4 > 0), which ``(w_F, w_E)`` solves with sigma1's. A command
    inside the box is returned unchanged.

    - ``"pressure"``: on sigma2's line inside the box, the point nearest to sigma1's equation.
      Along that line sigma1's residual is linear in w_F with slope det(Q)/q4 > 0, and zero at
      the law's own w_F, so the best point is w_F clamped to the segment's w_F-range, and w_E
      from sigma2's equation. When the line misses the box, the corner nearest to it: both
      valves full open, filling (v2 above what the box reaches) or exhausting (below).
    - ``"scale"``: ``s (w_F, w_E)`` with the largest ``s <= 1`` that fits both valves.
    """
    (loF, hiF), (loE, hiE) = box_F, box_E
    if loF <= w_F <= hiF and loE <= w_E <= hiE:
        return w_F, w_E
    if saturation == "scale":
        s = 1.0
        for w, lo, hi in ((w_F, loF, hiF), (w_E, loE, hiE)):
            if w > hi:
                s = min(s, hi / w)
            elif w < lo:
                s = min(s, lo / w)
        return s * w_F, s * w_E
    if saturation != "pressure":
        raise ParameterError("allocate", "saturation", saturation, "must be 'pressure' or 'scale'")
    # sigma2's line q3 w_F + q4 w_E = v2 crosses the box where w_F lies in [a, b].
    a = max(loF, (v2 - q4 * hiE) / q3)
    b = min(hiF, (v2 - q4 * loE) / q3)
    if a > b:
        if v2 > q3 * hiF + q4 * hiE:
            return hiF, hiE
        return loF, loE
    f = _clamp(w_F, a, b)
    return f, _clamp((v2 - q3 * f) / q4, loE, hiE)


def smc_control(
    theta: float, dtheta: float, P_F: float, P_E: float, ref: Reference,
    params: ControllerParams, previous_modes: tuple[bool, bool] = (True, True),
    ddtheta_measured: float | None = None, integral: float = 0.0,
) -> ControlOutput:
    """One evaluation of the MIMO SMC (eq 31-51).

    ``theta`` rad, ``dtheta`` rad/s, ``P_F``/``P_E`` gauge Pa; ``ref`` the
    reference; ``previous_modes`` the flow directions of the last command (the
    controller's only state). ``ddtheta_measured`` (rad/s^2) is used in sigma1
    when ``params.acceleration == "measured"``. ``integral`` (rad s) is the integral of
    e up to this sample (the controller's second state), used by the integral surface.
    """
    m = params.model
    e = theta - ref.theta
    de = dtheta - ref.dtheta
    sigma2 = 0.5 * (P_F + P_E) - ref.P0
    v2_rob = -params.k2 * sat(sigma2 / params.phi2)
    measured = params.acceleration == "measured"
    integral_surface = params.surface == "integral"
    if not math.isfinite(integral):
        raise ParameterError("smc_control", "integral", integral, "must be finite")
    if measured and ddtheta_measured is None:
        raise ParameterError("smc_control", "ddtheta_measured", None,
                             "is required with acceleration='measured' (or use ControllerParams(acceleration='model'))")

    allocated = params.saturation != "clip"
    box_F = box_E = None
    if allocated:
        box_F, box_E = flow_box(P_F, m), flow_box(P_E, m)
    k1 = params.k1 * params.gain_factor  # once a sample, as the C law does
    candidates = [previous_modes]
    for c in ((True, True), (True, False), (False, True), (False, False)):
        if c != previous_modes:
            candidates.append(c)
    best, best_key, last_det = None, None, None
    for mF, mE in candidates:
        c = _candidate(theta, dtheta, P_F, P_E, mF, mE, e, de, ref, params, k1, ddtheta_measured if measured else None,
                       integral, v2_rob, (box_F, box_E) if allocated else None)
        if isinstance(c, float):
            last_det = c
            continue  # this flow-direction assumption gives the model no authority
        w_F, w_E, sigma1, rank = c
        # Flow that runs against the direction assumed for it, per side.
        miss = (0.0 if flow_mode(w_F, mF) == mF else abs(w_F)) + (0.0 if flow_mode(w_E, mE) == mE else abs(w_E))
        key = (miss, *rank)
        if best_key is None or key < best_key:
            best, best_key = (w_F, w_E, sigma1, mF, mE), key
        if miss == 0.0 and rank in ((), (0,)):
            break
    # With no self-consistent assumption (a flow sits on the boundary where B
    # switches), the assumption whose flows contradict it least is kept. Under the
    # pressure and scale readings, among self-consistent assumptions one whose command
    # the valves can give comes first, then the one that gives up least (sigma2's
    # residual, then sigma1's): a flow held at zero by the box agrees with either mode,
    # so the previous mode alone would decide (D25). The reported modes are those of
    # the flows actually commanded.
    if best is None:
        raise ModelDomainError(
            "det_Q", last_det, "the model has lost control authority (d theta''/d P has the wrong sign)",
            "controller",
        )
    w_F, w_E, sigma1, mF, mE = best
    mF, mE = flow_mode(w_F, mF), flow_mode(w_E, mE)
    A_F = area_for_flow(w_F, P_F, m)
    A_E = area_for_flow(w_E, P_E, m)
    z_next = 0.0
    if integral_surface:
        z_next = integral + params.period * e  # forward Euler at the sampling period
        if params.integral_limit > 0.0:
            z_next = max(-params.integral_limit, min(params.integral_limit, z_next))
    return ControlOutput(
        A_F, A_E, valve_voltage(A_F, m.valve), valve_voltage(A_E, m.valve),
        sigma1, sigma2, w_F, w_E, mF, mE, z_next,
    )


def _candidate(theta, dtheta, P_F, P_E, mF, mE, e, de, ref, params, k1, ddtheta_measured, integral, v2_rob, boxes):
    """The command of :func:`smc_control` under one flow-direction assumption (``mF``, ``mE``):
    the mass flows, sigma1 and the allocation's rank (``()`` without allocation, ``(0,)`` a
    command the valves give, else what it gives up; D25); or, if the assumption gives the model
    no authority, the determinant of Q (a float). ``k1``: sigma1's robust gain with its factor (D27);
    ``boxes``: the flow boxes, None with ``clip``."""
    m, lam = params.model, params.lam
    t = model_terms(theta, dtheta, P_F, P_E, mF, mE, m)
    acc = ddtheta_measured if ddtheta_measured is not None else t.a
    dde = acc - ref.ddtheta
    if params.surface == "integral":
        sigma1 = lam ** 3 * integral + 3.0 * lam * lam * e + 3.0 * lam * de + dde
        s1 = lam ** 3 * e + 3.0 * lam * lam * de + 3.0 * lam * dde - ref.dddtheta
    else:
        sigma1 = lam * lam * e + 2.0 * lam * de + dde
        s1 = lam * lam * de + 2.0 * lam * dde - ref.dddtheta
    h1 = t.da_dtheta * dtheta + t.da_ddtheta * acc + t.da_dP_F * t.f_F + t.da_dP_E * t.f_E
    h2 = 0.5 * (t.f_F + t.f_E)
    s2 = -ref.dP0
    v1 = -h1 - s1 - k1 * sat(sigma1 / params.phi1)
    v2 = -h2 - s2 + v2_rob
    q1, q2 = t.da_dP_F * t.g_F, t.da_dP_E * t.g_E
    q3, q4 = 0.5 * t.g_F, 0.5 * t.g_E
    det = q1 * q4 - q2 * q3
    if not det > 0.0:
        return float(det)
    w_F = (q4 * v1 - q2 * v2) / det
    w_E = (q1 * v2 - q3 * v1) / det
    rank = ()
    if boxes is not None:  # the direction resolution sees the flows the valves can give (D25)
        a_F, a_E = allocate(w_F, w_E, boxes[0], boxes[1], q3, q4, v2, params.saturation)
        if (a_F, a_E) != (w_F, w_E):
            # what the allocation gives up: sigma2's residual (rounding counted as met), then sigma1's
            r2 = abs(q3 * a_F + q4 * a_E - v2)
            r2 = 0.0 if r2 <= 1e-9 * (abs(v2) + q3 * abs(a_F) + q4 * abs(a_E)) else r2
            rank = (1, r2, abs(q1 * a_F + q2 * a_E - v1))
        else:
            rank = (0,)
        w_F, w_E = a_F, a_E
    return w_F, w_E, sigma1, rank
