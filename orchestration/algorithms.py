"""The algorithms that step an :class:`~orchestration.master.Execution`'s components and exchange
their values: :class:`GaussSeidel` (the default, in the order of the variables' direct
dependencies) and :class:`Jacobi` (libcosim's fixed-step algorithm); their contract is
:class:`Algorithm`'s docstring, and :mod:`orchestration.master`'s docstring says how each
exchanges between rates.
"""

from __future__ import annotations

import ctypes
import math
import operator
import sys
from typing import TYPE_CHECKING, Iterable, Sequence

from .bare_calls import fmi_function
from .errors import OrchestrationError, SimulationError
from .fmi import FMICallException
from .system import inputs_of, output_dependencies, outputs_of

if TYPE_CHECKING:
    from .master import Execution

MAX_PLANS = 100_000
"""The most distinct per-tick plans (the least common multiple of the component steps
over the base step): a system of more is refused before any plan is made."""


# -- algorithms ----------------------------------------------------------------------------

CTYPES = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Enumeration": ctypes.c_int, "Boolean": ctypes.c_int}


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
        op.buf = (CTYPES[typ] * len(names))()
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
        sets = [(c, v) for c in due for v in inputs_of(ex.infos[c]) if ex.infos[c][v].type in CTYPES]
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
                    if ex.infos[d][v].type not in CTYPES:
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


def call_in_progress(thread_id: int) -> str | None:
    """The FMI call the thread ``thread_id`` is inside, read from its frames (for a watchdog on
    another thread: nothing is recorded per call): ``"component: function at t = T s"``, or None
    when it is inside none of an algorithm's calls."""
    frame = sys._current_frames().get(thread_id)
    while frame is not None:
        code = frame.f_code
        if code.co_filename == __file__ and code.co_name in ("_run_ops", "_step"):
            local = frame.f_locals
            t = local.get("t")
            when = f" at t = {t:.6g} s" if isinstance(t, float) else ""
            if code.co_name == "_step":
                return f"{local.get('comp')}: fmi2DoStep{when}"
            op = local.get("op")
            if op is not None:
                return f"{op.comp}: {op.fname}{when}"
        frame = frame.f_back
    return None


ALGORITHMS: dict[str, type[Algorithm]] = {"gauss-seidel": GaussSeidel, "jacobi": Jacobi}
"""The algorithms by name."""


# -- execution --------------------------------------------------------------------------------
