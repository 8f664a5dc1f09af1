"""Transport delay and jitter on the loop's connections: the bus between the sensors and the
controller (sensing) and between the controller and the valves (actuation).

A scenario's ``sensing_delay_ms``, ``actuation_delay_ms``, ``jitter_ms`` and ``bus_seed`` give a
:class:`BusParams`. The co-simulation puts the Delay FMU (:mod:`pmexo_fmu.build.c_delay`) on those
connections (:func:`pmexo_fmu.engines.cosim.scenario_system`), so an exported SSP carries it; the
monolithic engine runs :class:`DelayLine`, this module's copy of the FMU's law (its page,
``pmexo_fmu/components/delay/Delay.md``): the same samples, the same seeded jitter, so the two
engines can still be compared. A delay of 0 on both buses leaves the loop as it is, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pmexo_fmu.errors import ScenarioError

MASK = (1 << 64) - 1
PARAMETERS = ("sensing_delay_ms", "actuation_delay_ms", "jitter_ms")
"""The scenario parameters of the buses that are times (``bus_seed`` besides)."""


@dataclass(frozen=True)
class BusParams:
    """The buses of a scenario, s (0: no bus on those connections)."""

    sensing_delay: float = 0.0
    actuation_delay: float = 0.0
    jitter: float = 0.0
    """Largest deviation of each sample's delay, on every bus that has one."""
    seed: int = 1
    """Seed of the sensing bus's jitter; the actuation bus takes ``seed + 1``."""

    @property
    def active(self) -> bool:
        return self.sensing_delay > 0.0 or self.actuation_delay > 0.0

    def fmu_parameters(self, which: str) -> dict:
        """The Delay FMU's parameter values for the ``sensing`` or ``actuation`` bus."""
        delay = self.sensing_delay if which == "sensing" else self.actuation_delay
        return {"delay": delay, "jitter": self.jitter, "seed": self.seed if which == "sensing" else self.seed + 1}

    def line(self, which: str) -> "DelayLine | None":
        """A fresh line with the same parameters for one bus (the monolithic engine's), or None where it
        has no delay."""
        p = self.fmu_parameters(which)
        return DelayLine(**p) if p["delay"] > 0.0 else None


def delay_connections(system, targets, delay: float, jitter: float = 0.0, seed: int = 1, fmu_dir: str = "fmus",
                      name: str = "bus", step: float | None = None, log=None):
    """A copy of an :class:`orchestration.system.System` (a scenario's, an SSP's, your own) with the
    Delay FMU on the connections into ``targets`` (their ``component.variable`` names, in channel
    order): one instance ``name`` of ``Delay<N>`` (built into ``fmu_dir`` if need be), stepping at
    ``step`` (by default the experiment's base step), each connection through one of its channels,
    its factor and offset kept on the way in. Refused by name: a target no connection drives, a
    component named ``name`` already, a delay or jitter the Delay FMU would refuse. ``log`` hears of a
    Delay FMU built."""
    from dataclasses import replace

    from orchestration.system import Component, Connection
    from pmexo_fmu.build.c_delay import ensure_delay_fmu

    targets = list(targets)
    step = system.experiment.base_step if step is None else step
    driven = {c.target: c for c in system.connections}
    unknown = [t for t in targets if t not in driven]
    if unknown or not targets:
        raise ScenarioError(f"delay_connections: {unknown or 'no targets'} {'is' if len(unknown) == 1 else 'are'} "
                            f"driven by no connection of system {system.name!r}")
    if any(c.name == name for c in system.components):
        raise ScenarioError(f"delay_connections: system {system.name!r} already has a component {name!r}")
    n = round(delay / step) if math.isfinite(delay) and step > 0 else -1
    if not (math.isfinite(delay) and delay >= 0.0) or n < 0 or abs(n * step - delay) > 1e-9 * max(1.0, delay):
        raise ScenarioError(f"delay_connections: delay {delay!r} s is not a whole number (>= 0) of the step {step!r} s")
    if not (math.isfinite(jitter) and 0.0 <= jitter <= delay * (1 + 1e-9)):
        raise ScenarioError(f"delay_connections: jitter {jitter!r} s must be >= 0 and at most the delay {delay!r} s")
    units = [_unit(system, t) for t in targets]  # each channel in the unit of the input it drives
    fmu = ensure_delay_fmu(len(targets), fmu_dir, units if any(units) else None, log)
    channel = {t: k for k, t in enumerate(targets, start=1)}
    wires = []
    for c in system.connections:
        if c.target in channel:
            k = channel[c.target]
            wires += [Connection(c.source, f"{name}.u{k}", c.factor, c.offset), Connection(f"{name}.y{k}", c.target)]
        else:
            wires.append(c)
    bus = Component(name, str(fmu), step, {"delay": delay, "jitter": jitter, "seed": seed})
    return replace(system, components=[*system.components, bus], connections=wires)


def _unit(system, target: str) -> str | None:
    """The unit the input ``component.variable`` of ``system`` declares, if the unit table knows it."""
    from orchestration.system import describe_fmu
    from pmexo_fmu.units import UNITS

    comp, _, var = target.partition(".")
    info = describe_fmu(system.component(comp).fmu).get(var)
    unit = info.unit if info is not None else None
    return unit if unit in UNITS else None


def bus_params(name: str, v: dict, period: float) -> BusParams:
    """Scenario ``name``'s buses from its parameter values ``v`` (each of :data:`PARAMETERS` checked
    >= 0 by the scenario, D28): each delay a whole number of sensing periods (``period``: the rate both
    engines carry a bus at), the jitter at most every delay it applies to, and none without a delay."""
    delays = {}
    for key in ("sensing_delay_ms", "actuation_delay_ms"):
        d = v[key] / 1e3
        n = round(d / period)
        if abs(n * period - d) > 1e-9 * max(1.0, d):
            raise ScenarioError(f"scenario {name!r}: parameter {key!r} = {v[key]!r} ms is not a whole number of "
                                f"sensing periods ({period * 1e3:g} ms): a sample could not arrive on one")
        delays[key] = n * period
    jitter = v["jitter_ms"] / 1e3
    on = [k for k, d in delays.items() if d > 0.0]
    if jitter > 0.0 and not on:
        raise ScenarioError(f"scenario {name!r}: parameter 'jitter_ms' = {v['jitter_ms']!r} applies to a delayed "
                            "connection: set sensing_delay_ms or actuation_delay_ms too")
    for key in on:
        if jitter > delays[key] * (1 + 1e-9):
            raise ScenarioError(f"scenario {name!r}: parameter 'jitter_ms' = {v['jitter_ms']!r} is larger than "
                                f"{key} = {v[key]!r}: a sample would arrive before it was sent (jitter <= delay)")
    return BusParams(delays["sensing_delay_ms"], delays["actuation_delay_ms"], jitter, v["bus_seed"])


def _uniform(state: int) -> tuple[float, int]:
    """splitmix64 as the Delay FMU's C draws it: a number in [0, 1) and the next state."""
    state = (state + 0x9E3779B97F4A7C15) & MASK
    z = state
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
    z ^= z >> 31
    return (z >> 11) * (1.0 / 9007199254740992.0), state


def _tol(t: float) -> float:
    return 1e-9 * max(abs(t), 1.0)


class DelayLine:
    """The Delay FMU's law (first in, first out; every communication point sends) for the
    monolithic engine: :meth:`at` is one communication point, with the values sent there."""

    def __init__(self, delay: float, jitter: float = 0.0, seed: int = 1):
        if not (math.isfinite(delay) and delay >= 0.0 and math.isfinite(jitter) and 0.0 <= jitter <= delay):
            raise ValueError(f"DelayLine: delay {delay!r} s and jitter {jitter!r} s need 0 <= jitter <= delay")
        self.delay, self.jitter = delay, jitter
        self.rng = seed & 0xFFFFFFFF  # as the C FMU: the seed's 32 bits
        self.queue: list[tuple[float, float, tuple]] = []  # (sent, arrival, values), in the order sent
        self.pending: list | None = None  # [sent, arrival, values] of the current communication point
        self.shown: tuple | None = None
        self.shown_sent = -math.inf
        self.sent_any = False
        self.first: tuple | None = None  # the first sample: the outputs until one arrives

    def at(self, t: float, values) -> tuple:
        """The outputs at the communication point ``t`` (non-decreasing), ``values`` sent there."""
        values = tuple(values)
        if self.pending is not None and t > self.pending[0] + _tol(self.pending[0]):
            self.queue.append(tuple(self.pending))  # the step from the last point sent its sample
            self.pending, self.sent_any = None, True
        if self.pending is None:
            j = 0.0
            if self.jitter > 0.0:
                r, self.rng = _uniform(self.rng)
                j = (2.0 * r - 1.0) * self.jitter
            arrival = t + self.delay + j
            if self.queue and arrival < self.queue[-1][1]:
                arrival = self.queue[-1][1]  # first in, first out
            self.pending = [t, arrival, values]
        self.pending[2] = values
        if not self.sent_any:
            self.first = values
        limit = t + _tol(t)
        newest, newest_sent = None, self.shown_sent
        kept = []
        for s in self.queue:
            if s[1] > limit:
                kept.append(s)
            elif s[0] > newest_sent:
                newest, newest_sent = s[2], s[0]
        self.queue = kept
        if self.pending[1] <= limit and self.pending[0] > newest_sent:
            newest, newest_sent = self.pending[2], self.pending[0]
        if newest is None:
            return self.shown if self.shown is not None else self.first  # the line starts full
        self.shown, self.shown_sent = newest, newest_sent
        return newest
