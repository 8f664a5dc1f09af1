"""The sensing stage at 1 kHz (section IV, D21): what the controller knows of the plant.

The paper samples "all the sensors" at 1 kHz (an angular encoder on the joint axis and
a pressure sensor per side) and filters them on the myRIO's FPGA; it gives no sensor
model. Two settings:

- ``ideal`` (the default): the plant's own angle, velocity, acceleration and pressures,
  sampled at 1 kHz. Results are those of a loop without a sensing stage.
- ``realistic``: the angle is quantised to the encoder's resolution, each pressure gets
  Gaussian noise from a fixed seed, and the velocity and acceleration are estimated by
  filtered differences of the quantised angle at the sampling rate:

      v_raw[k] = (theta_q[k] - theta_q[k-1]) / T        v[k] = LP(v_raw; f_v)
      a_raw[k] = (v[k] - v[k-1]) / T                     a[k] = LP(a_raw; f_a)

  with ``LP`` a second-order Butterworth low-pass (bilinear transform, cutoff
  pre-warped). The first sample starts the filters settled on the plant's own
  velocity and acceleration (the run starts on the reference at rest in its motion,
  as every scenario does). Every number is an assumption, listed in
  :class:`SensorParams`: the paper names none.

The noise of sample ``k`` on channel ``c`` is a pure function of ``(seed, k, c)``
(SplitMix64 into Box-Muller), so a run is reproducible whatever the host, the number
of times an output is read, or the engine.

Standard library only: this module travels inside the FMUs.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

from ..shared.common import require, require_finite

SENSOR_MODES = ("ideal", "realistic")

ENCODER_COUNTS = 4096
"""Counts per revolution of the assumed encoder (a 12-bit absolute encoder)."""


@dataclass(frozen=True)
class SensorParams:
    """The sensing stage (D21). Only ``period`` comes from the paper."""

    mode: str = "ideal"
    """``"ideal"`` (the plant's own values) or ``"realistic"``."""
    period: float = 1.0e-3
    """Sampling period, s (section IV: all sensors at 1 kHz)."""
    angle_quantum: float = 2.0 * math.pi / ENCODER_COUNTS
    """Encoder resolution, rad (assumption: 12 bits per turn, 0.088 deg)."""
    pressure_noise: float = 1.0e3
    """Standard deviation of each pressure reading's noise, Pa (assumption: 0.1 % of a
    0-10 bar sensor's span, above a 12-bit ADC's 0.24 kPa step)."""
    velocity_cutoff: float = 50.0
    """Cutoff of the velocity filter, Hz (assumption: ten times the knee's fastest gait
    harmonic at 0.7 Hz, half the controller's rate)."""
    acceleration_cutoff: float = 25.0
    """Cutoff of the acceleration filter, Hz (assumption: above the joint's 3-6 Hz
    mechanical mode, a quarter of the controller's rate)."""
    seed: int = 1
    """Seed of the pressure noise."""

    def __post_init__(self):
        require_finite(self)
        o = "SensorParams"
        require(o, "mode", self.mode, self.mode in SENSOR_MODES, f"must be one of {SENSOR_MODES}")
        require(o, "period", self.period, self.period > 0.0, "must be > 0 s")
        require(o, "angle_quantum", self.angle_quantum, self.angle_quantum >= 0.0, "must be >= 0 rad")
        require(o, "pressure_noise", self.pressure_noise, self.pressure_noise >= 0.0, "must be >= 0 Pa")
        nyquist = 0.5 / self.period
        for name in ("velocity_cutoff", "acceleration_cutoff"):
            v = getattr(self, name)
            require(o, name, v, 0.0 < v < nyquist,
                    f"must be > 0 and below the Nyquist rate {nyquist:g} Hz of the {1.0 / self.period:g} Hz sampling")
        require(o, "seed", self.seed, isinstance(self.seed, int) and 0 <= self.seed < 2 ** 31,
                "must be an integer in [0, 2^31) (an FMI Integer)")


class Butterworth2(NamedTuple):
    """Coefficients of a second-order Butterworth low-pass, unit gain at DC."""

    b0: float
    b1: float
    b2: float
    a1: float
    a2: float

    @classmethod
    @functools.lru_cache(maxsize=64)  # designed once per (cutoff, period), not at every sample
    def design(cls, cutoff: float, period: float) -> "Butterworth2":
        """Bilinear transform with the cutoff ``cutoff`` (Hz) pre-warped, sampling ``period`` (s)."""
        k = math.tan(math.pi * cutoff * period)
        norm = 1.0 / (1.0 + math.sqrt(2.0) * k + k * k)
        b0 = k * k * norm
        return cls(b0, 2.0 * b0, b0, 2.0 * (k * k - 1.0) * norm, (1.0 - math.sqrt(2.0) * k + k * k) * norm)

    def step(self, x: float, s: tuple[float, float, float, float]) -> tuple[float, tuple[float, float, float, float]]:
        """One sample: input ``x``, state ``(x[k-1], x[k-2], y[k-1], y[k-2])`` -> output, new state."""
        x1, x2, y1, y2 = s
        y = self.b0 * x + self.b1 * x1 + self.b2 * x2 - self.a1 * y1 - self.a2 * y2
        return y, (x, x1, y, y1)


def settled(value: float) -> tuple[float, float, float, float]:
    """Filter state of a unit-gain filter that has seen ``value`` for ever."""
    return (value, value, value, value)


class SensorReading(NamedTuple):
    """What the controller receives at one sample."""

    theta: float
    """Knee angle, rad (quantised if realistic)."""
    dtheta: float
    """Knee velocity, rad/s (estimated if realistic)."""
    ddtheta: float
    """Knee acceleration, rad/s^2 (estimated if realistic)."""
    P_F: float
    """Flexor pressure, gauge Pa (with noise if realistic)."""
    P_E: float
    """Extensor pressure, gauge Pa (with noise if realistic)."""


class SensorState(NamedTuple):
    """What the realistic estimator remembers between samples."""

    k: int
    """Index of the next sample."""
    theta_q: float
    """Last quantised angle, rad."""
    velocity: tuple[float, float, float, float]
    """State of the velocity filter."""
    acceleration: tuple[float, float, float, float]
    """State of the acceleration filter."""


_MASK = (1 << 64) - 1


def _splitmix64(z: int) -> int:
    z = (z + 0x9E3779B97F4A7C15) & _MASK
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
    return z ^ (z >> 31)


def gaussian(seed: int, k: int, channel: int) -> float:
    """Standard normal number of sample ``k`` on ``channel``: a pure function of its arguments."""
    z = _splitmix64((seed * 0x2545F4914F6CDD1D + k * 4 + channel) & _MASK)
    u1 = ((z >> 11) + 1) / 9007199254740993.0   # (0, 1]
    u2 = (_splitmix64(z) >> 11) / 9007199254740992.0  # [0, 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


def quantise(value: float, quantum: float) -> float:
    """``value`` rounded to a whole number of ``quantum`` (unchanged if ``quantum`` is 0)."""
    return quantum * round(value / quantum) if quantum > 0.0 else value


def sense(
    state: SensorState | None, theta: float, dtheta: float, ddtheta: float, P_F: float, P_E: float,
    p: SensorParams,
) -> tuple[SensorReading, SensorState]:
    """One 1 kHz sample of the plant's ``theta`` (rad), ``dtheta`` (rad/s), ``ddtheta``
    (rad/s^2), ``P_F``, ``P_E`` (gauge Pa); ``state`` None at the first sample.

    Returns the reading and the state after this sample (pure: the caller commits it).
    """
    k = 0 if state is None else state.k
    if p.mode == "ideal":
        return SensorReading(theta, dtheta, ddtheta, P_F, P_E), SensorState(k + 1, theta, (), ())
    T = p.period
    th_q = quantise(theta, p.angle_quantum)
    fv = Butterworth2.design(p.velocity_cutoff, T)
    fa = Butterworth2.design(p.acceleration_cutoff, T)
    if state is None:
        v, sv = dtheta, settled(dtheta)
        a, sa = ddtheta, settled(ddtheta)
    else:
        v_prev = state.velocity[2]
        v, sv = fv.step((th_q - state.theta_q) / T, state.velocity)
        a, sa = fa.step((v - v_prev) / T, state.acceleration)
    noise = p.pressure_noise
    reading = SensorReading(th_q, v, a, P_F + noise * gaussian(p.seed, k, 0), P_E + noise * gaussian(p.seed, k, 1))
    return reading, SensorState(k + 1, th_q, sv, sa)
