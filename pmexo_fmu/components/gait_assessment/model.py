"""Gait assessment: an assist-as-needed supervisor that sets the average pressure (D24).

The paper's further work: "a gait assessment module that provides reference compliance or
average pressure to the MIMO controller in order to adjust the assistance level". The module
observes the knee's tracking error over each gait cycle (what the joint encoder gives a
clinic, with no torque sensor and no model of the subject's leg) and adapts the average
pressure set point P0 once per cycle with an error-based law with a forgetting factor
(Emken, Bobrow and Reinkensmeyer, "Robotic movement training as an optimization problem:
designing a controller that assists only as needed", ICORR 2005; the same structure as
F_{i+1} = f F_i + g e_i there, with the assistance read as P0 above its floor), with a
tolerance below which an error asks for no assistance (the "tunnel" of assist-as-needed gait
training: Banala, Kim, Agrawal and Scholz, IEEE TNSRE 17(1), 2009):

    e_i   = RMS of (theta - theta_ref) over gait cycle i
    T_i+1 = clamp(P_min + f (T_i - P_min) + g max(0, e_i - e_tol), P_min, P_max)

Below the tolerance the forgetting factor f < 1 lowers the target towards P_min (more
compliance, less assistance); above it the error raises it. The set point P0 follows the
target at most ``rate_limit`` Pa/s, so that sigma2's robust slope k2 (D12) can follow, and
its derivative dP0 is the slope it takes to the next sample (the controller's feedforward).

Discrete time, sampled every ``period`` s from t = 0 (the controller's 100 Hz); a gait cycle
is ``round(1 / (frequency period))`` samples. Standard library only: this module travels
inside the FMUs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from ...errors import ModelDomainError
from ..shared.common import require, require_finite


@dataclass(frozen=True)
class AssessmentParams:
    """The assist-as-needed law's parameters; each an assumption, its reason in D24."""

    P_min: float = 180.0e3
    """Lowest set point, gauge Pa: the paper's lowest average pressure (Fig 4)."""
    P_max: float = 360.0e3
    """Highest set point, gauge Pa: the paper's highest average pressure (Fig 3-5)."""
    P_start: float = 360.0e3
    """Set point before the first assessment, gauge Pa: full assistance for a subject not yet assessed."""
    tolerance: float = math.radians(1.0)
    """Per-cycle RMS error that asks for no assistance, rad (1 deg, D24)."""
    gain: float = 90.0e3 / math.radians(1.0)
    """Pa of target per rad of RMS error above the tolerance (90 kPa per deg, D24)."""
    forgetting: float = 0.9
    """Forgetting factor per gait cycle, 0 < f <= 1 (D24)."""
    rate_limit: float = 10.0e3
    """Largest slope of the set point, Pa/s: a fifth of k2 = 50 kPa/s (D24)."""
    frequency: float = 0.2
    """Gait-cycle frequency, Hz: the assessment window is one cycle."""
    period: float = 0.01
    """Sampling period, s (the controller's 100 Hz)."""

    def __post_init__(self):
        require_finite(self)
        o = "GaitAssessment"
        require(o, "P_min", self.P_min, self.P_min >= 0.0, "must be >= 0 Pa gauge")
        require(o, "P_max", self.P_max, self.P_max > self.P_min, "must be > P_min")
        require(o, "P_start", self.P_start, self.P_min <= self.P_start <= self.P_max, "must be in [P_min, P_max]")
        require(o, "tolerance", self.tolerance, self.tolerance >= 0.0, "must be >= 0 rad")
        require(o, "gain", self.gain, self.gain >= 0.0, "must be >= 0 Pa/rad")
        require(o, "forgetting", self.forgetting, 0.0 < self.forgetting <= 1.0, "must be in (0, 1]")
        require(o, "rate_limit", self.rate_limit, self.rate_limit > 0.0, "must be > 0 Pa/s")
        require(o, "frequency", self.frequency, self.frequency > 0.0, "must be > 0 Hz")
        require(o, "period", self.period, self.period > 0.0, "must be > 0 s")
        n = 1.0 / (self.frequency * self.period)
        require(o, "frequency", self.frequency, n >= 2.0 and abs(n - round(n)) < 1e-6,
                f"a gait cycle must be a whole number (>= 2) of sampling periods ({self.period:g} s): "
                f"1/(frequency period) = {n:g}")

    @property
    def samples_per_cycle(self) -> int:
        return int(round(1.0 / (self.frequency * self.period)))

    def update_target(self, target: float, rms: float) -> float:
        """The law: the next cycle's target from this cycle's target and RMS error."""
        t = self.P_min + self.forgetting * (target - self.P_min) + self.gain * max(0.0, rms - self.tolerance)
        return max(self.P_min, min(self.P_max, t))


class AssessmentState(NamedTuple):
    P0: float
    """Set point at this sample, gauge Pa."""
    target: float
    """Target the set point moves to, gauge Pa."""
    sum_sq: float
    """Sum of the squared errors of this cycle so far, rad^2."""
    count: int
    """Samples of this cycle so far."""
    rms: float
    """RMS error of the last completed cycle, rad (0 before the first)."""


class AssessmentOutput(NamedTuple):
    P0: float
    """Average-pressure set point, gauge Pa."""
    dP0: float
    """Its slope to the next sample, Pa/s."""
    target: float
    """The target after this sample, gauge Pa."""
    rms: float
    """RMS error of the last completed gait cycle, rad."""


def initial_state(p: AssessmentParams) -> AssessmentState:
    return AssessmentState(p.P_start, p.P_start, 0.0, 0, 0.0)


def assess(state: AssessmentState | None, theta: float, theta_ref: float,
           p: AssessmentParams) -> tuple[AssessmentOutput, AssessmentState]:
    """One sample: the set point of this instant (from the state: no feedthrough), then the
    error of this instant taken into the cycle; at a cycle's last sample the target is updated."""
    if state is None:
        state = initial_state(p)
    e = theta - theta_ref
    if not math.isfinite(e):
        raise ModelDomainError("theta", theta, f"tracking error {e!r} is not finite", "GaitAssessment")
    P0, target, sum_sq, count, rms = state
    sum_sq += e * e
    count += 1
    if count >= p.samples_per_cycle:
        rms = math.sqrt(sum_sq / count)
        target = p.update_target(target, rms)
        sum_sq, count = 0.0, 0
    limit = p.rate_limit * p.period
    step = max(-limit, min(limit, target - P0))
    return (AssessmentOutput(P0, step / p.period, target, rms),
            AssessmentState(P0 + step, target, sum_sq, count, rms))
