"""The torque of the strapped subject and the subjects' leg segments (section IV, D16-D17).

Standard library only: this module travels inside the FMUs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from ..gait_reference.model import HARMONICS, GaitReference, smoothstep
from ..shared.common import G_ACCEL, require, require_finite

HUMAN_MODES = ("relaxed", "obstruct")

@dataclass(frozen=True)
class HumanTorque:
    """Torque the strapped subject applies to the knee, N m, positive flexing.

    ``"relaxed"``: zero. ``"obstruct"``: the subject resists the mechanism's
    flexion with ``magnitude`` N m from ``start`` to ``end`` of each gait cycle
    (fractions; the paper's window runs from the start of swing to maximum
    flexion, ~60-72 %: D16), rising and falling with cosine ramps of
    ``ramp`` (fraction of the cycle) inside the window.

    On top of either, an active subject (the ``assist`` scenario, D24) carries a growing
    share of their own leg along the reference: ``active_gain(t) (J_leg theta_ref'' +
    G_leg sin(theta_ref - theta_h))``, the gain rising from 0 at ``active_start`` to
    ``active_gain`` at ``active_end`` (s, cosine blend). 0 by default.
    """

    mode: str = "relaxed"
    magnitude: float = 15.0
    """Resisting torque at full effort, N m (an assumption: the paper gives none)."""
    start: float = 0.60
    end: float = 0.72
    ramp: float = 0.02
    frequency: float = 0.2
    """Gait-cycle frequency, Hz: the window repeats every cycle."""
    active_gain: float = 0.0
    """Share of their own leg's torque along the reference the subject gives at full activity (D24)."""
    active_start: float = 0.0
    """Time the subject starts to become active, s."""
    active_end: float = 0.0
    """Time the subject reaches ``active_gain``, s."""
    leg_inertia: float = 0.0
    """The subject's shank and foot about the knee, kg m^2 (D17)."""
    leg_gravity: float = 0.0
    """Their largest gravity torque, N m (D17)."""
    theta_h: float = 0.0
    """Thigh angle from the vertical, rad (as the load's, D6)."""
    harmonics: int = HARMONICS
    """Harmonics of the reference the subject follows (the controller's, D15)."""

    def __post_init__(self):
        require_finite(self)
        o = "HumanTorque"
        require(o, "active_gain", self.active_gain, 0.0 <= self.active_gain <= 2.0, "must be in [0, 2]")
        require(o, "active_start", self.active_start, self.active_start >= 0.0, "must be >= 0 s")
        require(o, "active_end", self.active_end, self.active_end >= self.active_start, "must be >= active_start")
        require(o, "leg_inertia", self.leg_inertia, self.leg_inertia >= 0.0, "must be >= 0 kg m^2")
        require(o, "leg_gravity", self.leg_gravity, self.leg_gravity >= 0.0, "must be >= 0 N m")
        object.__setattr__(self, "_reference", GaitReference.fit(self.frequency, self.harmonics)
                           if self.active_gain > 0.0 else None)
        require(o, "mode", self.mode, self.mode in HUMAN_MODES, f"must be one of {HUMAN_MODES}")
        require(o, "magnitude", self.magnitude, self.magnitude >= 0.0, "must be >= 0 N m")
        require(o, "start", self.start, 0.0 <= self.start < 1.0, "must be a cycle fraction in [0, 1)")
        require(o, "end", self.end, self.start < self.end <= 1.0, "must be in (start, 1]")
        require(o, "ramp", self.ramp, 0.0 <= self.ramp <= 0.5 * (self.end - self.start),
                "must be in [0, (end - start)/2]")
        require(o, "frequency", self.frequency, self.frequency > 0.0, "must be > 0 Hz")

    def weight(self, t: float) -> float:
        """Effort 0..1 at time ``t``."""
        if self.mode == "relaxed":
            return 0.0
        phase = (t * self.frequency) % 1.0
        if phase < self.start or phase > self.end:
            return 0.0
        if self.ramp == 0.0:
            return 1.0
        up, _ = smoothstep((phase - self.start) / self.ramp)
        down, _ = smoothstep((self.end - phase) / self.ramp)
        return min(up, down)

    def activity(self, t: float) -> float:
        """The active subject's gain at ``t`` (0 .. active_gain)."""
        if self.active_gain == 0.0 or t <= self.active_start:
            return 0.0
        if t >= self.active_end:
            return self.active_gain
        return self.active_gain * smoothstep((t - self.active_start) / (self.active_end - self.active_start))[0]

    def __call__(self, t: float) -> float:
        """Human torque at ``t``, N m (negative: resisting flexion)."""
        tau = -self.magnitude * self.weight(t)
        g = self.activity(t)
        if g > 0.0:
            r = self._reference(t)
            tau += g * (self.leg_inertia * r.ddtheta + self.leg_gravity * math.sin(r.theta - self.theta_h))
        return tau

@dataclass(frozen=True)
class Subject:
    """A subject of section IV, by sex, height and body mass."""

    name: str
    sex: str
    height: float
    """Body height, m."""
    mass: float
    """Body mass, kg."""

    def __post_init__(self):
        require("Subject", "height", self.height, math.isfinite(self.height) and 0.5 < self.height < 2.5,
                "must be a body height in m (0.5-2.5)")
        require("Subject", "mass", self.mass, math.isfinite(self.mass) and 10.0 < self.mass < 300.0,
                "must be a body mass in kg (10-300)")

class LegSegment(NamedTuple):
    """Shank and foot of a subject, about the knee (Winter's tables, D17)."""

    mass: float
    """kg: 0.061 M."""
    length: float
    """Knee to ankle, m: 0.246 H."""
    com: float
    """Centre of mass from the knee, m: 0.606 L."""
    inertia: float
    """Moment of inertia about the knee, kg m^2: m (0.735 L)^2."""
    gravity_torque: float
    """Largest gravity torque, N m: m g com."""

def leg_segment(subject: Subject) -> LegSegment:
    """Leg-and-foot segment of ``subject`` from anthropometric proportions (Winter)."""
    m = 0.061 * subject.mass
    L = 0.246 * subject.height
    com = 0.606 * L
    k = 0.735 * L
    return LegSegment(m, L, com, m * k * k, m * G_ACCEL * com)

SUBJECTS = {
    "fig3": Subject("fig3", "male", 1.78, 75.0),
    "S1": Subject("S1", "male", 1.85, 100.0),
    "S2": Subject("S2", "male", 1.78, 73.0),
    "S3": Subject("S3", "male", 1.79, 93.0),
    "S4": Subject("S4", "male", 1.70, 62.0),
    "S5": Subject("S5", "female", 1.67, 55.0),
}
"""The paper's subjects: ``fig3`` is the subject of the first and last experiments
(Fig 3 and Fig 5), S1-S5 those of Fig 4 (section IV)."""
