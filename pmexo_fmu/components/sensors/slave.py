"""The Sensors FMU class."""

from __future__ import annotations

from .. import params as P
from ..shared.base import Port, SampledSlave
from ..shared.common import P_GAUGE_MAX, P_GAUGE_MIN
from ..shared.stage import DTHETA_LIMIT, THETA_LIMIT
from .model import sense

class Sensors(SampledSlave):
    """The 1 kHz sensing stage between the plant and the controller (section IV, D21).

    Samples the knee angle, velocity and acceleration and both pressures every
    ``period`` and gives what the controller receives: the plant's own values
    (``realistic = false``, the default), or a quantised angle, noisy pressures from
    a fixed seed and velocity and acceleration estimated by filtered differences of
    the quantised angle. Direct feedthrough at each sample, held between samples.
    """

    DEFAULT_STEP = 1.0e-3
    PORTS = (
        Port("theta", "input", "rad", "knee flexion angle of the plant", 0.0, -THETA_LIMIT, THETA_LIMIT),
        Port("dtheta", "input", "rad/s", "knee angular velocity of the plant (used by the ideal sensor)",
             0.0, -DTHETA_LIMIT, DTHETA_LIMIT),
        Port("ddtheta", "input", "rad/s2", "knee angular acceleration of the plant (used by the ideal sensor)",
             0.0),
        Port("P_F", "input", "Pa", "flexor pressure of the plant, gauge", 0.0, P_GAUGE_MIN, P_GAUGE_MAX),
        Port("P_E", "input", "Pa", "extensor pressure of the plant, gauge", 0.0, P_GAUGE_MIN, P_GAUGE_MAX),
        Port("theta_meas", "output", "rad", "knee angle (quantised if realistic)", 0.0),
        Port("dtheta_meas", "output", "rad/s", "knee velocity (estimated if realistic)", 0.0),
        Port("ddtheta_meas", "output", "rad/s2", "knee acceleration (estimated if realistic)", 0.0),
        Port("P_F_meas", "output", "Pa", "flexor pressure, gauge (with noise if realistic)", 0.0),
        Port("P_E_meas", "output", "Pa", "extensor pressure, gauge (with noise if realistic)", 0.0),
    ) + P.SENSORS.ports
    DEPENDENCIES = {
        "theta_meas": ("theta",), "dtheta_meas": ("theta", "dtheta"), "ddtheta_meas": ("theta", "ddtheta"),
        "P_F_meas": ("P_F",), "P_E_meas": ("P_E",),
    }

    def __init__(self, **kwargs):
        self._state = None
        super().__init__(**kwargs)

    def configure(self):
        self.params = P.SENSORS.build(self)

    def sample_period(self):
        return self.params.period

    def sample(self):
        m, state = sense(self._state, self.theta, self.dtheta, self.ddtheta, self.P_F, self.P_E, self.params)
        self.theta_meas, self.dtheta_meas, self.ddtheta_meas, self.P_F_meas, self.P_E_meas = m
        return state

    def commit(self, pending):
        if pending is not None:
            self._state = pending
