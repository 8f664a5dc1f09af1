"""The one unit table: every display factor is the conversion its names say, and the
figures, columns.json and the model descriptions take their display units from it."""

import math

import pytest

from pmexo_fmu.runs import results
from pmexo_fmu import units
from pmexo_fmu.units import DISPLAY_UNITS, UNITS

# How much of the SI unit one of each prefixed or named display unit is.
_ONE = {"deg": math.pi / 180.0, "kPa": 1.0e3, "bar": 1.0e5, "mm": 1.0e-3, "mm2": 1.0e-6, "g": 1.0e-3}


def _size(display: str) -> float:
    """The size of a display unit in SI: each part before a '/' or '.' by the table above."""
    head, _, tail = display.partition("/")
    size = 1.0
    for part in head.split("."):
        size *= _ONE.get(part, 1.0)
    for part in tail.split(".") if tail else ():
        size /= _ONE.get(part.rstrip("0123456789"), 1.0)
    return size


@pytest.mark.parametrize("unit", sorted(UNITS))
def test_each_display_factor_converts_as_its_name_says(unit):
    u = UNITS[unit]
    for display, factor in u.displays.items():
        # a value in `unit` times the factor is the value in `display`
        assert factor == pytest.approx(u.factor / _size(display), rel=1e-12), (unit, display)


def test_the_shown_units_are_display_units_of_the_table():
    assert DISPLAY_UNITS == {"rad": ("deg", 180.0 / math.pi), "rad/s": ("deg/s", 180.0 / math.pi),
                             "rad/s2": ("deg/s2", 180.0 / math.pi), "Pa": ("kPa", 1.0e-3),
                             "Pa/s": ("kPa/s", 1.0e-3)}
    for name, (display, factor) in DISPLAY_UNITS.items():
        assert UNITS[name].displays[display] == factor
    assert results.DISPLAY_UNITS is units.DISPLAY_UNITS


def test_columns_give_the_tables_display_unit_and_the_optional_stages_units():
    info = {c["name"]: c for c in results.column_info(["knee.dtheta", "assessment.P0_ref", "controller.U_F"])}
    assert info["knee.dtheta"]["display_unit"] == "deg/s"
    assert info["knee.dtheta"]["display_factor"] == pytest.approx(57.29577951308232, rel=1e-15)
    assert info["assessment.P0_ref"]["unit"] == "Pa" and info["assessment.P0_ref"]["display_unit"] == "kPa"
    assert "display_unit" not in info["controller.U_F"]
