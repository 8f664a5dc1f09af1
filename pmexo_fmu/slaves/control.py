"""The controller and the scenario sources as FMUs: SlidingModeController,
GaitReference, HumanTorque, and the GaitAssessment supervisor (D24).

The controller's ports are a contract other tools wire to (SI units, pressures
gauge); see ``docs/fmus/SlidingModeController.md``.
"""

from __future__ import annotations

import math

from ..errors import ModelDomainError
from ..model.common import P_GAUGE_MAX, P_GAUGE_MIN
from ..model.assessment import assess
from ..model.controller import Reference, smc_control
from ..model.sensors import sense
from . import params as P
from .base import PmexoSlave, Port, SampledSlave
from .stages import DTHETA_LIMIT, THETA_LIMIT

_REFERENCE = (
    ("theta_ref", "rad", "knee angle reference", ()),
    ("dtheta_ref", "rad/s", "first derivative of the reference", ()),
    ("ddtheta_ref", "rad/s2", "second derivative of the reference", ()),
    ("dddtheta_ref", "rad/s3", "third derivative of the reference", ()),
    ("P0_ref", "Pa", "average-pressure set point, gauge", (0.0, P_GAUGE_MAX)),
    ("dP0_ref", "Pa/s", "derivative of the set point", ()),
)
"""The reference signals: outputs of GaitReference, inputs of the controller."""

_CONTROLLER_INPUTS = (
    Port("theta", "input", "rad", "knee flexion angle", 0.0, -THETA_LIMIT, THETA_LIMIT),
    Port("dtheta", "input", "rad/s", "knee angular velocity", 0.0, -DTHETA_LIMIT, DTHETA_LIMIT),
    Port("P_F", "input", "Pa", "flexor pressure, gauge", 0.0, P_GAUGE_MIN, P_GAUGE_MAX),
    Port("P_E", "input", "Pa", "extensor pressure, gauge", 0.0, P_GAUGE_MIN, P_GAUGE_MAX),
    *(Port(n, "input", u, d, 0.0, *lim) for n, u, d, lim in _REFERENCE),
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


class GaitReference(PmexoSlave):
    """Knee gait reference with its derivatives, and the average-pressure set point.

    A 6-harmonic Fourier fit of a normative knee-flexion curve (the data travels
    in the FMU), at ``gait_frequency``; the set point follows ``p0_schedule``
    (``"TIME_S:PA,TIME_S:PA,..."``, steps, or cosine ramps of ``p0_ramp`` s).
    Outputs are functions of time only.
    """

    DEFAULT_STEP = 0.01
    PORTS = (
        *(Port(n, "output", u, d, 0.0) for n, u, d, _ in _REFERENCE),
    ) + P.REFERENCE.ports + P.SCHEDULE.ports

    def configure(self):
        self.reference = P.REFERENCE.build(self)
        self.schedule = P.SCHEDULE.build(self)

    def compute_outputs(self):
        r = self.reference(self.time)
        self.theta_ref, self.dtheta_ref, self.ddtheta_ref, self.dddtheta_ref = r
        self.P0_ref, self.dP0_ref = self.schedule(self.time)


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
