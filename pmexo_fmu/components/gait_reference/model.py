"""The gait reference (the normative knee curve's Fourier fit) and the average-pressure
schedule (section IV, D15).

Standard library only: this module travels inside the FMUs.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass
from typing import NamedTuple

from ...errors import ParameterError
from ..shared.common import require, require_finite

NORMATIVE_CSV = os.path.join(os.path.dirname(os.path.abspath(__file__)), "knee_flexion_normative.csv")
"""Public normative knee-flexion curve (Schwartz et al. 2008), shipped in this FMU's folder."""

HARMONICS = 6
"""Harmonics of the reference's Fourier fit (its RMS distance from the normative curve: docs/model.md, D15)."""

def read_normative_curve(path: str = NORMATIVE_CSV) -> tuple[list[float], list[float]]:
    """(gait-cycle percent, knee flexion deg) rows of a two-column CSV; ``#`` lines are comments."""
    pct, deg = [], []
    with open(path, newline="") as fh:
        rows = csv.reader(line for line in fh if not line.lstrip().startswith("#"))
        header = next(rows)
        if len(header) < 2:
            raise ParameterError("GaitReference", "path", path, f"expected two columns, got header {header!r}")
        for row in rows:
            if row:
                pct.append(float(row[0]))
                deg.append(float(row[1]))
    return pct, deg

class ReferenceSample(NamedTuple):
    """The knee reference and its derivatives at one instant (rad, rad/s, rad/s^2, rad/s^3)."""

    theta: float
    dtheta: float
    ddtheta: float
    dddtheta: float

@dataclass(frozen=True)
class GaitReference:
    """Periodic knee-angle reference: a truncated Fourier series of one gait cycle.

    ``theta(t) = c0 + sum_k a_k cos(k w t) + b_k sin(k w t)``, ``w = 2 pi f``, rad;
    ``t = 0`` is heel strike (0 % of the cycle). Derivatives are analytic, up to
    the third, which sigma1' needs (D15).
    """

    frequency: float = 0.2
    """Gait-cycle frequency, Hz (0.2 Hz: the 5 s cycle of Fig 3)."""
    c0: float = 0.0
    """Mean angle, rad."""
    a: tuple[float, ...] = ()
    """Cosine coefficients of harmonics 1..n, rad."""
    b: tuple[float, ...] = ()
    """Sine coefficients of harmonics 1..n, rad."""

    def __post_init__(self):
        require_finite(self)
        require("GaitReference", "frequency", self.frequency, self.frequency > 0.0, "must be > 0 Hz")
        require("GaitReference", "b", len(self.b), len(self.a) == len(self.b),
                "needs as many sine as cosine coefficients")

    @classmethod
    def fit(cls, frequency: float = 0.2, harmonics: int = HARMONICS, path: str = NORMATIVE_CSV) -> "GaitReference":
        """Least-squares Fourier fit of a normative curve sampled evenly over one cycle.

        The last row is dropped when it lies at 100 % (it repeats 0 %). On evenly
        spaced samples the discrete Fourier coefficients are the least-squares fit.
        """
        pct, deg = fit_samples(path)
        n = len(deg)
        require("GaitReference", "harmonics", harmonics,
                isinstance(harmonics, int) and 1 <= harmonics < n / 2,
                f"must be an integer in [1, {(n - 1) // 2}] for {n} samples")
        step = 100.0 / n
        if any(abs(p - i * step) > 1e-6 for i, p in enumerate(pct)):
            raise ParameterError("GaitReference", "path", path,
                                 f"samples must be evenly spaced from 0 % in steps of {step} %")
        y = [math.radians(d) for d in deg]
        c0 = sum(y) / n
        a, b = [], []
        for k in range(1, harmonics + 1):
            a.append(2.0 / n * sum(yj * math.cos(2 * math.pi * k * j / n) for j, yj in enumerate(y)))
            b.append(2.0 / n * sum(yj * math.sin(2 * math.pi * k * j / n) for j, yj in enumerate(y)))
        return cls(frequency=frequency, c0=c0, a=tuple(a), b=tuple(b))

    @property
    def harmonics(self) -> int:
        """Number of harmonics of the series."""
        return len(self.a)

    def at_phase(self, phase: float) -> float:
        """Angle (rad) at a gait-cycle fraction ``phase`` (0 = heel strike, 1 = the next)."""
        return self(phase / self.frequency).theta

    def __call__(self, t: float) -> ReferenceSample:
        w = 2.0 * math.pi * self.frequency
        th, d1, d2, d3 = self.c0, 0.0, 0.0, 0.0
        for k, (ak, bk) in enumerate(zip(self.a, self.b), start=1):
            kw = k * w
            c, s = math.cos(kw * t), math.sin(kw * t)
            th += ak * c + bk * s
            d1 += kw * (bk * c - ak * s)
            d2 -= kw * kw * (ak * c + bk * s)
            d3 += kw * kw * kw * (ak * s - bk * c)
        return ReferenceSample(th, d1, d2, d3)

def smoothstep(u: float) -> tuple[float, float]:
    """Cosine blend 0 -> 1 on u in [0, 1] and its derivative d/du."""
    if u <= 0.0:
        return 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0
    return 0.5 - 0.5 * math.cos(math.pi * u), 0.5 * math.pi * math.sin(math.pi * u)

@dataclass(frozen=True)
class PressureSchedule:
    """Average-pressure set point as a staircase of levels (Fig 3's steps).

    ``levels`` are ``(time s, gauge Pa)`` pairs in increasing time, the first at
    or before the start. With ``ramp = 0`` each change is a true step (derivative
    zero); with ``ramp > 0`` it is a cosine blend over ``ramp`` seconds, with its
    analytic derivative.
    """

    levels: tuple[tuple[float, float], ...] = ((0.0, 360.0e3),)
    ramp: float = 0.0
    """Duration of each transition, s."""

    def __post_init__(self):
        require("PressureSchedule", "levels", self.levels, len(self.levels) >= 1, "needs at least one level")
        times = [t for t, _ in self.levels]
        for t, p in self.levels:
            require("PressureSchedule", "levels", (t, p), math.isfinite(t) and math.isfinite(p),
                    "times and pressures must be finite")
            require("PressureSchedule", "levels", (t, p), p >= 0.0, "set points must be >= 0 Pa gauge")
        require("PressureSchedule", "levels", times, all(b > a for a, b in zip(times, times[1:])),
                "times must increase")
        require("PressureSchedule", "ramp", self.ramp, math.isfinite(self.ramp) and self.ramp >= 0.0,
                "must be >= 0 s")
        gaps = [b - a for a, b in zip(times, times[1:])]
        require("PressureSchedule", "ramp", self.ramp, all(self.ramp <= g for g in gaps),
                "must not exceed the time between two levels")

    @classmethod
    def parse_levels(cls, text: str, pressure_unit: float = 1.0) -> tuple[tuple[float, float], ...]:
        """``"0:200,10:320"`` -> ((0.0, 200 u), (10.0, 320 u)): TIME_S:PRESSURE pairs,
        pressures multiplied by ``pressure_unit`` (1 for Pa, 1e3 for kPa)."""
        levels = []
        for item in text.split(","):
            t, sep, p = item.partition(":")
            try:
                if not sep:
                    raise ValueError(item)
                levels.append((float(t), float(p) * pressure_unit))
            except ValueError:
                raise ParameterError("PressureSchedule", "levels", item.strip(), "must be TIME_S:PRESSURE") from None
        return tuple(levels)

    @staticmethod
    def levels_text(levels, pressure_unit: float = 1.0) -> str:
        """``((0.0, 200e3), (10.0, 320e3))`` -> ``"0.0:200000.0,10.0:320000.0"`` (the inverse of
        :meth:`parse_levels`)."""
        return ",".join(f"{t!r}:{p / pressure_unit!r}" for t, p in levels)

    @classmethod
    def constant(cls, P0: float) -> "PressureSchedule":
        """A single level from t = 0."""
        return cls(levels=((0.0, P0),))

    def __call__(self, t: float) -> tuple[float, float]:
        """(set point gauge Pa, its derivative Pa/s) at time ``t``."""
        value, rate = self.levels[0][1], 0.0
        for (_, p_prev), (t_i, p_i) in zip(self.levels, self.levels[1:]):
            if t < t_i:
                break
            if self.ramp > 0.0 and t < t_i + self.ramp:
                s, ds = smoothstep((t - t_i) / self.ramp)
                return p_prev + (p_i - p_prev) * s, (p_i - p_prev) * ds / self.ramp
            value = p_i
        return value, rate
def fit_samples(path: str = NORMATIVE_CSV) -> tuple[list[float], list[float]]:
    """The normative curve's samples the Fourier fit is made on (percent of the cycle, deg): the
    last row dropped when it lies at 100 % (it repeats 0 %)."""
    pct, deg = read_normative_curve(path)
    if pct and pct[-1] >= 100.0:
        pct, deg = pct[:-1], deg[:-1]
    return pct, deg


def fit_rms_deg(reference: "GaitReference", path: str = NORMATIVE_CSV) -> float:
    """The RMS distance of ``reference`` from the samples it was fitted to, deg (D15)."""
    pct, deg = fit_samples(path)
    err = [math.degrees(reference.at_phase(x / 100.0)) - d for x, d in zip(pct, deg)]
    return math.sqrt(sum(e * e for e in err) / len(err))


