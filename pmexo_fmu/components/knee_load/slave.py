"""The KneeLoad FMU class: a thin class over the pure model (``model.py``)."""

from __future__ import annotations

from ...errors import ParameterError
from .. import params as P
from ..shared.base import PmexoSlave, Port
from ..shared.bounds import DTHETA_MAX, angle_range, check_finite, check_knee
from ..shared.stage import DTHETA_LIMIT, THETA_LIMIT, in_port, max_step_port, out_port
from .model import knee_acceleration, stop_torque


class KneeLoad(PmexoSlave):
    """Load dynamics of the knee (eq 3) with the joint's end stops (D20); states theta, dtheta.

    The muscle torque and the human torque are held over each communication step.
    """

    DEFAULT_STEP = 1.0e-3
    PORTS = (
        in_port("tau", "N.m", "net muscle torque, positive flexing"),
        in_port("tau_h", "N.m", "torque of the human on the knee, positive flexing"),
        out_port("theta", "rad", "knee flexion angle (state)"),
        out_port("dtheta", "rad/s", "knee angular velocity (state; derivative of theta)", derivative="theta"),
        out_port("ddtheta", "rad/s2", "knee angular acceleration (derivative of dtheta)", derivative="dtheta"),
        out_port("ddtheta_meas", "rad/s2", "acceleration sensor: the acceleration at the end of the last step, "
                                      "under the torque held over it (no direct feedthrough)"),
        out_port("tau_stop", "N.m", "torque of the end stops, positive flexing (D20)"),
        Port("theta_start", "parameter", "rad", "knee angle at the start", 0.0, -THETA_LIMIT, THETA_LIMIT),
        Port("dtheta_start", "parameter", "rad/s", "knee velocity at the start", 0.0, -DTHETA_LIMIT, DTHETA_LIMIT),
        Port("ddtheta_start", "parameter", "rad/s2", "what the acceleration sensor ddtheta_meas reads before the "
             "first step (no step has ended: the acceleration under the start's torque)", 0.0),
        max_step_port(1.0e-3),
    ) + P.LOAD.ports
    DEPENDENCIES = {"ddtheta": ("tau", "tau_h")}
    STATES = {"theta": "theta_start", "dtheta": "dtheta_start"}
    STEP_OUTPUTS = ("theta", "dtheta", "ddtheta_meas")
    OUTPUTS_BEFORE_STEP = False  # the step's first RK4 stage evaluates the same knee_acceleration

    def configure(self):
        self.lp = P.LOAD.build(self)
        P.require_positive(self, "max_step")
        self._theta_range = angle_range(self.lp)
        try:  # the start state inside D26's bounds
            check_knee(self.instance_name, self.theta_start, self.dtheta_start, self.lp,
                       names=("theta_start", "dtheta_start"))
        except ValueError as exc:
            raise ParameterError(self.instance_name, exc.variable, exc.value, exc.requirement) from None

    def compute_outputs(self):
        self.ddtheta = knee_acceleration(self.theta, self.dtheta, self.tau, self.tau_h, self.lp)
        self.tau_stop = stop_torque(self.theta, self.dtheta, self.lp)
        if self.ddtheta - self.ddtheta != 0.0 or self.tau_stop - self.tau_stop != 0.0:  # nan or inf (D26)
            check_finite(self.instance_name, {"ddtheta": self.ddtheta, "tau_stop": self.tau_stop}, self.time)
        if not self.stepped:  # a parameter, never the inputs of this instant: ddtheta_meas has no feedthrough
            self.ddtheta_meas = self.ddtheta_start

    def advance(self, t, h):
        tau, tau_h, lp = self.tau, self.tau_h, self.lp
        self.integrate_states(lambda _t, y: (y[1], knee_acceleration(y[0], y[1], tau, tau_h, lp)), t, h)
        lo, hi = self._theta_range
        if not (lo <= self.theta <= hi and -DTHETA_MAX <= self.dtheta <= DTHETA_MAX):  # inside the end stops (D26)
            check_knee(self.instance_name, self.theta, self.dtheta, lp, t + h)
        self.ddtheta_meas = knee_acceleration(self.theta, self.dtheta, tau, tau_h, lp)
        if self.ddtheta_meas - self.ddtheta_meas != 0.0:
            check_finite(self.instance_name, {"ddtheta_meas": self.ddtheta_meas}, t + h)
