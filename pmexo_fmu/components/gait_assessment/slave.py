"""The GaitAssessment FMU class: the assist-as-needed supervisor (D24)."""

from __future__ import annotations

from .. import params as P
from ..shared.base import Port, SampledSlave
from ..shared.stage import THETA_LIMIT
from .model import assess

class GaitAssessment(SampledSlave):
    """Assist-as-needed supervisor: sets the average-pressure set point from the tracking error (D24).

    Replaces the fixed set point of GaitReference as the source of the controller's
    ``P0_ref``/``dP0_ref``. Every gait cycle it takes the RMS of ``theta - theta_ref`` and
    moves its target by an error-based law with a forgetting factor (Emken et al. 2005):
    ``T = clamp(P_min + f (T - P_min) + g max(0, e_rms - tolerance), P_min, P_max)``; the set
    point follows the target at most ``rate_limit``. Sampled at ``period`` (100 Hz) with
    zero-order hold. ``P0_ref`` depends on its state only; ``dP0_ref``, ``P0_target`` and
    ``error_rms`` take in the error of the sample that ends a gait cycle (direct feedthrough).
    """

    DEFAULT_STEP = 0.01
    PORTS = (
        Port("theta", "input", "rad", "knee flexion angle (as measured)", 0.0, -THETA_LIMIT, THETA_LIMIT),
        Port("theta_ref", "input", "rad", "knee angle reference", 0.0),
        Port("P0_ref", "output", "Pa", "average-pressure set point, gauge", 0.0),
        Port("dP0_ref", "output", "Pa/s", "derivative of the set point", 0.0),
        Port("P0_target", "output", "Pa", "target the set point moves to, gauge", 0.0),
        Port("error_rms", "output", "rad", "RMS tracking error of the last completed gait cycle", 0.0),
    ) + P.ASSESSMENT.ports
    # The set point comes from the state; at the last sample of a gait cycle the target, and
    # with it the slope, take in that sample's error.
    DEPENDENCIES = {"P0_ref": (), **{n: ("theta", "theta_ref") for n in ("dP0_ref", "P0_target", "error_rms")}}

    def __init__(self, **kwargs):
        self._state = None
        super().__init__(**kwargs)

    def configure(self):
        self.params = P.ASSESSMENT.build(self)

    def sample_period(self):
        return self.params.period

    def sample(self):
        out, state = assess(self._state, self.theta, self.theta_ref, self.params)
        self.P0_ref, self.dP0_ref, self.P0_target, self.error_rms = out
        return state

    def commit(self, pending):
        if pending is not None:
            self._state = pending
