"""A small FMU for testing masters: a state x with dx/dt = u (one explicit Euler step per communication
step), output x without direct feedthrough, start value x0."""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability
from pythonfmu.variables import Real


class Integrator(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.x = 0.0
        self.x0 = 1.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("x", causality=Fmi2Causality.output))
        self.register_variable(Real("x0", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))

    def exit_initialization_mode(self):
        self.x = self.x0

    def do_step(self, current_time, step_size):
        # u is held over the step: the exact solution of dx/dt = u with u constant
        self.x += self.u * step_size
        return True


globals().setdefault("_namespace_refs", []).append(globals())
