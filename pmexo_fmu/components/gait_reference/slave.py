"""The GaitReference FMU class: the reference signals, the controller's inputs."""

from __future__ import annotations

from .. import params as P
from ..shared.base import PmexoSlave, Port
from ..shared.common import P_GAUGE_MAX

REFERENCE_SIGNALS = (
    ("theta_ref", "rad", "knee angle reference", ()),
    ("dtheta_ref", "rad/s", "first derivative of the reference", ()),
    ("ddtheta_ref", "rad/s2", "second derivative of the reference", ()),
    ("dddtheta_ref", "rad/s3", "third derivative of the reference", ()),
    ("P0_ref", "Pa", "average-pressure set point, gauge", (0.0, P_GAUGE_MAX)),
    ("dP0_ref", "Pa/s", "derivative of the set point", ()),
)
"""The reference signals: outputs of GaitReference, inputs of the controller."""

class GaitReference(PmexoSlave):
    """Knee gait reference with its derivatives, and the average-pressure set point.

    A 6-harmonic Fourier fit of a normative knee-flexion curve (the data travels
    in the FMU), at ``gait_frequency``; the set point follows ``p0_schedule``
    (``"TIME_S:PA,TIME_S:PA,..."``, steps, or cosine ramps of ``p0_ramp`` s).
    Outputs are functions of time only.
    """

    DEFAULT_STEP = 0.01
    PORTS = (
        *(Port(n, "output", u, d, 0.0) for n, u, d, _ in REFERENCE_SIGNALS),
    ) + P.REFERENCE.ports + P.SCHEDULE.ports

    def configure(self):
        self.reference = P.REFERENCE.build(self)
        self.schedule = P.SCHEDULE.build(self)

    def compute_outputs(self):
        r = self.reference(self.time)
        self.theta_ref, self.dtheta_ref, self.ddtheta_ref, self.dddtheta_ref = r
        self.P0_ref, self.dP0_ref = self.schedule(self.time)
