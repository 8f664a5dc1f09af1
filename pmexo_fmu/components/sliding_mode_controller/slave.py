"""The SlidingModeController FMU class.

Its ports are a contract other tools wire to (SI units, pressures gauge); see its page,
``SlidingModeController.md`` beside this file.
"""

from __future__ import annotations

from .. import params as P
from ..gait_reference.slave import REFERENCE_SIGNALS
from ..shared.base import Port, SampledSlave
from ..shared.common import P_GAUGE_MAX, P_GAUGE_MIN
from ..shared.stage import DTHETA_LIMIT, THETA_LIMIT
from .model import Reference, smc_control

_CONTROLLER_INPUTS = (
    Port("theta", "input", "rad", "knee flexion angle", 0.0, -THETA_LIMIT, THETA_LIMIT),
    Port("dtheta", "input", "rad/s", "knee angular velocity", 0.0, -DTHETA_LIMIT, DTHETA_LIMIT),
    Port("P_F", "input", "Pa", "flexor pressure, gauge", 0.0, P_GAUGE_MIN, P_GAUGE_MAX),
    Port("P_E", "input", "Pa", "extensor pressure, gauge", 0.0, P_GAUGE_MIN, P_GAUGE_MAX),
    *(Port(n, "input", u, d, 0.0, *lim) for n, u, d, lim in REFERENCE_SIGNALS),
    Port("ddtheta", "input", "rad/s2", "measured knee acceleration: required with acceleration_measured "
         "(the default), unused otherwise", 0.0),
)

_CONTROLLER_OUTPUTS = (
    Port("A_F", "output", "m2", "flexor valve area (> 0 fills from supply, < 0 exhausts)", 0.0),
    Port("A_E", "output", "m2", "extensor valve area (> 0 fills from supply, < 0 exhausts)", 0.0),
    Port("U_F", "output", "V", "flexor valve voltage (eq 51)", 0.0),
    Port("U_E", "output", "V", "extensor valve voltage (eq 51)", 0.0),
    Port("sigma1", "output", "rad/s2", "trajectory sliding variable (eq 31)", 0.0),
    Port("sigma2", "output", "Pa", "average-pressure sliding variable (eq 32)", 0.0),
)

_CONTROLLER_STATE = (
    Port("e_integral", "output", "rad.s", "integral of the tracking error used in sigma1 at this sample "
         "(surface_integral; 0 otherwise)", 0.0),
)

class SlidingModeController(SampledSlave):
    """MIMO sliding-mode controller of knee angle and average pressure (eq 31-51).

    Sampled with zero-order hold: at every communication point that falls on a
    multiple of ``period`` (from the start time) the outputs are computed from the
    inputs of that instant (direct feedthrough, so a master that orders the
    exchange sees no extra delay); between samples they hold. Step it at its
    ``period`` (100 Hz) or at a divisor of it.
    """

    DEFAULT_STEP = 0.01
    PORTS = _CONTROLLER_INPUTS + _CONTROLLER_OUTPUTS + _CONTROLLER_STATE + P.CONTROLLER.ports + P.LOAD.ports + P.GEOMETRY.ports \
        + P.FORCE.ports + P.GAS.ports + P.VALVE.ports
    DEPENDENCIES = {p.name: tuple(i.name for i in _CONTROLLER_INPUTS) for p in _CONTROLLER_OUTPUTS}

    def __init__(self, **kwargs):
        self._modes = (True, True)
        self._integral = 0.0
        super().__init__(**kwargs)

    def configure(self):
        self.params = P.CONTROLLER.build(self, model=P.model_params(self))

    def sample_period(self):
        return self.params.period

    def sample(self):
        ref = Reference(self.theta_ref, self.dtheta_ref, self.ddtheta_ref, self.dddtheta_ref,
                        self.P0_ref, self.dP0_ref)
        u = smc_control(self.theta, self.dtheta, self.P_F, self.P_E, ref, self.params, self._modes,
                        self.ddtheta if self.params.acceleration == "measured" else None, self._integral)
        self.A_F, self.A_E, self.U_F, self.U_E, self.sigma1, self.sigma2 = u[:6]
        self.e_integral = self._integral
        return (u.inflating_F, u.inflating_E), u.integral

    def commit(self, pending):
        if pending is not None:
            self._modes, self._integral = pending  # the flow directions and the integral of e after this sample
