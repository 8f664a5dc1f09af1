"""The HumanTorque FMU class."""

from __future__ import annotations

import math

from ...errors import ModelDomainError
from .. import params as P
from ..shared.base import PmexoSlave, Port

class HumanTorque(PmexoSlave):
    """Torque of the strapped subject on the knee (relaxed, or obstructing in a
    window of every gait cycle with cosine ramps). Output is a function of time."""

    DEFAULT_STEP = 1.0e-3
    PORTS = (
        Port("tau_h", "output", "N.m", "torque of the human on the knee, positive flexing", 0.0),
    ) + P.HUMAN.ports

    def configure(self):
        self.human = P.HUMAN.build(self)

    def compute_outputs(self):
        self.tau_h = self.human(self.time)
        if not math.isfinite(self.tau_h):
            raise ModelDomainError("tau_h", self.tau_h, "is not finite", "HumanTorque")
