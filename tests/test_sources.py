"""Gait reference, pressure schedule, human torque and subjects."""

import math

import pytest

from pmexo_fmu.errors import ParameterError
from pmexo_fmu.components.human_torque.model import SUBJECTS, HumanTorque, leg_segment
from pmexo_fmu.components.gait_reference.model import GaitReference, PressureSchedule, fit_rms_deg, read_normative_curve


def test_fourier_fit_of_the_normative_curve():
    ref = GaitReference.fit(0.2, 6)
    pct, deg = read_normative_curve()
    err = [math.degrees(ref.at_phase(p / 100)) - d for p, d in zip(pct[:-1], deg[:-1])]
    rms = math.sqrt(sum(e * e for e in err) / len(err))
    assert fit_rms_deg(ref) == rms  # what docs/figures.json states is this fit's error
    assert rms < 0.15  # D15: ~0.1 deg with 6 harmonics
    assert max(math.degrees(ref.at_phase(p / 200)) for p in range(200)) == pytest.approx(60.5, abs=0.5)
    assert min(math.degrees(ref.at_phase(p / 200)) for p in range(200)) == pytest.approx(4.0, abs=0.6)
    # fewer harmonics fit worse: the fit is a real least-squares fit, not a lookup
    ref2 = GaitReference.fit(0.2, 2)
    err2 = [math.degrees(ref2.at_phase(p / 100)) - d for p, d in zip(pct[:-1], deg[:-1])]
    assert math.sqrt(sum(e * e for e in err2) / len(err2)) > 3 * rms


@pytest.mark.parametrize("f", [0.2, 0.5])
def test_reference_derivatives_are_analytic(f):
    ref = GaitReference.fit(f)
    h = 1e-5
    for t in (0.13, 1.7, 3.3):
        s = ref(t)
        p, m = ref(t + h), ref(t - h)
        assert s.dtheta == pytest.approx((p.theta - m.theta) / (2 * h), rel=1e-6, abs=1e-8)
        assert s.ddtheta == pytest.approx((p.dtheta - m.dtheta) / (2 * h), rel=1e-6, abs=1e-7)
        assert s.dddtheta == pytest.approx((p.ddtheta - m.ddtheta) / (2 * h), rel=1e-6, abs=1e-6)


def test_reference_is_periodic_and_scales_with_frequency():
    slow, fast = GaitReference.fit(0.2), GaitReference.fit(0.4)
    assert slow(0.3).theta == pytest.approx(slow(5.3).theta, abs=1e-12)
    assert fast(1.1).theta == pytest.approx(slow(2.2).theta, abs=1e-12)
    assert fast(1.1).dtheta == pytest.approx(2 * slow(2.2).dtheta, rel=1e-12)


def test_reference_refuses_bad_settings():
    with pytest.raises(ParameterError, match="frequency"):
        GaitReference.fit(0.0)
    with pytest.raises(ParameterError, match="harmonics"):
        GaitReference.fit(0.2, 40)


def test_pressure_steps():
    s = PressureSchedule(((0.0, 200e3), (10.0, 320e3), (20.0, 360e3)))
    assert s(0.0) == (200e3, 0.0)
    assert s(9.999) == (200e3, 0.0)
    assert s(10.0) == (320e3, 0.0)
    assert s(25.0) == (360e3, 0.0)


def test_pressure_ramp_and_its_derivative():
    s = PressureSchedule(((0.0, 200e3), (10.0, 320e3)), ramp=2.0)
    assert s(11.0)[0] == pytest.approx(260e3)  # half way
    h = 1e-6
    for t in (10.3, 11.0, 11.8):
        assert s(t)[1] == pytest.approx((s(t + h)[0] - s(t - h)[0]) / (2 * h), rel=1e-6)
    assert s(12.0) == (320e3, 0.0)


@pytest.mark.parametrize("levels, ramp, match", [
    (((0.0, 200e3), (0.0, 300e3)), 0.0, "increase"),
    (((0.0, -1.0),), 0.0, ">= 0"),
    (((0.0, 200e3), (1.0, 300e3)), 2.0, "ramp"),
])
def test_bad_schedules_are_refused(levels, ramp, match):
    with pytest.raises(ParameterError, match=match):
        PressureSchedule(levels, ramp)


def test_human_torque_windows():
    assert HumanTorque()(3.2) == 0.0  # relaxed
    h = HumanTorque(mode="obstruct", magnitude=15.0, start=0.6, end=0.72, ramp=0.02, frequency=0.2)
    assert h(0.66 / 0.2) == pytest.approx(-15.0)          # middle of the window: full effort, resisting flexion
    assert h(0.5 / 0.2) == 0.0 and h(0.8 / 0.2) == 0.0    # outside
    assert h(0.61 / 0.2) == pytest.approx(-7.5)           # half way up the ramp
    assert h(5.0 + 0.66 / 0.2) == pytest.approx(-15.0)    # every cycle
    with pytest.raises(ParameterError, match="end"):
        HumanTorque(mode="obstruct", start=0.7, end=0.6)


def test_leg_segments_from_winter():
    s = SUBJECTS["fig3"]
    assert (s.height, s.mass) == (1.78, 75.0)
    leg = leg_segment(s)
    L = 0.246 * 1.78
    assert leg.mass == pytest.approx(0.061 * 75)                       # 4.575 kg
    assert leg.inertia == pytest.approx(0.061 * 75 * (0.735 * L) ** 2)  # 0.474 kg m^2
    assert leg.gravity_torque == pytest.approx(0.061 * 75 * 9.81 * 0.606 * L)  # 11.9 N m
    assert [SUBJECTS[k].mass for k in ("S1", "S2", "S3", "S4", "S5")] == [100, 73, 93, 62, 55]
    assert [SUBJECTS[k].height for k in ("S1", "S2", "S3", "S4", "S5")] == [1.85, 1.78, 1.79, 1.70, 1.67]
