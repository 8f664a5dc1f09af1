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
import operator
import time as _time
from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

from .bare_calls import fast_calls_enabled, fmi_function
from .errors import OrchestrationError, SimulationError, SystemDefinitionError
from .fmi import FMICallException, FmuInstance, status_error
from .graph import ExchangeGraph, ObserverView, ValuesView
from .system import (
    System, check_system, describe_fmu, inputs_of, output_dependencies, outputs_of,
)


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


# -- algorithms ----------------------------------------------------------------------------

_CTYPE = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Enumeration": ctypes.c_int, "Boolean": ctypes.c_int}


class _Op:
    """One batched FMI call of a plan."""

    __slots__ = ("kind", "comp", "fn", "fname", "handle", "vr", "n", "count", "buf", "idx", "src", "scale", "shift",
                 "names", "simple", "real", "gather", "span")


class Algorithm:
    """Steps the components of an :class:`Execution` and exchanges their values.

    Contract for implementers (the execution calls these, in this order):

    1. ``setup(execution)`` once the instances exist (before initialization mode).
    2. ``compile()`` builds the per-tick plans from the wiring queries of the
       execution's graph (``ex.graph``: :meth:`~orchestration.graph.ExchangeGraph.dependency_order`,
       :meth:`~orchestration.graph.ExchangeGraph.input_source`, ...) and its step calls
       (:meth:`Execution.step_calls`). It is called again whenever a manipulator
       has changed what drives an input.
    3. ``initialize(t0)`` exchanges values inside initialization mode, so that every
       input has its first value before the first step.
    4. At every tick ``k`` (``t = start + k * base_step``): ``resolve(k, t)`` makes
       the values of instant ``t`` current in ``execution.values`` (observers then
       read them); unless ``t`` is the stop time, ``step(k, t)`` advances the
       components due at ``k`` from ``t`` by their own step.
    5. An algorithm that transfers values after the step (for the next instant) asks
       the execution to apply the manipulators of that instant first
       (:meth:`Execution.manipulate`) and recompiles if they changed anything.
    6. A failed FMI call goes through :meth:`Execution.raise_fmu_error`; a value that
       is not finite raises :class:`~orchestration.errors.SimulationError` naming it.
    """

    def __init__(self):
        self.ex: Execution | None = None

    def setup(self, ex: "Execution") -> None:
        self.ex = ex

    def compile(self) -> None:
        raise NotImplementedError

    def resolve(self, tick: int, t: float) -> None:
        raise NotImplementedError

    def step(self, tick: int, t: float) -> None:
        raise NotImplementedError

    # compile -----------------------------------------------------------------------
    def _op(self, kind: str, comp: str, names: list[str]) -> _Op:
        """One batched call: fmi2Set<Type> or fmi2Get<Type> on one component's variables of one type."""
        ex = self.ex
        inst = ex.instances[comp]
        typ = ex.infos[comp][names[0]].type
        verb = "Set" if kind == "set" else "Get"
        op = _Op()
        op.kind, op.comp, op.names, op.n = kind, comp, names, len(names)
        op.fname, op.real = f"fmi2{verb}{typ}", typ == "Real"
        op.fn, op.handle, bare = fmi_function(inst, f"fmi2{verb}{'Integer' if typ == 'Enumeration' else typ}",
                                             ex.fast_calls)
        op.count = ctypes.c_size_t(len(names)) if bare else len(names)
        op.vr = (ctypes.c_uint * len(names))(*inst.vrs(names))
        op.buf = (_CTYPE[typ] * len(names))()
        op.gather = op.span = None
        if kind == "get":
            op.idx = [ex.index[f"{comp}.{n}"] for n in names]
            if op.idx == list(range(op.idx[0], op.idx[0] + op.n)):
                op.span = (op.idx[0], op.idx[0] + op.n)  # consecutive in the value buffer: one slice
            return op
        op.src, op.scale, op.shift = [], [], []
        for name in names:
            src, factor, offset = ex.graph.input_source(comp, name)
            op.src.append(src)
            op.scale.append(factor)
            op.shift.append(offset)
        op.simple = op.real and all(s is not None for s in op.src) and all(f == 1.0 for f in op.scale) and \
            all(o == 0.0 for o in op.shift)
        if op.simple and op.n > 1:
            op.gather = operator.itemgetter(*op.src)
        return op

    def _batched(self, sequence: list[tuple[str, str, str]]) -> list[_Op]:
        """Group consecutive (kind, component, variable) of one type into single calls."""
        ops, run = [], []

        def flush():
            if run:
                kind, comp = run[0][0], run[0][1]
                names = [r[2] for r in run]
                ops.append(self._op(kind, comp, names))
                run.clear()

        for item in sequence:
            kind, comp, var = item
            typ = self.ex.infos[comp][var].type
            if run and (run[0][0] != kind or run[0][1] != comp or self.ex.infos[comp][run[0][2]].type != typ):
                flush()
            run.append(item)
        flush()
        return ops

    def compile_init(self) -> None:
        """Initialization: every input set and every output read once, in dependency order."""
        self.init_plan = self._batched([(kind, comp, var) for comp, kind, var in self.ex.graph.dependency_order()])

    def initialize(self, t: float) -> None:
        # Twice, so that an output an FMU derives from its inputs without declaring it
        # (a sensor value before the first step) settles, as libcosim's iterations do.
        self._run_ops(self.init_plan, t)
        self._run_ops(self.init_plan, t)

    # run -------------------------------------------------------------------------------
    def _run_ops(self, ops: Iterable[_Op], t: float) -> None:
        values = self.ex.values
        try:
            for op in ops:
                if op.kind == "set":
                    b = op.buf
                    if op.gather is not None:  # Real values straight from their sources, in one slice
                        b[:] = op.gather(values)
                    elif op.simple:
                        b[0] = values[op.src[0]]
                    else:
                        for i in range(op.n):
                            s = op.src[i]
                            v = values[s] * op.scale[i] + op.shift[i] if s is not None else op.shift[i]
                            b[i] = v if op.real else int(round(v))
                    status = op.fn(op.handle, op.vr, op.count, b)
                    if status is not None and status > 1:
                        raise FMICallException(function=op.fname, status=status)
                else:
                    b = op.buf
                    status = op.fn(op.handle, op.vr, op.count, b)
                    if status is not None and status > 1:
                        raise FMICallException(function=op.fname, status=status)
                    got = b[:]
                    total = sum(got)
                    if total - total != 0.0:  # a nan or an inf among them (or a sum that overflowed)
                        for i, v in enumerate(got):
                            if v - v != 0.0:
                                raise SimulationError(op.comp, op.names[i], t, float(v), "output is not finite")
                    if op.span is not None:
                        values[op.span[0]:op.span[1]] = got
                    else:
                        for j, v in zip(op.idx, got):
                            values[j] = v
        except SimulationError:
            raise
        except Exception as exc:
            self.ex.raise_fmu_error(op.comp, op.fname, t, exc)

    def _step(self, due: Sequence[tuple[str, object, object, float]], t: float) -> None:
        comp = None
        try:
            now = ctypes.c_double(t)  # the bare C functions take C values
            for comp, fn, handle, h in due:
                status = fn(handle, now, h, 1)
                if status is not None and status > 1:
                    raise FMICallException(function="fmi2DoStep", status=status)
        except Exception as exc:
            self.ex.raise_fmu_error(comp, "fmi2DoStep", t, exc)


class GaussSeidel(Algorithm):
    """Resolve each instant in dependency order, then step the due components.

    A plan per pattern of due components and observed ticks (the least common multiple of
    the component decimations and the observers' ``every``, when that stays within
    :data:`MAX_PLANS`; otherwise observed outputs are read at every due tick). In each plan
    an output is read only if its value is used before its component's next read: by the
    input of a component due in that window, or by an observer observing in it. Reads and
    writes are gathered into as few calls as the dependencies allow: an output is read as
    soon as the inputs it depends on are set; the inputs of a component are set together,
    all those whose sources are read by then, when one of its outputs needs them, and the
    rest before the step.
    """

    def compile(self) -> None:
        ex = self.ex
        observed = ex.observed()
        period = math.lcm(ex.period, *(every for every, _ in observed))
        if period > MAX_PLANS:
            period = ex.period
        observed = [(every if period % every == 0 else 1, idx) for every, idx in observed]
        consumers = ex.graph.consumers()
        self._ops: dict = {}
        self.period = period
        self.plans = []
        for r in range(period):
            due = [c.name for c in ex.system.components if r % ex.decimation[c.name] == 0]
            needed = set()
            for comp in due:
                n = ex.decimation[comp]

                def used(every: int) -> bool:  # a multiple of ``every`` in [r, r + n)
                    return -(-r // every) * every < r + n

                for var in outputs_of(ex.infos[comp]):
                    i = ex.index.get(f"{comp}.{var}")
                    if i is None:
                        continue
                    if any(used(ex.decimation[d]) for d in consumers.get(i, ())) or \
                            any(used(every) for every, idx in observed if idx is None or i in idx):
                        needed.add((comp, var))
            self.plans.append((self._batched(self.schedule(due, needed)), ex.step_calls(set(due))))
        self.compile_init()

    def _op(self, kind: str, comp: str, names: list[str]) -> _Op:
        key = (kind, comp, tuple(names))  # plans share their calls (and buffers): one runs at a time
        op = self._ops.get(key)
        if op is None:
            op = self._ops[key] = super()._op(kind, comp, names)
        return op

    def schedule(self, due: Sequence[str], needed: set[tuple[str, str]]) -> list[tuple[str, str, str]]:
        """The (kind, component, variable) of one tick: every input of the ``due``
        components set and the ``needed`` outputs read, each input after the output that
        drives it and each output after the inputs it depends on, in few calls."""
        ex = self.ex
        sets = [(c, v) for c in due for v in inputs_of(ex.infos[c]) if ex.infos[c][v].type in _CTYPE]
        gets = [(c, v) for c in due for v in outputs_of(ex.infos[c]) if (c, v) in needed]
        read_at = {ex.index[f"{c}.{v}"]: (c, v) for c, v in gets}
        source = {s: read_at.get(ex.graph.input_source(*s)[0]) for s in sets}
        is_set = set(sets)
        needs = {g: [(g[0], i) for i in output_dependencies(ex.infos[g[0]], g[1]) if (g[0], i) in is_set]
                 for g in gets}
        done: set = set()
        out: list[tuple[str, str, str]] = []
        pending_sets, pending_gets = list(sets), list(gets)

        def settable(s):
            return source[s] is None or source[s] in done

        def emit(kind, items):
            for c, v in items:
                out.append((kind, c, v))
                done.add((c, v))

        while pending_gets:
            ready = [g for g in pending_gets if all(x in done for x in needs[g])]
            if ready:
                for comp in due:
                    emit("get", [g for g in ready if g[0] == comp])
                pending_gets = [g for g in pending_gets if g not in done]
                continue
            for g in pending_gets:
                if all(x in done or settable(x) for x in needs[g]):
                    batch = [s for s in pending_sets if s[0] == g[0] and settable(s)]
                    emit("set", batch)
                    pending_sets = [s for s in pending_sets if s not in done]
                    break
            else:  # check_system refuses algebraic loops, so this cannot happen
                raise OrchestrationError(f"no order resolves the outputs {pending_gets}: a cycle of direct feedthrough")
        for comp in due:
            emit("set", [s for s in pending_sets if s[0] == comp])
        return out

    def resolve(self, tick: int, t: float) -> None:
        self._run_ops(self.plans[tick % self.period][0], t)

    def step(self, tick: int, t: float) -> None:
        self._step(self.plans[tick % self.period][1], t)


class Jacobi(Algorithm):
    """libcosim's fixed-step algorithm, one for one (reading only the outputs that a
    connection or an observer uses).

    At tick k the due components step, each from its inputs as last transferred.
    At counter k + 1 the components whose step has just ended publish their
    outputs, and every connection whose ``lcm(source, target)`` decimation divides
    k + 1 transfers its value to the target's input. Initialization propagates
    values through the whole graph, as libcosim's initial iterations do.
    """

    def compile(self) -> None:
        ex = self.ex
        comps = [c.name for c in ex.system.components]
        n = ex.decimation
        observed = ex.observed()
        used = set(range(len(ex.index))) if any(idx is None for _, idx in observed) else \
            set(ex.graph.consumers()).union(*(idx for _, idx in observed))
        self.plans = []
        for r in range(ex.period):
            due = {c for c in comps if r % n[c] == 0}
            ending = [c for c in comps if (r + 1) % n[c] == 0]
            gets = [("get", c, v) for c in ending for v in ex.graph.connected_outputs(c) if ex.index[f"{c}.{v}"] in used]
            sets = []
            for d in comps:
                for v in inputs_of(ex.infos[d]):
                    if ex.infos[d][v].type not in _CTYPE:
                        continue
                    src = ex.graph.source_component(d, v)
                    if src is None:
                        if (d, v) in ex.graph.ever_manipulated and (r + 1) % n[d] == 0:
                            sets.append(("set", d, v))
                    elif (r + 1) % math.lcm(n[src], n[d]) == 0:
                        sets.append(("set", d, v))
            self.plans.append((ex.step_calls(due), self._batched(gets), self._batched(sets)))
        self.compile_init()

    def resolve(self, tick: int, t: float) -> None:
        pass  # values were transferred after the previous step

    def step(self, tick: int, t: float) -> None:
        ex = self.ex
        steps, gets, _ = self.plans[tick % ex.period]
        self._step(steps, t)
        t_end = t + ex.base_step
        self._run_ops(gets, t_end)
        # Manipulators of the next instant act on the inputs transferred now, so that
        # an event at t reaches the components stepping from t (contract item 5).
        if ex.manipulate(t_end):
            self.compile()
        self._run_ops(self.plans[tick % ex.period][2], t_end)


ALGORITHMS: dict[str, type[Algorithm]] = {"gauss-seidel": GaussSeidel, "jacobi": Jacobi}
"""The algorithms by name."""


# -- execution --------------------------------------------------------------------------------

def exchanged_outputs(system: System, describe: Callable[[str], dict] = describe_fmu) -> list[str]:
    """Every output the master reads (Real, Integer, Enumeration, Boolean), as
    ``component.variable`` in component order: the signals a run can record."""
    out = []
    for c in system.components:
        for name, v in describe(c.fmu).items():
            if v.causality == "output" and v.type in _CTYPE:
                out.append(f"{c.name}.{name}")
    return out


MAX_TICKS = 100_000_000
"""The most base steps a run may take (about three hours of this machine at 100 us a tick):
a longer run is refused before it starts (``max_ticks`` overrides)."""
MAX_PLANS = 100_000
"""The most distinct per-tick plans (the least common multiple of the component steps
over the base step): a system of more is refused before any plan is made."""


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
