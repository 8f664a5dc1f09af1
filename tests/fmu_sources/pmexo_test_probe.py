"""A small FMU for testing masters: feedthrough y = 2 u (dependencies not declared),
a Boolean input, an Integer output, and faults on request (NaN, discard, exception, a step
that never returns, a step that exits the interpreter)."""
import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real


class Probe(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.flag = False
        self.count = 0
        self.nan_at = 1e9
        self.discard_at = 1e9
        self.raise_at = 1e9
        self.hang_at = 1e9
        self.exit_at = 1e9
        self.time = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Boolean("flag", causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        self.register_variable(Real("y", causality=Fmi2Causality.output, getter=self._y))
        self.register_variable(Integer("count", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete))
        for name in ("nan_at", "discard_at", "raise_at", "hang_at", "exit_at"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))

    def _y(self):
        return math.nan if self.time >= self.nan_at else 2.0 * self.u

    def do_step(self, current_time, step_size):
        while current_time >= self.hang_at:  # a model that loops forever
            pass
        if current_time >= self.exit_at:  # a model that exits the interpreter
            raise SystemExit(7)
        if current_time >= self.raise_at:
            raise RuntimeError(f"probe failed on purpose at t = {current_time}")
        if current_time >= self.discard_at:
            self.log(f"probe discards at t = {current_time}")
            return False
        self.time = current_time + step_size
        self.count += 1
        return True


globals().setdefault("_namespace_refs", []).append(globals())
