"""The plant states' physical bounds (D26): one place for the FMUs and the monolithic engine.

- Each muscle's pressure lies between vacuum and the supply, with a margin on both
  sides: at least ``VACUUM_MARGIN`` absolute (above vacuum), at most the supply plus
  ``SUPPLY_MARGIN`` of the supply's absolute pressure (a chamber the joint compresses
  can rise above the supply), and never beyond the models' range ``P_GAUGE_MAX``.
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

from ..errors import ModelDomainError, ScenarioError
from .common import P_GAUGE_MAX, GasParams
from .load import LoadParams
from .valve import ValveParams

VACUUM_MARGIN = 1.0e3
"""Lowest absolute pressure of a muscle, Pa (1 kPa above vacuum: below it the gas laws of eq 8-11 break down)."""
SUPPLY_MARGIN = 0.25
"""Highest muscle pressure above the supply, as a share of the supply's absolute pressure (D26)."""
THETA_MARGIN = math.radians(20.0)
"""How far beyond either end stop (D20) the knee may go, rad (D26)."""
DTHETA_MAX = 100.0
"""Fastest knee motion, rad/s (also the range of the FMUs' dtheta inputs)."""


def pressure_floor(gas: GasParams) -> float:
    """Lowest muscle pressure, gauge Pa: vacuum plus :data:`VACUUM_MARGIN`."""
    return -gas.P_atm + VACUUM_MARGIN


def pressure_ceiling(gas: GasParams, valve: ValveParams | None = None) -> float:
    """Highest muscle pressure, gauge Pa: the supply plus :data:`SUPPLY_MARGIN` of its absolute
    pressure, at most :data:`P_GAUGE_MAX`; without a valve (the supply unknown), ``P_GAUGE_MAX``."""
    if valve is None:
        return P_GAUGE_MAX
    return min(P_GAUGE_MAX, valve.P_s + SUPPLY_MARGIN * (valve.P_s + gas.P_atm))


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


def check_pressure(component: str, name: str, P: float, gas: GasParams, valve: ValveParams | None = None,
                   t: float | None = None) -> None:
    """A muscle pressure (gauge Pa) is finite and within [:func:`pressure_floor`, :func:`pressure_ceiling`]."""
    lo, hi = pressure_floor(gas), pressure_ceiling(gas, valve)
    if not lo <= P <= hi:  # also nan
        if valve is None or hi == P_GAUGE_MAX and valve.P_s + SUPPLY_MARGIN * (valve.P_s + gas.P_atm) > hi:
            top = f"the models' range {hi / 1e3:g} kPa"
        else:
            top = (f"the supply {valve.P_s / 1e3:g} kPa plus {SUPPLY_MARGIN:g} times its absolute pressure, "
                   f"{hi / 1e3:g} kPa")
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
    """A whole plant state ``(theta, dtheta, P_F, P_E)`` of :class:`~pmexo_fmu.model.plant.PlantParams` ``p``,
    named as the co-simulation names it (``knee.theta``, ``muscle_pressure.P_F``, ...)."""
    theta, dtheta, P_F, P_E = x
    check_knee("knee", theta, dtheta, p.load, t)
    check_pressure("muscle_pressure", "P_F", P_F, p.gas, p.valve, t)
    check_pressure("muscle_pressure", "P_E", P_E, p.gas, p.valve, t)


def check_start_state(x0, p, scenario: str, keys: tuple[str, ...]) -> None:
    """Refuse a scenario's start state outside the bounds, naming the parameters ``keys`` it follows from."""
    try:
        check_plant_state(x0, p, 0.0)
    except ModelDomainError as exc:
        raise ScenarioError(f"scenario {scenario!r}: the start state is outside the plant's bounds: {exc}; it follows "
                            f"from {', '.join(keys)} and the reference's start: change them") from None
