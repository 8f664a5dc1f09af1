"""The plant states' physical bounds (D26): one place for the FMUs and the monolithic engine.

- Each muscle's pressure lies between vacuum and the highest pressure the supply can
  give it at its present volume: at least ``VACUUM_MARGIN`` absolute, and at most the
  supply's absolute pressure raised by an adiabatic compression from the side's largest
  volume inside the knee's range to its present one (:func:`compression_ceiling`: a
  chamber the joint compresses rises above the supply), and never beyond the models'
  range ``P_GAUGE_MAX``.
- The knee lies inside its end stops (D20) with a margin of ``THETA_MARGIN`` on each
  side, and moves at most ``DTHETA_MAX`` fast.
- Every state and output is finite.

A value outside raises :class:`~pmexo_fmu.errors.ModelDomainError` naming the
component, the variable, the value, the bound and (when given) the time; the FMUs
turn it into a logged error and ``fmi2Discard``, the monolithic engine into a
``SimulationError``, the scenarios into a refusal before the run.

Standard library only: this module travels inside the FMUs.
"""

from __future__ import annotations

import math

from ...errors import ModelDomainError, ScenarioError
from .common import P_GAUGE_MAX, GasParams, MuscleGeometry
from ..knee_load.model import LoadParams
from ..muscle_pressure.model import contractions, muscle_volume
from ..valve_flow.model import ValveParams

VACUUM_MARGIN = 1.0e3
"""Lowest absolute pressure of a muscle, Pa (1 kPa above vacuum: below it the gas laws of eq 8-11 break down)."""
THETA_MARGIN = math.radians(20.0)
"""How far beyond either end stop (D20) the knee may go, rad (D26)."""
DTHETA_MAX = 100.0
"""Fastest knee motion, rad/s (also the range of the FMUs' dtheta inputs)."""


def pressure_floor(gas: GasParams) -> float:
    """Lowest muscle pressure, gauge Pa: vacuum plus :data:`VACUUM_MARGIN`."""
    return -gas.P_atm + VACUUM_MARGIN


def angle_range(lp: LoadParams) -> tuple[float, float]:
    """(lowest, highest) knee angle, rad: the end stops widened by :data:`THETA_MARGIN`."""
    return lp.stop_extension - THETA_MARGIN, lp.stop_flexion + THETA_MARGIN


def _at(t: float | None) -> str:
    return "" if t is None else f" (at t = {t:.6g} s)"


def check_finite(component: str, values: dict, t: float | None = None) -> None:
    """Every value of ``values`` (name -> float) is finite."""
    for name, v in values.items():
        if not math.isfinite(v):
            raise ModelDomainError(name, v, "is not finite" + _at(t), component)


def largest_volumes(geo: MuscleGeometry, lp: LoadParams) -> tuple[float, float]:
    """(flexors, extensors): each side's largest volume over the knee's range (:func:`angle_range`), m^3.

    The volume fit of eq 9 is a quadratic in the contraction: its largest value on the
    range's contractions is at an end or, if it lies inside, at its vertex."""
    lo, hi = angle_range(lp)
    out = []
    for side in (0, 1):
        ends = sorted((contractions(lo, geo)[side], contractions(hi, geo)[side]))
        xs = list(ends)
        if geo.a1 < 0.0 and ends[0] < -geo.a2 / (2.0 * geo.a1) < ends[1]:
            xs.append(-geo.a2 / (2.0 * geo.a1))
        out.append(max(muscle_volume(x, geo) for x in xs))
    return out[0], out[1]


def compression_ceiling(V: float, V_max: float, gas: GasParams, valve: ValveParams) -> float:
    """Highest pressure, gauge Pa, a side of volume ``V`` can hold when its largest volume is ``V_max``:
    ``(P_s + P_atm) (V_max / V)^gamma - P_atm`` (D26), at most :data:`P_GAUGE_MAX`.

    Eq 8 gives d(P_abs V^gamma)/dt = gamma R T mdot V^(gamma - 1): only a flow into the muscle
    raises P_abs V^gamma, and the valve lets air in only while the muscle is below the supply
    (or below the atmosphere, when it exhausts). So P_abs V^gamma never exceeds
    (P_s + P_atm) V_max^gamma once it is below it: the supply's pressure at the largest volume,
    compressed adiabatically to the present one."""
    return min(P_GAUGE_MAX, (valve.P_s + gas.P_atm) * (V_max / V) ** gas.gamma - gas.P_atm)


def check_pressure(component: str, name: str, P: float, gas: GasParams, ceiling: float | None = None,
                   t: float | None = None, supply: float | None = None) -> None:
    """A muscle pressure (gauge Pa) is finite, at least :func:`pressure_floor` and at most ``ceiling``
    (:func:`compression_ceiling`; None: the models' range, for a stage that does not know the supply)."""
    lo, hi = pressure_floor(gas), P_GAUGE_MAX if ceiling is None else ceiling
    if not lo <= P <= hi:  # also nan
        top = (f"the models' range {hi / 1e3:g} kPa" if hi == P_GAUGE_MAX else
               f"{hi / 1e3:.6g} kPa, the supply's {supply / 1e3:g} kPa compressed adiabatically from this side's "
               "largest volume to its present one")
        raise ModelDomainError(
            name, P, f"a muscle pressure must lie between {lo / 1e3:g} kPa gauge ({VACUUM_MARGIN / 1e3:g} kPa above "
                     f"vacuum) and {top} (D26){_at(t)}", component)


def check_knee(component: str, theta: float, dtheta: float, lp: LoadParams, t: float | None = None,
               names: tuple[str, str] = ("theta", "dtheta")) -> None:
    """The knee angle is inside the end stops with :data:`THETA_MARGIN`, its speed at most :data:`DTHETA_MAX`."""
    lo, hi = angle_range(lp)
    if not lo <= theta <= hi:
        raise ModelDomainError(
            names[0], theta, f"the knee must stay within its end stops [{math.degrees(lp.stop_extension):g}, "
                             f"{math.degrees(lp.stop_flexion):g}] deg with a {math.degrees(THETA_MARGIN):g} deg "
                             f"margin, [{lo:.6g}, {hi:.6g}] rad (D26){_at(t)}", component)
    if not -DTHETA_MAX <= dtheta <= DTHETA_MAX:
        raise ModelDomainError(names[1], dtheta, f"the knee's speed must be at most {DTHETA_MAX:g} rad/s (D26){_at(t)}",
                               component)


def check_plant_state(x, p, t: float | None = None) -> None:
    """A whole plant state ``(theta, dtheta, P_F, P_E)`` of :class:`~pmexo_fmu.components.shared.plant.PlantParams` ``p``,
    named as the co-simulation names it (``knee.theta``, ``muscle_pressure.P_F``, ...)."""
    theta, dtheta, P_F, P_E = x
    check_knee("knee", theta, dtheta, p.load, t)
    check_pressures("muscle_pressure", P_F, P_E, theta, p, t)


def check_pressures(component: str, P_F: float, P_E: float, theta: float, p, t: float | None = None) -> None:
    """Both muscle pressures (gauge Pa) at knee angle ``theta``, each at most its side's
    :func:`compression_ceiling` (``p``: :class:`~pmexo_fmu.components.shared.plant.PlantParams`)."""
    geo = p.geometry
    V_max = largest_volumes(geo, p.load)
    for side, (name, P) in enumerate((("P_F", P_F), ("P_E", P_E))):
        V = muscle_volume(contractions(theta, geo)[side], geo)
        check_pressure(component, name, P, p.gas, compression_ceiling(V, V_max[side], p.gas, p.valve), t,
                       p.valve.P_s)


def check_start_state(x0, p, scenario: str, keys: tuple[str, ...]) -> None:
    """Refuse a scenario's start state outside the bounds, naming the parameters ``keys`` it follows from."""
    try:
        check_plant_state(x0, p, 0.0)
    except ModelDomainError as exc:
        raise ScenarioError(f"scenario {scenario!r}: the start state is outside the plant's bounds: {exc}; it follows "
                            f"from {', '.join(keys)} and the reference's start: change them") from None
