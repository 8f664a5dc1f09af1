"""The 1 kHz sensing stage (D21): the pure model, its FMU, and its scenario settings."""

import cmath
import math

import numpy as np
import pytest

from pmexo_fmu.errors import ParameterError, ScenarioError
from pmexo_fmu.components.sensors.slave import Sensors
from pmexo_fmu.components.sensors.model import Butterworth2, SensorParams, gaussian, quantise, sense
from pmexo_fmu.system.scenarios import build

from helpers import InProcess

A, F = 0.5, 0.5  # a gait-like swing: 0.5 rad at 0.5 Hz about 0.6 rad
W = 2 * math.pi * F


def truth(k, T=1e-3):
    t = k * T
    return (0.6 + A * math.sin(W * t), A * W * math.cos(W * t), -A * W * W * math.sin(W * t),
            300e3 + 50e3 * math.sin(W * t), 250e3)


def run(p, n=7000):
    """Readings and true values of ``n`` samples (the last 4000 are two whole periods)."""
    state, out, ref = None, [], []
    for k in range(n):
        x = truth(k, p.period)
        m, state = sense(state, *x, p)
        out.append(m)
        ref.append(x)
    return np.array(out), np.array(ref)


def rms_errors(p, skip=3000):
    m, x = run(p)
    return np.sqrt(np.mean((m[skip:] - x[skip:]) ** 2, axis=0))


def test_ideal_sensor_passes_the_plant_values_exactly():
    m, x = run(SensorParams(), 500)
    assert np.array_equal(m, x)


def test_realistic_sensor_is_deterministic_for_a_seed():
    p = SensorParams(mode="realistic", seed=7)
    a, _ = run(p, 2000)
    b, _ = run(p, 2000)
    c, _ = run(SensorParams(mode="realistic", seed=8), 2000)
    assert np.array_equal(a, b)
    assert not np.array_equal(a[:, 3], c[:, 3])  # another seed, other pressure noise
    assert np.array_equal(a[:, :3], c[:, :3])  # the angle channel has no noise
    # noise is a pure function of (seed, sample, channel): re-reading a sample repeats it
    assert gaussian(7, 123, 0) == gaussian(7, 123, 0) != gaussian(7, 123, 1)


def test_gaussian_noise_has_unit_variance():
    z = np.array([gaussian(1, k, 0) for k in range(40000)])
    assert abs(z.mean()) < 0.02 and z.std() == pytest.approx(1.0, abs=0.02)
    assert abs(np.corrcoef(z[:-1], z[1:])[0, 1]) < 0.02  # white


def _floor(p):
    """Steady-state RMS error of the noise-free estimator on the test sinusoid: the
    filters' and differences' own response at the test frequency, computed analytically."""
    T = p.period
    z = cmath.exp(1j * W * T)

    def H(c):
        b0, b1, b2, a1, a2 = c
        return (b0 + b1 / z + b2 / z ** 2) / (1 + a1 / z + a2 / z ** 2)

    D = (1 - 1 / z) / T
    hv = H(Butterworth2.design(p.velocity_cutoff, T)) * D
    ha = H(Butterworth2.design(p.acceleration_cutoff, T)) * D * hv
    return A * abs(hv - 1j * W) / math.sqrt(2), A * abs(ha - (1j * W) ** 2) / math.sqrt(2)


def test_realistic_estimates_converge_to_the_ideal_as_noise_and_quantum_vanish():
    errs = [rms_errors(SensorParams(mode="realistic", angle_quantum=q, pressure_noise=s))
            for q, s in ((1e-2, 1e4), (1e-3, 1e3), (1e-4, 1e2), (1e-5, 1e1), (0.0, 0.0))]
    errs = np.array(errs)  # columns: theta, dtheta, ddtheta, P_F, P_E
    for col in (0, 1, 2, 3, 4):
        assert np.all(np.diff(errs[:, col]) < 0) or errs[-1, col] == 0.0
        assert np.all(np.diff(errs[:, col]) <= 0)
    assert errs[-1, 0] == 0.0 and errs[-1, 3] == 0.0 and errs[-1, 4] == 0.0  # exact without quantum and noise
    v_floor, a_floor = _floor(SensorParams(mode="realistic"))
    # what is left is the filters' lag on the signal itself, as computed from their transfer functions
    assert errs[-1, 1] == pytest.approx(v_floor, rel=1e-3)
    assert errs[-1, 2] == pytest.approx(a_floor, rel=1e-3)
    assert errs[-1, 1] < 0.02 * A * W and errs[-1, 2] < 0.1 * A * W * W
    # and that floor shrinks as the filters open up
    v2, a2 = rms_errors(SensorParams(mode="realistic", angle_quantum=0.0, pressure_noise=0.0,
                                     velocity_cutoff=200.0, acceleration_cutoff=100.0))[1:3]
    assert v2 < 0.3 * errs[-1, 1] and a2 < 0.3 * errs[-1, 2]


def test_quantise_rounds_to_whole_counts():
    q = 2 * math.pi / 4096
    assert quantise(0.5, q) == pytest.approx(round(0.5 / q) * q, rel=0, abs=1e-15)
    assert abs(quantise(0.5, q) - 0.5) <= q / 2
    assert quantise(0.5, 0.0) == 0.5


@pytest.mark.parametrize("field, value, match", [
    ("mode", "perfect", "mode"),
    ("angle_quantum", -1e-3, "angle_quantum"),
    ("pressure_noise", -1.0, "pressure_noise"),
    ("velocity_cutoff", 500.0, "velocity_cutoff.*Nyquist"),
    ("acceleration_cutoff", 800.0, "acceleration_cutoff.*Nyquist"),
    ("acceleration_cutoff", 0.0, "acceleration_cutoff"),
    ("seed", -1, "seed"),
])
def test_bad_sensor_parameters_are_refused_by_name(field, value, match):
    with pytest.raises(ParameterError, match=match):
        SensorParams(**{field: value})


@pytest.mark.parametrize("key, value, match", [
    ("sensors", "perfect", "sensors"),
    ("pressure_noise_kpa", "-1", "pressure_noise"),
    ("angle_quantum_deg", "-0.1", "angle_quantum"),
    ("velocity_cutoff_hz", "500", "velocity_cutoff.*Nyquist"),
    ("acceleration_cutoff_hz", "1000", "acceleration_cutoff.*Nyquist"),
])
def test_bad_sensor_settings_of_a_scenario_are_refused_by_name(key, value, match):
    with pytest.raises(ScenarioError, match=match):
        build("gait", {key: value})


def test_sensors_fmu_is_the_pure_model_sample_by_sample():
    p = SensorParams(mode="realistic")
    s = InProcess(Sensors, realistic=True)
    state = None
    for k in range(300):
        x = truth(k)
        s.set(theta=x[0], dtheta=x[1], ddtheta=x[2], P_F=x[3], P_E=x[4])
        m, state = sense(state, *x, p)
        # reading an output twice does not advance the estimator
        assert s.get("theta_meas", "dtheta_meas", "ddtheta_meas", "P_F_meas", "P_E_meas") == list(m)
        assert s.get("ddtheta_meas") == m.ddtheta
        assert s.step(1e-3)


def test_sensors_fmu_holds_between_its_samples():
    s = InProcess(Sensors)
    s.set(theta=0.1, dtheta=0.0, ddtheta=0.0, P_F=1e5, P_E=1e5)
    assert s.get("theta_meas") == 0.1
    assert s.step(5e-4)
    s.set(theta=0.2)
    assert s.get("theta_meas") == 0.1  # half-way to the next 1 kHz sample: held
    assert s.step(5e-4)
    s.set(theta=0.3)
    assert s.get("theta_meas") == 0.3


def test_realistic_sensing_closes_the_loop():
    """With the realistic stage the paper's loop still tracks: the honest cost of
    measuring the acceleration, measured on the monolithic engine."""
    from pmexo_fmu.engines.monolithic import run_monolithic

    s = build("compliance", {"sensors": "realistic", "subject": "S1", "p0_kpa": 360, "cycles": 2})
    r = run_monolithic(s)
    m = r["time"] >= s.metrics_start
    rms = np.sqrt(np.mean(np.degrees(r["knee.theta"] - r["reference.theta_ref"])[m] ** 2))
    assert rms < 3.0
    # the controller did see the quantised angle, not the plant's
    q = s.sensors.angle_quantum
    counts = r["sensors.theta_meas"] / q
    assert np.allclose(counts, np.round(counts), atol=1e-6)
    assert np.any(r["sensors.theta_meas"] != r["knee.theta"])
