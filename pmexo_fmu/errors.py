"""The project's exceptions.

Every error raised on purpose by pmexo-fmu derives from :class:`PmexoError`. The
subclasses also derive from the built-in exception a caller would expect
(``ValueError`` for bad input, ``RuntimeError`` for a failed run), so that
``except ValueError`` keeps working for code that does not know this package.

Standard library only: this module travels inside the FMUs.
"""

from __future__ import annotations


class PmexoError(Exception):
    """Base class of every error raised by pmexo-fmu."""


class ParameterError(PmexoError, ValueError):
    """A model or controller parameter is outside its physical range."""

    def __init__(self, owner: str, name: str, value, requirement: str):
        self.owner = owner
        self.name = name
        self.value = value
        self.requirement = requirement
        super().__init__(f"{owner}.{name} = {value!r} is invalid: {requirement}")


class ScenarioError(PmexoError, ValueError):
    """A scenario name, parameter key or parameter value is not accepted."""


class ModelDomainError(PmexoError, ValueError):
    """A model function was called outside the domain where its physics holds.

    Raised by the pure model functions, which do not know the simulation time;
    simulators catch it and re-raise a :class:`SimulationError` with the time.
    """

    def __init__(self, variable: str, value, requirement: str, component: str = "model"):
        self.component = component
        self.variable = variable
        self.value = value
        self.requirement = requirement
        super().__init__(f"{component}.{variable} = {value!r} is outside the model's range: {requirement}")


class SystemDefinitionError(PmexoError, ValueError):
    """A co-simulation system (components, connections, experiment) is not valid.

    ``problems`` lists every problem found, each naming what is wrong.
    """

    def __init__(self, problems):
        self.problems = list(problems)
        super().__init__("invalid system:\n  - " + "\n  - ".join(self.problems))


class SimulationError(PmexoError, RuntimeError):
    """A run stopped because a signal became invalid.

    Attributes name the component, the variable, the simulation time and the
    offending value, so that the message can say exactly what went wrong.
    """

    def __init__(self, component: str, variable: str, time: float, value, reason: str):
        self.component = component
        self.variable = variable
        self.time = time
        self.value = value
        self.reason = reason
        super().__init__(
            f"{component}.{variable} = {value!r} at t = {time:.6g} s: {reason}"
        )
