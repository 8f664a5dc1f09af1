"""The MusclePressure FMU class: a thin class over the pure model (``model.py``)."""

from __future__ import annotations

from ...errors import ParameterError
from .. import params as P
from ..shared.base import PmexoSlave, Port
from ..shared.bounds import check_finite, check_pressure, pressure_floor
from ..shared.common import P_GAUGE_MAX
from ..shared.stage import DTHETA_LIMIT, PA_MAX, PA_MIN, THETA_LIMIT, in_port, local_port, max_step_port, out_port
from .model import pressure_rates


class MusclePressure(PmexoSlave):
    """Pressure of the flexor and extensor pairs (eq 2, 8, 9); states P_F, P_E.

    The mass flows and the joint motion are held over each communication step.
    """

    DEFAULT_STEP = 1.0e-3
    PORTS = (
        in_port("mdot_F", "kg/s", "mass flow into the flexors"),
        in_port("mdot_E", "kg/s", "mass flow into the extensors"),
        in_port("theta", "rad", "knee flexion angle", -THETA_LIMIT, THETA_LIMIT),
        in_port("dtheta", "rad/s", "knee angular velocity", -DTHETA_LIMIT, DTHETA_LIMIT),
        out_port("P_F", "Pa", "flexor pressure, gauge (state)"),
        out_port("P_E", "Pa", "extensor pressure, gauge (state)"),
        local_port("dP_F", "Pa/s", "derivative of P_F", derivative="P_F"),
        local_port("dP_E", "Pa/s", "derivative of P_E", derivative="P_E"),
        Port("P_F_start", "parameter", "Pa", "flexor pressure at the start, gauge", 200.0e3, PA_MIN, PA_MAX),
        Port("P_E_start", "parameter", "Pa", "extensor pressure at the start, gauge", 200.0e3, PA_MIN, PA_MAX),
        max_step_port(1.0e-3),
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
