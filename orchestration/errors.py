"""The master's exceptions: one base, one class per kind of failure.

Each also derives from the built-in exception a caller would expect (``ValueError``
for a bad system, ``RuntimeError`` for a failed run).
"""

from __future__ import annotations

from typing import Sequence


class OrchestrationError(Exception):
    """Base class of every error raised on purpose by ``orchestration``."""


class SystemDefinitionError(OrchestrationError, ValueError):
    """A co-simulation system (components, connections, experiment, its SSP file) is not
    valid. ``problems`` lists every problem found, each naming what is wrong."""

    def __init__(self, problems):
        self.problems = list(problems)
        super().__init__("invalid system:\n  - " + "\n  - ".join(self.problems))


class SimulationError(OrchestrationError, RuntimeError):
    """A run stopped because a signal became invalid: names the component, the
    variable, the simulation time and the offending value."""

    def __init__(self, component: str, variable: str, time: float, value, reason: str):
        self.component = component
        self.variable = variable
        self.time = time
        self.value = value
        self.reason = reason
        super().__init__(f"{component}.{variable} = {value!r} at t = {time:.6g} s: {reason}")


class CosimError(OrchestrationError, RuntimeError):
    """An FMI call returned discard, error or fatal (or raised): names the component,
    the FMI function, its status, the time, and carries the FMU's own last messages."""

    def __init__(self, component: str, function: str, status: str, time: float | None,
                 messages: Sequence[str]):
        self.component = component
        self.function = function
        self.status = status
        self.time = time
        self.messages = list(messages)
        at = f" at t = {time:.6g} s" if time is not None else ""
        detail = "; ".join(self.messages) if self.messages else "the FMU logged no message"
        super().__init__(f"{component}: {function}{at} returned {status}: {detail}")
