"""The roles beside the algorithm, as libcosim's: manipulators only write (through the exchange
graph's ``override``, ``bias`` and ``reset``; :class:`TimeEvents` is one), observers only read
(through views they cannot write). :class:`~orchestration.master.Execution` calls both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from .errors import OrchestrationError
from .graph import ExchangeGraph, ObserverView, ValuesView


# -- manipulators ---------------------------------------------------------------------

class Manipulator:
    """Writes the system's inputs; never reads its outputs (libcosim's manipulator role).

    Contract for implementers:

    1. ``start(graph)`` is called once before initialization with the execution's
       :class:`~orchestration.graph.ExchangeGraph`; check the targets there
       (:meth:`~orchestration.graph.ExchangeGraph.check_input`) so that a bad one is
       refused before a run.
    2. ``next_time()`` is the earliest time at which it acts next, s (``inf``: never
       again). The execution asks it after every action.
    3. ``act(t, writer)`` is called at the first instant ``t >= next_time()``, before
       the values of ``t`` are exchanged; it writes through ``writer.override(target,
       value)``, ``writer.bias(target, value)`` and ``writer.reset(target)`` (targets
       ``component.variable``, inputs of the system), which act from ``t`` on.
    """

    def start(self, graph: ExchangeGraph) -> None: ...

    def next_time(self) -> float:
        return math.inf

    def act(self, t: float, writer: ExchangeGraph) -> None: ...


ACTIONS = ("override", "bias", "reset")


@dataclass(frozen=True)
class TimeEvent:
    """At ``time``, ``action`` an input ``target`` (``component.variable``).

    ``override``: the input takes ``value`` from then on; ``bias``: ``value`` is added
    to what its connection delivers; ``reset``: back to the connection's value.
    """

    time: float
    target: str
    action: str
    value: float = 0.0

    def __post_init__(self):
        if self.action not in ACTIONS:
            raise OrchestrationError(f"time event on {self.target}: action {self.action!r} is not one of {ACTIONS}")
        if not math.isfinite(self.time) or not math.isfinite(self.value):
            raise OrchestrationError(f"time event on {self.target}: time and value must be finite")


class TimeEvents(Manipulator):
    """A scenario as data: :class:`TimeEvent`\\ s applied in time order."""

    def __init__(self, events: Sequence[TimeEvent]):
        self.events = sorted(events, key=lambda e: e.time)

    def start(self, graph: ExchangeGraph) -> None:
        for e in self.events:
            graph.check_input(e.target, f"time event at t = {e.time:g} s")

    def next_time(self) -> float:
        return self.events[0].time if self.events else math.inf

    def act(self, t: float, writer: ExchangeGraph) -> None:
        while self.events and self.events[0].time <= t + 1e-12:
            e = self.events.pop(0)
            getattr(writer, e.action)(e.target, *(() if e.action == "reset" else (e.value,)))


# -- observers ---------------------------------------------------------------------------

class Observer:
    """Reads the system's values; never writes. ``observe`` is called at every tick
    the observer asked for (``every`` ticks), after that instant's values are resolved.

    ``signals`` names the outputs (``component.variable``) that ``observe`` reads, known
    before the run starts; ``None`` (the default) means every output. The master reads an
    output only where a connection or an observer uses its value, so in ``values`` the
    outputs an observer did not name may be stale.

    ``start(view)`` gets an :class:`~orchestration.graph.ObserverView` (the system, the
    buffer index of each output, the time), and ``observe`` the values as a
    :class:`~orchestration.graph.ValuesView`: both read only."""

    every: int = 1
    signals: Sequence[str] | None = None

    def start(self, view: ObserverView) -> None: ...

    def observe(self, tick: int, t: float, values: ValuesView) -> None: ...

    def stop(self) -> None: ...
