"""The MuscleForce FMU class: a thin class over the pure model (``model.py``)."""

from __future__ import annotations

from .. import params as P
from ..shared.base import PmexoSlave
from ..shared.bounds import check_finite
from ..shared.stage import DTHETA_LIMIT, PA_MAX, PA_MIN, THETA_LIMIT, in_port, out_port
from .model import flow_mode, joint_torque, muscle_forces


class MuscleForce(PmexoSlave):
    """Cable force of the muscles and the net knee torque (eq 2, 4-7).

    The damping uses the inflation or deflation law by the sign of each side's
    mass flow, keeping the last mode while the flow is zero. Direct feedthrough.
    """

    DEFAULT_STEP = 1.0e-3
    PORTS = (
        in_port("P_F", "Pa", "flexor pressure, gauge", PA_MIN, PA_MAX),
        in_port("P_E", "Pa", "extensor pressure, gauge", PA_MIN, PA_MAX),
        in_port("theta", "rad", "knee flexion angle", -THETA_LIMIT, THETA_LIMIT),
        in_port("dtheta", "rad/s", "knee angular velocity", -DTHETA_LIMIT, DTHETA_LIMIT),
        in_port("mdot_F", "kg/s", "mass flow into the flexors (selects the damping law)"),
        in_port("mdot_E", "kg/s", "mass flow into the extensors (selects the damping law)"),
        out_port("F_F", "N", "cable force of one flexor muscle"),
        out_port("F_E", "N", "cable force of one extensor muscle"),
        out_port("tau", "N.m", "net muscle torque on the knee, positive flexing"),
    ) + P.GEOMETRY.ports + P.FORCE.ports
    _ALL = ("P_F", "P_E", "theta", "dtheta", "mdot_F", "mdot_E")
    DEPENDENCIES = {
        "F_F": ("P_F", "theta", "dtheta", "mdot_F"),
        "F_E": ("P_E", "theta", "dtheta", "mdot_E"),
        "tau": _ALL,
    }

    def __init__(self, **kwargs):
        self._modes = (True, True)
        super().__init__(**kwargs)

    def configure(self):
        self.geo = P.GEOMETRY.build(self)
        self.fp = P.FORCE.build(self)

    def _current_modes(self):
        return flow_mode(self.mdot_F, self._modes[0]), flow_mode(self.mdot_E, self._modes[1])

    def compute_outputs(self):
        mF, mE = self._current_modes()
        self.F_F, self.F_E = muscle_forces(self.P_F, self.P_E, self.theta, self.dtheta, mF, mE, self.geo, self.fp)
        self.tau = joint_torque(self.F_F, self.F_E, self.geo)
        if self.F_F - self.F_F != 0.0 or self.F_E - self.F_E != 0.0 or self.tau - self.tau != 0.0:  # (D26)
            check_finite(self.instance_name, {"F_F": self.F_F, "F_E": self.F_E, "tau": self.tau}, self.time)

    def advance(self, t, h):
        self._modes = self._current_modes()
