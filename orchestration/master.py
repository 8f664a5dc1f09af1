"""The multi-rate co-simulation master, in the shape of libcosim.

- :class:`Execution` owns time as an integer tick count (``t = start + k * base_step``,
  never an accumulated float), instantiates and frees the components, and runs an
  algorithm; observers only read, manipulators only write.
- :class:`GaussSeidel` (default) resolves, at every tick, the values of that instant
  in the order of the variables' direct dependencies (inputs are set, then the
  outputs that depend on them are read), and only then steps the components that
  are due. A feedthrough component therefore sees its inputs of the same instant.
- :class:`Jacobi` reproduces libcosim's fixed-step algorithm: the due components
  step first, then their outputs are transferred along every connection; each
  edge carries a delay of at least one step of its source.

Exchange between rates (both algorithms): a component with step ``n * base_step``
is *due* at ticks ``k`` with ``k % n == 0``. Its inputs are set only when it is due
(it samples its inputs at its own rate and holds them over its step). Its outputs
are read only when it is due, so a fast component sees a slow one's outputs
sampled at the slow one's communication points and held between them (zero-order
hold); a slow component sees a fast one's outputs of the instant it samples them.
"""

from __future__ import annotations

import ctypes
import math
import time as _time
from typing import Callable, Sequence

from .bare_calls import fast_calls_enabled, fmi_function
from .errors import OrchestrationError, SystemDefinitionError
from .fmi import FmuInstance, status_error
from .algorithms import ALGORITHMS, CTYPES, MAX_PLANS, Algorithm, GaussSeidel, Jacobi
from .graph import ExchangeGraph, ObserverView
from .roles import ACTIONS, Manipulator, Observer, TimeEvent, TimeEvents
from .system import System, check_system, describe_fmu

__all__ = ["ACTIONS", "ALGORITHMS", "MAX_PLANS", "MAX_TICKS", "Algorithm", "Execution", "GaussSeidel", "Jacobi",
           "Manipulator", "Observer", "TimeEvent", "TimeEvents", "exchanged_outputs"]
"""The master's names: the execution here, the algorithms (:mod:`orchestration.algorithms`) and the
roles beside them (:mod:`orchestration.roles`)."""


def exchanged_outputs(system: System, describe: Callable[[str], dict] = describe_fmu) -> list[str]:
    """Every output the master reads (Real, Integer, Enumeration, Boolean), as
    ``component.variable`` in component order: the signals a run can record."""
    out = []
    for c in system.components:
        for name, v in describe(c.fmu).items():
            if v.causality == "output" and v.type in CTYPES:
                out.append(f"{c.name}.{name}")
    return out


MAX_TICKS = 100_000_000
"""The most base steps a run may take (about three hours of this machine at 100 us a tick):
a longer run is refused before it starts (``max_ticks`` overrides)."""


class Execution:
    """Runs a :class:`~orchestration.system.System` from start to stop, once.

    The execution owns time (an integer tick count) and the instances; its
    ``algorithm`` (:class:`Algorithm`) steps them and exchanges values; its observers
    (:class:`Observer`) only read, through an :class:`~orchestration.graph.ObserverView`;
    its manipulators (:class:`Manipulator`, e.g. :class:`TimeEvents` from ``events``)
    only write, through its :class:`~orchestration.graph.ExchangeGraph` (``graph``:
    ``override``, ``bias``, ``reset``), which also answers the algorithms' wiring queries. :meth:`run` frees every instance on every path
    (success, FMU failure, non-finite value, Ctrl-C).

    ``instantiate(component)`` and ``describe(fmu)`` make the instances and read their
    variables: an :class:`~orchestration.fmi.FmuInstance` and the FMU's model
    description by default, a mock in tests of an algorithm. ``fast_calls``: bare C
    calls in the tick loop (True) or fmpy's wrappers (False); ``None`` follows
    ``$PMEXO_FAST_PATHS`` (orchestration/bare_calls.py, docs/cosimulation.md).
    """

    def __init__(self, system: System, algorithm: str | Algorithm = "gauss-seidel",
                 observers: Sequence[Observer] = (), events: Sequence[TimeEvent] = (),
                 manipulators: Sequence[Manipulator] = (),
                 instantiate: Callable | None = None, describe: Callable[[str], dict] = describe_fmu,
                 max_ticks: int = MAX_TICKS, fast_calls: bool | None = None):
        self.system = system
        self.fast_calls = fast_calls_enabled() if fast_calls is None else bool(fast_calls)
        """Whether the tick loop makes bare C calls (orchestration/bare_calls.py) or calls fmpy's wrappers."""
        self.warnings = self.check(system, algorithm, describe, max_ticks)
        ex = system.experiment
        self.base_step = ex.base_step
        self.start_time = ex.start
        self.n_ticks = int(round((ex.stop - ex.start) / ex.base_step))
        self.decimation = {c.name: int(round(c.step / ex.base_step)) for c in system.components}
        self.period = math.lcm(*self.decimation.values()) if self.decimation else 1
        self.infos = {c.name: describe(c.fmu) for c in system.components}
        self.index = {name: i for i, name in enumerate(exchanged_outputs(system, describe))}
        self.values: list[float] = [0.0] * len(self.index)
        self.graph = ExchangeGraph(system, self.infos, self.index, self._start_value)
        """What drives each input: the algorithms' wiring queries, the manipulators' writes."""
        self._ran = False
        self.manipulators = list(manipulators) + ([TimeEvents(events)] if events else [])
        for m in self.manipulators:
            m.start(self.graph)
        self._next_manip = min((m.next_time() for m in self.manipulators), default=math.inf)
        self.observers = list(observers)
        self.algorithm = ALGORITHMS[algorithm]() if isinstance(algorithm, str) else algorithm
        self._instantiate_one = instantiate or (lambda c: FmuInstance(c.fmu, c.name))
        self.instances: dict = {}
        self.tick = 0
        self.time = ex.start
        self.wall_time = 0.0

    @staticmethod
    def check(system: System, algorithm: str | Algorithm = "gauss-seidel", describe=describe_fmu,
              max_ticks: int = MAX_TICKS) -> list[str]:
        """Everything that can be known before a run: the system (:func:`check_system`),
        the algorithm, and the work bounded (:data:`MAX_TICKS`, :data:`MAX_PLANS`).
        Returns the system's warnings; raises on the first problem."""
        if isinstance(algorithm, str) and algorithm not in ALGORITHMS:
            raise OrchestrationError(f"unknown algorithm {algorithm!r}; choose one of {sorted(ALGORITHMS)}")
        warnings = check_system(system, describe)
        ex = system.experiment
        ticks = (ex.stop - ex.start) / ex.base_step
        if not ticks <= max_ticks:
            raise SystemDefinitionError([
                f"experiment: {ex.stop - ex.start:g} s at a base step of {ex.base_step:g} s is {ticks:.3g} ticks, "
                f"more than the limit of {max_ticks:.3g}: shorten the run or lengthen the steps"])
        period = 1
        for c in system.components:
            period = math.lcm(period, int(round(c.step / ex.base_step)))
            if period > MAX_PLANS:
                raise SystemDefinitionError([
                    f"the component steps repeat their pattern only every {period} or more base steps "
                    f"(their least common multiple), more than {MAX_PLANS} plans: choose steps that are "
                    f"multiples of each other"])
        return warnings

    # -- manipulators ------------------------------------------------------------------------------
    def manipulate(self, t: float) -> bool:
        """Let every manipulator due at ``t`` act; True if any input changed."""
        if t < self._next_manip - 1e-12:
            return False
        self.graph.changed = False
        for m in self.manipulators:
            while m.next_time() <= t + 1e-12:
                before = m.next_time()
                m.act(t, self.graph)
                if m.next_time() <= before:
                    raise OrchestrationError(f"manipulator {type(m).__name__} did not advance past t = {t:g} s")
        self._next_manip = min((m.next_time() for m in self.manipulators), default=math.inf)
        return self.graph.changed

    def _start_value(self, comp: str, var: str) -> float:
        v = self.instances[comp].variables[var]
        if v.start is None:
            return 0.0
        if v.type == "Boolean":
            return 1.0 if str(v.start).strip().lower() in ("true", "1") else 0.0
        return float(v.start)

    def observed(self) -> list[tuple[int, set[int] | None]]:
        """(every, buffer indices of the signals it reads, or None for every output) of each observer."""
        out = []
        for ob in self.observers:
            signals = getattr(ob, "signals", None)
            out.append((max(1, int(ob.every)),
                        None if signals is None else {self.index[s] for s in signals if s in self.index}))
        return out

    def step_calls(self, due: set[str]) -> list[tuple[str, object, object, float]]:
        calls = []
        for c in self.system.components:
            if c.name in due:
                inst = self.instances[c.name]
                fn, handle, bare = fmi_function(inst, "fmi2DoStep", self.fast_calls)
                h = float(self.decimation[c.name] * self.base_step)
                if not bare:  # the loop passes the time as a c_double, which fmpy's wrappers need as a float
                    fn = (lambda f: lambda c, t, h, d: f(c, t.value, h, d))(fn)
                calls.append((c.name, fn, handle, ctypes.c_double(h) if bare else h))
        return calls

    def raise_fmu_error(self, comp: str, function: str, t: float, exc: BaseException):
        inst = self.instances.get(comp)
        if inst is not None and getattr(exc, "status", None) in (3, 4):
            inst.mark_failed(exc.status)  # no fmi2Terminate after it, and after fmi2Fatal no call at all
        raise status_error(comp, function, t, exc, inst.log if inst else []) from None

    # -- life cycle ------------------------------------------------------------------------------
    def _instantiate(self) -> None:
        for c in self.system.components:
            inst = self._instantiate_one(c)
            self.instances[c.name] = inst
            if c.parameters:
                inst.set(c.parameters, time=self.start_time)
            inst.setup(self.start_time, self.start_time + self.n_ticks * self.base_step)

    def free(self) -> None:
        for name, inst in self.instances.items():
            # what the FMU warned of (fmi2Warning: a step that does not divide its sampling period, an
            # input saturated), said with the run's warnings rather than left in its log
            for r in getattr(inst, "log", ()):  # a mock instance has no log
                if r.status == "warning" and r.category != "host":
                    text = r.message if f"'{name}'" in r.message else f"{name}: {r.message}"
                    if text not in self.warnings:
                        self.warnings.append(text)
            inst.free()
            for r in getattr(inst, "log", ())[-5:]:
                if getattr(r, "category", "") == "host":  # what failed while freeing, said
                    self.warnings.append(f"{name}: {r.message}")

    def run(self, progress: Callable[[float], None] | None = None) -> None:
        """Initialize, run every tick to the stop time, terminate; free on every path."""
        if self._ran:
            raise OrchestrationError("an Execution runs once; make a new one to run the system again")
        self._ran = True
        t0 = _time.perf_counter()
        try:
            self._instantiate()
            alg = self.algorithm
            alg.setup(self)
            self.manipulate(self.start_time)
            alg.compile()
            for c in self.system.components:
                self.instances[c.name].enter_initialization(self.start_time)
            alg.initialize(self.start_time)
            for c in self.system.components:
                self.instances[c.name].exit_initialization(self.start_time)
            view = ObserverView(self)
            for ob in self.observers:
                ob.start(view)
            obs = [(ob, max(1, ob.every)) for ob in self.observers]
            values = view.values  # read only
            h, start, n = self.base_step, self.start_time, self.n_ticks
            progress_every = max(1, min(n // 200, 1000))  # also how often a stop request is seen
            for k in range(n + 1):
                t = start + k * h
                self.tick, self.time = k, t
                if self.manipulate(t):
                    alg.compile()
                alg.resolve(k, t)
                for ob, every in obs:
                    if k % every == 0:
                        ob.observe(k, t, values)
                if k == n:
                    break
                alg.step(k, t)
                if progress is not None and k % progress_every == 0:
                    progress(t)
            if progress is not None:
                progress(start + n * h)
        finally:
            self.wall_time = _time.perf_counter() - t0
            for ob in self.observers:
                try:
                    ob.stop()
                except Exception as exc:  # the run's own outcome stands; the observer's failure is kept
                    self.warnings.append(f"observer {type(ob).__name__} failed to stop: {exc!r}")
            self.free()
