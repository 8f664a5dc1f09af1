"""A pass-through stage for the test that adds a stage to the loop: ``tau_out = tau``.

It is written as a module of ``pmexo_fmu.slaves`` (the test copies it there), as a new stage
of the loop is: a slave class over the base class, its ports and its direct dependencies.
"""

from __future__ import annotations

from .base import PmexoSlave, Port


class TorqueRelay(PmexoSlave):
    """Passes the net muscle torque on to the knee unchanged (a test stage). Direct feedthrough."""

    DEFAULT_STEP = 1.0e-3
    PORTS = (
        Port("tau", "input", "N.m", "net muscle torque, positive flexing", 0.0),
        Port("tau_out", "output", "N.m", "the same torque, passed on", 0.0),
    )
    DEPENDENCIES = {"tau_out": ("tau",)}

    def compute_outputs(self):
        self.tau_out = self.tau
