"""The project's exceptions.

Every error raised on purpose by pmexo-fmu derives from :class:`PmexoError`. The
subclasses also derive from the built-in exception a caller would expect
(``ValueError`` for bad input, ``RuntimeError`` for a failed run), so that
``except ValueError`` keeps working for code that does not know this package.

The co-simulation master's own errors (an invalid system, a failed FMU call, a
signal gone bad in a run) are in :mod:`orchestration.errors`; the monolithic
engine raises the same :class:`orchestration.errors.SimulationError`.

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
