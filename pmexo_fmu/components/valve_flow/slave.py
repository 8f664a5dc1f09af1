"""The ValveFlow FMU class: a thin class over the pure model (``model.py``)."""

from __future__ import annotations

from .. import params as P
from ..shared.base import PmexoSlave
from ..shared.bounds import check_finite
from ..shared.stage import PA_MAX, PA_MIN, in_port, out_port
from .model import effective_area, valve_mass_flow


class ValveFlow(PmexoSlave):
    """Mass flow through the two proportional valves (eq 10-11, 51).

    ``A > 0`` connects a side to the supply, ``A < 0`` to the atmosphere; flow
    runs from the higher to the lower pressure, choked or unchoked. Areas beyond
    +-A_max are clipped (with a warning). Direct feedthrough.
    """

    DEFAULT_STEP = 1.0e-3
    PORTS = (
        in_port("A_F", "m2", "flexor valve area command (> 0 fills from supply, < 0 exhausts; saturated at A_max)"),
        in_port("A_E", "m2", "extensor valve area command (saturated at A_max)"),
        in_port("P_F", "Pa", "flexor pressure, gauge", PA_MIN, PA_MAX),
        in_port("P_E", "Pa", "extensor pressure, gauge", PA_MIN, PA_MAX),
        out_port("mdot_F", "kg/s", "mass flow into the flexors"),
        out_port("mdot_E", "kg/s", "mass flow into the extensors"),
        out_port("A_F_eff", "m2", "flexor area the valve opens (differs from A_F with deadband)"),
        out_port("A_E_eff", "m2", "extensor area the valve opens"),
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
