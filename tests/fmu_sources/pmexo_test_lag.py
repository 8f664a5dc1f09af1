"""A stateful stage for the test that adds a stage to the loop: a first-order lag on each
muscle pressure, as a pressure transducer's (``T dP_lag/dt = P - P_lag``).

It is written as the ``slave.py`` of a new FMU folder, ``pmexo_fmu/components/pressure_lag`` (the test
copies it there), as a new stage of the loop is: a slave class over the base class, its ports, its states and its dependencies.
"""

from __future__ import annotations

from .. import params as P
from ..shared.base import PmexoSlave, Port


class PressureLag(PmexoSlave):
    """The muscle pressures through a first-order lag of time constant ``T`` (a test stage); states
    P_F_lag, P_E_lag, the pressures held over each step. No direct feedthrough."""

    DEFAULT_STEP = 1.0e-3
    PORTS = (
        Port("P_F", "input", "Pa", "flexor pressure, gauge", 0.0),
        Port("P_E", "input", "Pa", "extensor pressure, gauge", 0.0),
        Port("P_F_lag", "output", "Pa", "flexor pressure through the lag (state)", 0.0),
        Port("P_E_lag", "output", "Pa", "extensor pressure through the lag (state)", 0.0),
        Port("T", "parameter", "s", "time constant of the lag", 5.0e-3, 0.0),
        Port("P_F_lag_start", "parameter", "Pa", "P_F_lag at the start", 200.0e3),
        Port("P_E_lag_start", "parameter", "Pa", "P_E_lag at the start", 200.0e3),
        Port("max_step", "parameter", "s", "largest internal RK4 substep", 1.0e-3, 0.0),
    )
    DEPENDENCIES = {}
    STATES = {"P_F_lag": "P_F_lag_start", "P_E_lag": "P_E_lag_start"}

    @staticmethod
    def rates(P_F, P_E, P_F_lag, P_E_lag, T):
        """dP_lag/dt of both sides, Pa/s: the stage's physics, which the loop's row gives the
        monolithic engine too."""
        return (P_F - P_F_lag) / T, (P_E - P_E_lag) / T

    def configure(self):
        P.require_positive(self, "T")
        P.require_positive(self, "max_step")

    def compute_outputs(self):
        pass  # the outputs are the states

    def advance(self, t, h):
        P_F, P_E, T = self.P_F, self.P_E, self.T
        self.integrate_states(lambda _t, y: self.rates(P_F, P_E, y[0], y[1], T), t, h)
