"""The one unit table: every unit an FMU port or a recorded signal uses.

Each SI unit has its base-unit exponents and factor (the FMUs' ``UnitDefinitions``, written by
:mod:`pmexo_fmu.build.fmu_build`), its display units with their factors (the same definitions), and
``shown``: the display unit figures, printed metrics and ``columns.json`` use (deg, deg/s, deg/s2,
kPa, kPa/s). The model descriptions name ``shown`` as a variable's ``displayUnit`` where
``on_variables`` is set (angles, angular velocities and pressures, as the FMUs always have).
Standard library only.
"""

from __future__ import annotations

from typing import NamedTuple


class Unit(NamedTuple):
    base: dict[str, int]
    """Base-unit exponents (FMI 2.0 ``BaseUnit``)."""
    factor: float
    """Factor from this unit to the base units."""
    displays: dict[str, float]
    """Display unit -> its factor from this unit (FMI 2.0 ``DisplayUnit``)."""
    shown: str | None = None
    """The display unit figures and printed metrics use; None: the unit itself."""
    on_variables: bool = False
    """Whether the model descriptions give ``shown`` as each variable's ``displayUnit``."""


UNITS: dict[str, Unit] = {
    "1": Unit({}, 1.0, {}),
    "s": Unit({"s": 1}, 1.0, {}),
    "1/s": Unit({"s": -1}, 1.0, {}),
    "Hz": Unit({"s": -1}, 1.0, {}),
    "m": Unit({"m": 1}, 1.0, {"mm": 1.0e3}),
    "m2": Unit({"m": 2}, 1.0, {"mm2": 1.0e6}),
    "m3": Unit({"m": 3}, 1.0, {}),
    "K": Unit({"K": 1}, 1.0, {}),
    "kg/s": Unit({"kg": 1, "s": -1}, 1.0, {"g/s": 1.0e3}),
    "kg.m2": Unit({"kg": 1, "m": 2}, 1.0, {}),
    "N": Unit({"kg": 1, "m": 1, "s": -2}, 1.0, {}),
    "N.m": Unit({"kg": 1, "m": 2, "s": -2}, 1.0, {}),
    "N/m": Unit({"kg": 1, "s": -2}, 1.0, {}),
    "N.s/m": Unit({"kg": 1, "s": -1}, 1.0, {}),
    "N.m/rad": Unit({"kg": 1, "m": 2, "s": -2, "rad": -1}, 1.0, {}),
    "N.m.s/rad": Unit({"kg": 1, "m": 2, "s": -1, "rad": -1}, 1.0, {}),
    "Pa": Unit({"kg": 1, "m": -1, "s": -2}, 1.0, {"kPa": 1.0e-3, "bar": 1.0e-5}, "kPa", True),
    "Pa/s": Unit({"kg": 1, "m": -1, "s": -3}, 1.0, {"kPa/s": 1.0e-3}, "kPa/s"),
    "Pa/rad": Unit({"kg": 1, "m": -1, "s": -2, "rad": -1}, 1.0, {"kPa/deg": 1.0e-3 / 57.29577951308232}),
    "bar": Unit({"kg": 1, "m": -1, "s": -2}, 1.0e5, {}),
    "N/bar": Unit({"m": 2}, 1.0e-5, {}),
    "N/(m.bar)": Unit({"m": 1}, 1.0e-5, {}),
    "N.s/(m.bar)": Unit({"m": 1, "s": 1}, 1.0e-5, {}),
    "J/(kg.K)": Unit({"m": 2, "s": -2, "K": -1}, 1.0, {}),
    "rad": Unit({"rad": 1}, 1.0, {"deg": 57.29577951308232}, "deg", True),
    "rad/s": Unit({"rad": 1, "s": -1}, 1.0, {"deg/s": 57.29577951308232}, "deg/s", True),
    "rad/s2": Unit({"rad": 1, "s": -2}, 1.0, {"deg/s2": 57.29577951308232}, "deg/s2"),
    "rad/s3": Unit({"rad": 1, "s": -3}, 1.0, {}),
    "rad.s": Unit({"rad": 1, "s": 1}, 1.0, {"deg.s": 57.29577951308232}),
    "V": Unit({"kg": 1, "m": 2, "s": -3, "A": -1}, 1.0, {}),
}

DISPLAY_UNITS = {name: (u.shown, u.displays[u.shown]) for name, u in UNITS.items() if u.shown}
"""SI unit -> (the unit figures and printed metrics use, its factor from SI)."""
