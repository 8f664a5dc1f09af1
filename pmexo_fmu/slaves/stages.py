"""The four plant stages as FMUs: ValveFlow, MusclePressure, MuscleForce, KneeLoad.

Each is a thin class over the pure model (``pmexo_fmu.model``). Feedthrough stages
(ValveFlow, MuscleForce) compute their outputs from the inputs of the same
instant; stateful stages (MusclePressure, KneeLoad) integrate their states inside
``doStep`` with RK4 substeps of at most ``max_step``, the inputs held over the step.
"""

from __future__ import annotations


from ..errors import ParameterError
from ..model.bounds import DTHETA_MAX, angle_range, check_finite, check_knee, check_pressure, pressure_floor
from ..model.common import P_GAUGE_MAX, P_GAUGE_MIN
from ..model.force import flow_mode, joint_torque, muscle_forces
from ..model.load import knee_acceleration, stop_torque
from ..model.pressure import pressure_rates
from ..model.valve import effective_area, valve_mass_flow
from . import params as P
from .base import PmexoSlave, Port

_PA_MIN, _PA_MAX = P_GAUGE_MIN, P_GAUGE_MAX
THETA_LIMIT = 3.0
"""rad: the range of every knee-angle port, here and in the controller's FMUs (beyond +-172 deg the
geometry of eq 2/9 is meaningless)."""
DTHETA_LIMIT = DTHETA_MAX
"""rad/s: the range of every knee-velocity port (D26)."""


def _in(name, unit, description, lo=None, hi=None, start=0.0):
    return Port(name, "input", unit, description, start, lo, hi)


def _out(name, unit, description, derivative=None):
    return Port(name, "output", unit, description, 0.0, derivative=derivative)


def _local(name, unit, description, derivative=None):
    return Port(name, "local", unit, description, 0.0, derivative=derivative)


def _max_step(default):
    return Port("max_step", "parameter", "s", "largest internal RK4 substep", default, 0.0)


class ValveFlow(PmexoSlave):
    """Mass flow through the two proportional valves (eq 10-11, 51).

    ``A > 0`` connects a side to the supply, ``A < 0`` to the atmosphere; flow
    runs from the higher to the lower pressure, choked or unchoked. Areas beyond
    +-A_max are clipped (with a warning). Direct feedthrough.
    """

    DEFAULT_STEP = 1.0e-3
    PORTS = (
        _in("A_F", "m2", "flexor valve area command (> 0 fills from supply, < 0 exhausts; saturated at A_max)"),
        _in("A_E", "m2", "extensor valve area command (saturated at A_max)"),
        _in("P_F", "Pa", "flexor pressure, gauge", _PA_MIN, _PA_MAX),
        _in("P_E", "Pa", "extensor pressure, gauge", _PA_MIN, _PA_MAX),
        _out("mdot_F", "kg/s", "mass flow into the flexors"),
        _out("mdot_E", "kg/s", "mass flow into the extensors"),
        _out("A_F_eff", "m2", "flexor area the valve opens (differs from A_F with deadband)"),
        _out("A_E_eff", "m2", "extensor area the valve opens"),
    ) + P.GAS.ports + P.VALVE_FLOW.ports
    DEPENDENCIES = {
        "mdot_F": ("A_F", "P_F"), "mdot_E": ("A_E", "P_E"),
        "A_F_eff": ("A_F",), "A_E_eff": ("A_E",),
    }

    def configure(self):
        self.gas = P.GAS.build(self)
        self.valve = P.VALVE_FLOW.build(self)

    def compute_outputs(self):
        A_max = self.valve.A_max
        if abs(self.A_F) > A_max or abs(self.A_E) > A_max:
            for name in ("A_F", "A_E"):
                A = getattr(self, name)
                if abs(A) > A_max:
                    self._warn_once(name, f"input {name} = {A!r} at t = {self.time:.6g} s is beyond "
                                          f"A_max = {A_max!r} m2: saturated")
        self.A_F_eff = effective_area(self.A_F, self.valve)
        self.A_E_eff = effective_area(self.A_E, self.valve)
        self.mdot_F = valve_mass_flow(self.A_F_eff, self.P_F, self.gas, self.valve)
        self.mdot_E = valve_mass_flow(self.A_E_eff, self.P_E, self.gas, self.valve)
        if self.mdot_F - self.mdot_F != 0.0 or self.mdot_E - self.mdot_E != 0.0:  # nan or inf (D26)
            check_finite(self.instance_name, {"mdot_F": self.mdot_F, "mdot_E": self.mdot_E}, self.time)


class MusclePressure(PmexoSlave):
    """Pressure of the flexor and extensor pairs (eq 2, 8, 9); states P_F, P_E.

    The mass flows and the joint motion are held over each communication step.
    """

    DEFAULT_STEP = 1.0e-3
    PORTS = (
        _in("mdot_F", "kg/s", "mass flow into the flexors"),
        _in("mdot_E", "kg/s", "mass flow into the extensors"),
        _in("theta", "rad", "knee flexion angle", -THETA_LIMIT, THETA_LIMIT),
        _in("dtheta", "rad/s", "knee angular velocity", -DTHETA_LIMIT, DTHETA_LIMIT),
        _out("P_F", "Pa", "flexor pressure, gauge (state)"),
        _out("P_E", "Pa", "extensor pressure, gauge (state)"),
        _local("dP_F", "Pa/s", "derivative of P_F", derivative="P_F"),
        _local("dP_E", "Pa/s", "derivative of P_E", derivative="P_E"),
        Port("P_F_start", "parameter", "Pa", "flexor pressure at the start, gauge", 200.0e3, _PA_MIN, _PA_MAX),
        Port("P_E_start", "parameter", "Pa", "extensor pressure at the start, gauge", 200.0e3, _PA_MIN, _PA_MAX),
        _max_step(1.0e-3),
    ) + P.GAS.ports + P.GEOMETRY.ports
    DEPENDENCIES = {"dP_F": ("mdot_F", "theta", "dtheta"), "dP_E": ("mdot_E", "theta", "dtheta")}
    STATES = {"P_F": "P_F_start", "P_E": "P_E_start"}
    OUTPUTS_BEFORE_STEP = False  # the step's first RK4 stage evaluates the same pressure_rates

    def configure(self):
        self.gas = P.GAS.build(self)
        self.geo = P.GEOMETRY.build(self)
        P.require_positive(self, "max_step")
        self._P_range = (pressure_floor(self.gas), P_GAUGE_MAX)
        for name in ("P_F_start", "P_E_start"):  # the start state inside D26's bounds
            try:
                check_pressure(self.instance_name, name, getattr(self, name), self.gas)
            except ValueError as exc:
                raise ParameterError(self.instance_name, name, getattr(self, name), exc.requirement) from None

    def compute_outputs(self):
        self.dP_F, self.dP_E = pressure_rates(self.P_F, self.P_E, self.mdot_F, self.mdot_E,
                                              self.theta, self.dtheta, self.geo, self.gas)
        if self.dP_F - self.dP_F != 0.0 or self.dP_E - self.dP_E != 0.0:  # nan or inf (D26)
            check_finite(self.instance_name, {"dP_F": self.dP_F, "dP_E": self.dP_E}, self.time)

    def advance(self, t, h):
        mF, mE, th, dth, geo, gas = self.mdot_F, self.mdot_E, self.theta, self.dtheta, self.geo, self.gas
        self.integrate_states(lambda _t, y: pressure_rates(y[0], y[1], mF, mE, th, dth, geo, gas), t, h)
        # the states between vacuum and the models' range (D26: the supply's bound needs P_s, which this stage lacks)
        lo, hi = self._P_range
        if not (lo <= self.P_F <= hi and lo <= self.P_E <= hi):
            check_pressure(self.instance_name, "P_F", self.P_F, gas, None, t + h)
            check_pressure(self.instance_name, "P_E", self.P_E, gas, None, t + h)



class MuscleForce(PmexoSlave):
    """Cable force of the muscles and the net knee torque (eq 2, 4-7).

    The damping uses the inflation or deflation law by the sign of each side's
    mass flow, keeping the last mode while the flow is zero. Direct feedthrough.
    """

    DEFAULT_STEP = 1.0e-3
    PORTS = (
        _in("P_F", "Pa", "flexor pressure, gauge", _PA_MIN, _PA_MAX),
        _in("P_E", "Pa", "extensor pressure, gauge", _PA_MIN, _PA_MAX),
        _in("theta", "rad", "knee flexion angle", -THETA_LIMIT, THETA_LIMIT),
        _in("dtheta", "rad/s", "knee angular velocity", -DTHETA_LIMIT, DTHETA_LIMIT),
        _in("mdot_F", "kg/s", "mass flow into the flexors (selects the damping law)"),
        _in("mdot_E", "kg/s", "mass flow into the extensors (selects the damping law)"),
        _out("F_F", "N", "cable force of one flexor muscle"),
        _out("F_E", "N", "cable force of one extensor muscle"),
        _out("tau", "N.m", "net muscle torque on the knee, positive flexing"),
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


class KneeLoad(PmexoSlave):
    """Load dynamics of the knee (eq 3) with the joint's end stops (D20); states theta, dtheta.

    The muscle torque and the human torque are held over each communication step.
    """

    DEFAULT_STEP = 1.0e-3
    PORTS = (
        _in("tau", "N.m", "net muscle torque, positive flexing"),
        _in("tau_h", "N.m", "torque of the human on the knee, positive flexing"),
        _out("theta", "rad", "knee flexion angle (state)"),
        _out("dtheta", "rad/s", "knee angular velocity (state; derivative of theta)", derivative="theta"),
        _out("ddtheta", "rad/s2", "knee angular acceleration (derivative of dtheta)", derivative="dtheta"),
        _out("ddtheta_meas", "rad/s2", "acceleration sensor: the acceleration at the end of the last step, "
                                      "under the torque held over it (no direct feedthrough)"),
        _out("tau_stop", "N.m", "torque of the end stops, positive flexing (D20)"),
        Port("theta_start", "parameter", "rad", "knee angle at the start", 0.0, -THETA_LIMIT, THETA_LIMIT),
        Port("dtheta_start", "parameter", "rad/s", "knee velocity at the start", 0.0, -DTHETA_LIMIT, DTHETA_LIMIT),
        Port("ddtheta_start", "parameter", "rad/s2", "what the acceleration sensor ddtheta_meas reads before the "
             "first step (no step has ended: the acceleration under the start's torque)", 0.0),
        _max_step(1.0e-3),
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

