"""Valve flow (eq 10-11) and voltage map (eq 51) against hand-computed values."""

import math

import pytest

from pmexo_fmu.errors import ModelDomainError, ParameterError
from pmexo_fmu.components.shared.common import GasParams
from pmexo_fmu.components.valve_flow.model import (
    ValveParams,
    area_from_voltage,
    effective_area,
    flow_function,
    valve_mass_flow,
    valve_voltage,
)

GAS = GasParams()
VALVE = ValveParams()
A = 1.0e-5  # m^2
# sqrt(gamma/(R T)) (2/(gamma+1))^((gamma+1)/(2(gamma-1))) = sqrt(1.4/84134.05) * (1/1.2)^3
CHOKED_COEF = math.sqrt(1.4 / (287.0 * 293.15)) * (1.0 / 1.2) ** 3
UNCHOKED_COEF = math.sqrt(2.0 * 1.4 / (287.0 * 293.15 * 0.4))


def test_choked_inflation_from_supply():
    # muscle at 0 kPa gauge = 101 kPa abs, supply 606 kPa gauge = 707 kPa abs: ratio 0.143 < 0.528
    expected = A * 0.7 * 707e3 * CHOKED_COEF
    assert expected == pytest.approx(0.0116829316, rel=1e-8)
    assert valve_mass_flow(A, 0.0, GAS, VALVE) == pytest.approx(expected, rel=1e-12)


def test_unchoked_inflation_from_supply():
    # muscle at 400 kPa gauge: ratio 501/707 = 0.70863 > 0.528
    r = 501.0 / 707.0
    expected = A * 0.7 * 707e3 * UNCHOKED_COEF * math.sqrt(r ** (2 / 1.4) - r ** (2.4 / 1.4))
    assert expected == pytest.approx(0.0108056963, rel=1e-8)
    assert valve_mass_flow(A, 400e3, GAS, VALVE) == pytest.approx(expected, rel=1e-12)


def test_choked_deflation_to_atmosphere():
    # muscle at 300 kPa gauge = 401 kPa abs to 101 kPa: ratio 0.252, flow out (negative)
    expected = -A * 0.7 * 401e3 * CHOKED_COEF
    assert valve_mass_flow(-A, 300e3, GAS, VALVE) == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(-0.0066263870, rel=1e-8)


def test_unchoked_deflation_to_atmosphere():
    # muscle at 50 kPa gauge = 151 kPa abs: ratio 101/151 = 0.6689
    r = 101.0 / 151.0
    expected = -A * 0.7 * 151e3 * UNCHOKED_COEF * math.sqrt(r ** (2 / 1.4) - r ** (2.4 / 1.4))
    assert valve_mass_flow(-A, 50e3, GAS, VALVE) == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(-0.0023833796, rel=1e-8)


def test_reverse_flow_runs_from_high_to_low_pressure():
    # valve open to a supply that is lower than the muscle: air leaves the muscle
    assert valve_mass_flow(A, 700e3, GAS, VALVE) < 0.0
    # valve open to atmosphere while the muscle is below it: air enters
    assert valve_mass_flow(-A, -20e3, GAS, VALVE) > 0.0
    # and with the magnitude of the same orifice law, ports swapped
    r = 81.0 / 101.0
    expected = A * 0.7 * 101e3 * UNCHOKED_COEF * math.sqrt(r ** (2 / 1.4) - r ** (2.4 / 1.4))
    assert valve_mass_flow(-A, -20e3, GAS, VALVE) == pytest.approx(expected, rel=1e-12)


def test_area_saturates_at_a_max():
    big = valve_mass_flow(5 * VALVE.A_max, 100e3, GAS, VALVE)
    assert big == pytest.approx(valve_mass_flow(VALVE.A_max, 100e3, GAS, VALVE), rel=1e-15)
    assert valve_mass_flow(-5 * VALVE.A_max, 100e3, GAS, VALVE) == pytest.approx(
        valve_mass_flow(-VALVE.A_max, 100e3, GAS, VALVE), rel=1e-15)


def test_no_flow_at_equal_pressures_and_closed_valve():
    assert valve_mass_flow(A, VALVE.P_s, GAS, VALVE) == 0.0
    assert valve_mass_flow(-A, 0.0, GAS, VALVE) == 0.0
    assert valve_mass_flow(0.0, 250e3, GAS, VALVE) == 0.0


def test_flow_function_is_continuous_at_its_switches():
    p_up = 707e3
    for ratio in (VALVE.C_r, VALVE.laminar_ratio):
        lo = flow_function(p_up, p_up * ratio * (1 - 1e-9), GAS, VALVE)
        hi = flow_function(p_up, p_up * ratio * (1 + 1e-9), GAS, VALVE)
        assert hi == pytest.approx(lo, rel=2e-3)
    # the laminar piece is linear to zero at ratio 1
    b = VALVE.laminar_ratio
    mid = flow_function(p_up, p_up * (1 + b) / 2, GAS, VALVE)
    assert mid == pytest.approx(0.5 * flow_function(p_up, p_up * b, GAS, VALVE), rel=1e-9)


def test_flow_function_refuses_non_physical_pressures():
    with pytest.raises(ModelDomainError, match="p_down_abs"):
        flow_function(1e5, 0.0, GAS, VALVE)
    with pytest.raises(ModelDomainError, match="P_muscle"):
        valve_mass_flow(A, -2e5, GAS, VALVE)


@pytest.mark.parametrize(
    "area, volts",
    [
        (0.0, 5.0),                              # centre branch, closed
        (0.01 * 2.84e-5, 1e6 * 2.84e-7 + 5),     # centre branch: 5.284 V
        (0.5 * 2.84e-5, 178592 * 1.42e-5 + 5.255),   # supply branch: 7.791 V
        (-0.5 * 2.84e-5, -178592 * 1.42e-5 + 4.745),  # exhaust branch: 2.209 V
        (2.84e-5, 10.0),                         # 10.327 V as printed, clipped
        (-2.84e-5, 0.0),                         # -0.327 V as printed, clipped
    ],
)
def test_voltage_map_branches(area, volts):
    assert valve_voltage(area, VALVE) == pytest.approx(volts, abs=1e-12)


def test_voltage_map_jumps_back_at_band_edge_as_printed():
    band = 0.02 * VALVE.A_max
    assert valve_voltage(band, VALVE) == pytest.approx(5.568, abs=1e-12)
    assert valve_voltage(band * (1 + 1e-9), VALVE) == pytest.approx(5.356, abs=1e-3)


def test_deadband_valve():
    assert area_from_voltage(5.0, VALVE) == 0.0
    assert area_from_voltage(5.2, VALVE) == 0.0
    assert area_from_voltage(7.791, VALVE) == pytest.approx((7.791 - 5.255) / 178592, rel=1e-12)
    assert area_from_voltage(2.0, VALVE) == pytest.approx((2.0 - 4.745) / 178592, rel=1e-12)
    db = ValveParams(model="deadband")
    # a small command sits in the dead band and opens nothing; an ideal valve opens it
    assert effective_area(1e-7, db) == 0.0
    assert effective_area(1e-7, VALVE) == 1e-7
    # outside the centre band the dead-band valve opens what was asked
    assert effective_area(1.0e-5, db) == pytest.approx(1.0e-5, rel=1e-9)


@pytest.mark.parametrize("field, value", [("A_max", -1e-5), ("P_s", 0.0), ("C_f", 1.5), ("model", "magic")])
def test_bad_valve_parameters_are_refused_by_name(field, value):
    with pytest.raises(ParameterError, match=f"ValveParams.{field}"):
        ValveParams(**{field: value})
