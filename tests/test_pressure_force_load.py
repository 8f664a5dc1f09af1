"""Muscle pressure (eq 8-9), force (eq 2, 4-7) and load (eq 3) against hand-computed values."""

import math

import pytest

from pmexo_fmu.errors import ModelDomainError, ParameterError
from pmexo_fmu.components.shared.common import GasParams, MuscleGeometry
from pmexo_fmu.components.muscle_force.model import (
    ForceParams,
    damping,
    flow_mode,
    force_law,
    joint_torque,
    muscle_force,
    muscle_forces,
    stiffness,
)
from pmexo_fmu.components.knee_load.model import LoadParams, gravity_torque, knee_acceleration
from pmexo_fmu.components.muscle_pressure.model import (
    contractions,
    muscle_volume,
    pressure_rate,
    pressure_rates,
    volume_rate,
)

GEO = MuscleGeometry()
GAS = GasParams()
FP = ForceParams()


def test_contractions_use_theta_F0_0_and_theta_E0_90():
    x_F, x_E = contractions(math.radians(30.0), GEO)
    assert x_F == pytest.approx(0.03 * math.pi / 6, rel=1e-12)       # 15.708 mm
    assert x_E == pytest.approx(0.03 * math.pi / 3, rel=1e-12)       # 31.416 mm
    assert x_F > 0 and x_E > 0  # both contracted over the range of motion


def test_volume_eq9():
    assert muscle_volume(0.0, GEO) == pytest.approx(2 * 9.21e-5, rel=1e-12)
    # 2 (-0.01172 * 4e-4 + 2.803e-3 * 0.02 + 9.21e-5) = 2 * 1.43472e-4
    assert muscle_volume(0.02, GEO) == pytest.approx(2.86944e-4, rel=1e-9)


def test_volume_rate_is_the_derivative_of_the_volume():
    x, dx, h = 0.02, 0.05, 1e-7
    fd = (muscle_volume(x + h * dx, GEO) - muscle_volume(x - h * dx, GEO)) / (2 * h)
    assert volume_rate(x, dx, GEO) == pytest.approx(fd, rel=1e-7)
    assert volume_rate(0.02, 0.05, GEO) == pytest.approx(2 * (2 * -0.01172 * 0.02 + 2.803e-3) * 0.05, rel=1e-12)


def test_volume_outside_the_fit_is_refused():
    with pytest.raises(ModelDomainError, match="x"):
        muscle_volume(-0.05, GEO)


def test_pressure_rate_fill_at_constant_volume():
    # gamma R T mdot / V = 1.4 * 287 * 293.15 * 1e-4 / 2e-4
    assert pressure_rate(100e3, 1e-4, 2e-4, 0.0, GAS) == pytest.approx(1.4 * 287 * 293.15 * 0.5, rel=1e-12)


def test_pressure_rate_adiabatic_compression_uses_absolute_pressure():
    # -gamma P_abs dV / V = -1.4 * 201e3 * 1e-5 / 2e-4 = -14070 Pa/s
    assert pressure_rate(100e3, 0.0, 2e-4, 1e-5, GAS) == pytest.approx(-14070.0, rel=1e-12)


def test_pressure_rates_of_a_moving_joint_follow_the_volume_change():
    dP_F, dP_E = pressure_rates(200e3, 200e3, 0.0, 0.0, 0.5, 1.0, GEO, GAS)
    assert dP_F < 0.0  # flexing contracts the flexors: their volume grows, pressure falls
    assert dP_E > 0.0  # and stretches the extensors


def test_stiffness_switch_at_2_bar_as_printed():
    assert stiffness(1.9, FP)[0] == pytest.approx(-63382 + 25085 * 1.9)  # -15720.5
    assert stiffness(2.1, FP)[0] == pytest.approx(-16352 - 787.9 * 2.1)  # -18006.59
    jump = stiffness(2.0, FP)[0] - stiffness(2.0 + 1e-12, FP)[0]
    assert jump == pytest.approx(4715.8, abs=0.1)


def test_stiffness_continuous_switch_at_the_intersection():
    fp = ForceParams(k_switch="continuous")
    assert fp.switch_bar == pytest.approx(47030 / 25872.9, rel=1e-12)   # 1.8177 bar
    assert stiffness(1.9, fp)[0] == pytest.approx(-16352 - 787.9 * 1.9)  # high piece already
    s = fp.switch_bar
    assert stiffness(s, fp)[0] == pytest.approx(stiffness(s + 1e-12, fp)[0], abs=1e-6)


def test_force_inflating():
    # P = 3 bar, x = 20 mm, dx = 10 mm/s
    # F = 194.8 + 612 = 806.8; K = -16352 - 2363.7 = -18715.7; B_inf = -6275 + 2839.2 = -3435.8
    L = muscle_force(300e3, 0.02, 0.01, True, FP)
    assert L == pytest.approx(806.8 - 18715.7 * 0.02 - 3435.8 * 0.01, rel=1e-12)  # 398.128 N


def test_force_deflating():
    # B_def = 763.9 - 91.04 * 3 = 490.78
    L = muscle_force(300e3, 0.02, 0.01, False, FP)
    assert L == pytest.approx(806.8 - 18715.7 * 0.02 + 490.78 * 0.01, rel=1e-12)  # 437.3938 N


def test_force_low_pressure_piece():
    # P = 1 bar: F = 398.8, K = -63382 + 25085 = -38297, B_inf = -5328.6
    assert force_law(1e5, 0.005, 0.0, True, FP) == pytest.approx(398.8 - 38297 * 0.005, rel=1e-12)


def test_cable_cannot_push():
    # P = 0, x = 40 mm: 194.8 - 63382 * 0.04 = -2340.48 N
    assert force_law(0.0, 0.04, 0.0, True, FP) == pytest.approx(-2340.48, rel=1e-12)
    assert muscle_force(0.0, 0.04, 0.0, True, FP) == 0.0
    assert muscle_force(0.0, 0.04, 0.0, True, ForceParams(cable_slack=False)) == pytest.approx(-2340.48)


def test_damping_by_flow_direction_and_mode_memory():
    assert damping(2.5, True, FP)[0] == pytest.approx(-6275 + 946.4 * 2.5)
    assert damping(2.5, False, FP)[0] == pytest.approx(763.9 - 91.04 * 2.5)
    assert flow_mode(1e-6, False) is True
    assert flow_mode(-1e-6, True) is False
    assert flow_mode(0.0, True) is True and flow_mode(0.0, False) is False


def test_joint_torque_eq7():
    L_F, L_E = muscle_forces(300e3, 200e3, 0.5, 0.0, True, True, GEO, FP)
    assert joint_torque(L_F, L_E, GEO) == pytest.approx(2 * 0.03 * (L_F - L_E), rel=1e-12)
    x_F, x_E = contractions(0.5, GEO)
    assert L_F == pytest.approx(muscle_force(300e3, x_F, 0.0, True, FP))
    assert L_E == pytest.approx(muscle_force(200e3, x_E, 0.0, True, FP))


def test_gravity_restores_towards_straight():
    lp = LoadParams()
    assert gravity_torque(math.radians(30), lp) == pytest.approx(-10.0, rel=1e-12)
    assert gravity_torque(math.radians(-10), lp) > 0.0
    assert gravity_torque(0.0, lp) == 0.0
    # standing thigh tilted 10 deg: equilibrium moves with it
    assert gravity_torque(math.radians(10), LoadParams(theta_h=math.radians(10))) == pytest.approx(0.0, abs=1e-12)


def test_knee_acceleration_eq3():
    lp = LoadParams(J=0.2, xi=0.5, G=20.0)
    # (5 - 1 - 0.5 * 2 - 20 sin 30deg) / 0.2 = (3 - 10) / 0.2 = -35
    assert knee_acceleration(math.radians(30), 2.0, 5.0, -1.0, lp) == pytest.approx(-35.0, rel=1e-12)


@pytest.mark.parametrize("cls, field, value", [
    (LoadParams, "J", 0.0), (LoadParams, "G", -1.0), (MuscleGeometry, "r", -0.03),
    (GasParams, "T", 0.0), (ForceParams, "k_switch", "sometimes"), (LoadParams, "xi", float("nan")),
])
def test_bad_parameters_are_refused_by_name(cls, field, value):
    with pytest.raises(ParameterError, match=f"{cls.__name__}.{field}"):
        cls(**{field: value})
