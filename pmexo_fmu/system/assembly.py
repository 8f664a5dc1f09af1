"""The monolithic engine's plant, assembled from the loop's rows.

A row of the loop that is part of the plant (:class:`pmexo_fmu.system.loop.Stage` with ``dynamics``)
declares its model as python-control declares a nonlinear input/output system: named
``states`` (each also an output of the same name, its unit the FMU port's), named ``inputs``
and algebraic ``outputs``, and pure functions over tuples in those orders:

- ``output(x, u, p, d)``: the algebraic outputs at states ``x`` and inputs ``u``;
- ``derivative``: dx/dt, either the names of the row's signals (states or outputs) that are the
  states' derivatives, or a function ``derivative(x, u, y, p, d)`` given also the row's outputs ``y``;
- ``update(x, u, p, d)``: the discrete state committed after each integration step (the
  muscles' hysteresis modes), ``d`` starting at ``discrete(setup)``;
- ``guard(instance, x, p)``: on every state the integrator evaluates, before any output sees it;
- ``bounds(instance, x, u, p, t)``: at each sample, with the inputs that states drive.

:class:`AssembledPlant` wires the rows by the loop's connections, orders their outputs so that
each is computed after the outputs it reads (an algebraic loop is refused), lays the states out
as one vector (in the order of the recorded columns) and gives the ODE ``f(t, y)`` that the one
shared integrator (:func:`pmexo_fmu.components.shared.integrate.solve_rk4`) or scipy's ``solve_ivp``
advances. Inputs driven from outside the plant are the engine's: a source's output as a
function of time (a row's ``signal``), or a value held since the last sample (the controller's
command). No positional index of a state leaves this module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from orchestration.errors import SimulationError

from pmexo_fmu.errors import ModelDomainError, PmexoError


@dataclass(frozen=True)
class Dynamics:
    """A plant row's model for the monolithic engine (see the module docstring)."""

    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    params: Callable[[Any], Any]
    """Scenario setup -> the ``p`` its functions take."""
    output: Callable[..., tuple] | None = None
    states: tuple[str, ...] = ()
    start: Callable[[Any], tuple] | None = None
    """Scenario setup -> the states' values at the start, in the order of ``states``."""
    derivative: tuple[str, ...] | Callable[..., tuple] | None = None
    atol: tuple[float, ...] = ()
    """The absolute tolerance of each state for ``solve_ivp``, in its unit."""
    discrete: Callable[[Any], Any] | None = None
    update: Callable[..., Any] | None = None
    guard: Callable[..., None] | None = None
    bounds: Callable[..., None] | None = None


def _not_finite(column: str, t: float, value) -> None:
    comp, _, var = column.partition(".")
    raise SimulationError(comp, var, t, value, "input is not finite")


def _at(exc: ModelDomainError, t: float) -> None:
    raise SimulationError(exc.component, exc.variable, t, exc.value, exc.requirement) from exc


class _Row:
    """One row as the assembly uses it: its function and where its values live."""

    def __init__(self, stage, p, d):
        self.instance, self.dyn, self.p, self.d = stage.instance, stage.dynamics, p, d
        self.x = slice(0, 0)  # its states in the state vector
        self.u: tuple[int, ...] = ()  # its inputs' slots in the signal vector
        self.y: tuple[int, ...] = ()  # its outputs' slots
        self.xs: tuple[int, ...] = ()  # its states' slots
        self.args: tuple[str, ...] = ()  # its functions' arguments in the code written out for the plant


class AssembledPlant:
    """The plant of a loop of ``stages`` (those with ``dynamics``) in a scenario's ``setup``.

    ``wires``: the loop's connections (source, target); ``order``: the instance names whose
    states lead the state vector, in this order (the recorded columns' order).
    """

    def __init__(self, stages: Sequence[Any], wires: Sequence[tuple[str, str]], setup,
                 order: Sequence[str] = ()):
        signals = {s.instance: s.signal(setup) for s in stages if getattr(s, "signal", None) is not None}
        plant = [s for s in stages if s.dynamics is not None]
        rank = {name: i for i, name in enumerate(order)}
        self.rows = [_Row(s, s.dynamics.params(setup), s.dynamics.discrete(setup) if s.dynamics.discrete else None)
                     for s in plant]
        # the signal vector: every row's states and outputs, then the inputs from outside the plant
        slots: dict[str, int] = {}
        stateful = sorted((r for r in self.rows if r.dyn.states), key=lambda r: rank.get(r.instance, len(rank)))
        names: list[str] = []
        for r in stateful:
            r.x = slice(len(names), len(names) + len(r.dyn.states))
            names += [f"{r.instance}.{v}" for v in r.dyn.states]
        for r in self.rows:
            for v in r.dyn.states + r.dyn.outputs:
                col = f"{r.instance}.{v}"
                if col in slots:
                    raise PmexoError(f"plant row {r.instance!r} declares {v!r} twice (as a state and an output)")
                slots[col] = len(slots)
        self.state_names = tuple(names)
        self._state_slots = tuple(slots[n] for n in names)
        drivers = {dst: src for src, dst in wires}
        self.external: list[str] = []  # columns of the inputs the engine gives
        for r in self.rows:
            u = []
            for port in r.dyn.inputs:
                src = drivers.get(f"{r.instance}.{port}")
                if src is None:
                    raise PmexoError(f"input {r.instance}.{port} of the plant is not connected in the loop")
                if src not in slots:
                    slots[src] = len(slots)
                    self.external.append(src)
                u.append(slots[src])
            r.u = tuple(u)
            r.y = tuple(slots[f"{r.instance}.{v}"] for v in r.dyn.outputs)
            r.xs = tuple(slots[f"{r.instance}.{v}"] for v in r.dyn.states)
        self.slots = slots
        self._external_slots = tuple(slots[c] for c in self.external)
        # each external input: a source's signal at any instant, or held from the last sample
        self._timed = {c: signals[c.partition(".")[0]] for c in self.external if c.partition(".")[0] in signals}
        self.held_columns = tuple(c for c in self.external if c not in self._timed)
        self._held = [0.0] * len(self.held_columns)
        self._order = self._evaluation_order()
        self._stateful = sorted((r for r in self.rows if r.dyn.derivative is not None), key=lambda r: r.x.start)
        if [v for r in self._stateful for v in range(r.x.start, r.x.stop)] != list(range(len(names))):
            raise PmexoError("every plant row with states needs a derivative")
        for r in self._stateful:
            d = r.dyn.derivative
            if not callable(d) and (len(d) != len(r.dyn.states) or
                                    any(v not in r.dyn.states + r.dyn.outputs for v in d)):
                raise PmexoError(f"plant row {r.instance!r}: its derivative {d!r} must name one of its states or "
                                 f"outputs for each of its states {r.dyn.states}")
        self._guarded = [r for r in self.rows if r.dyn.guard is not None]
        self._updated = [r for r in self.rows if r.dyn.update is not None]
        self._bounded = self._bounds_order()
        self.y0 = tuple(v for r in stateful for v in r.dyn.start(setup))
        self.atol = tuple(v for r in stateful for v in (r.dyn.atol or (1e-6,) * len(r.dyn.states)))
        self.columns = tuple(slots)
        self._compile()

    def _evaluation_order(self) -> list[_Row]:
        """The rows with outputs, each after the rows whose outputs it reads."""
        ready = set(self._state_slots) | set(self._external_slots)
        todo = [r for r in self.rows if r.dyn.outputs]
        order = []
        while todo:
            now = [r for r in todo if all(k in ready for k in r.u)]
            if not now:
                raise PmexoError("the plant's rows form an algebraic loop through "
                                 + ", ".join(sorted(r.instance for r in todo)))
            for r in now:
                order.append(r)
                ready.update(r.y)
                todo.remove(r)
        return order

    def _bounds_order(self) -> list[_Row]:
        """The rows with bounds, each after the rows whose states drive its inputs."""
        owner = {k: r for r in self.rows for k in r.xs}
        done: list[_Row] = []

        def visit(r, seen=()):
            if r in done or r in seen:
                return
            for k in r.u:
                if k in owner and owner[k] is not r:
                    visit(owner[k], seen + (r,))
            done.append(r)

        for r in self.rows:
            visit(r)
        return [r for r in done if r.dyn.bounds is not None]

    # -- evaluation: functions written out once for this plant ------------------------------------

    def _compile(self) -> None:
        """Write :meth:`derivative`, :meth:`commit` and :meth:`signals` out as straight-line code over
        the rows' functions (a loop over the rows costs as much again as the physics)."""
        ns: dict[str, Any] = {}
        lines = []
        for i, k in enumerate(self._state_slots):
            lines.append(f"s{k} = y[{i}]")
        ns["H"], ns["BAD"] = self._held, _not_finite
        for j, (col, k) in enumerate(zip(self.external, self._external_slots)):
            if col in self._timed:
                ns[f"T{j}"], ns[f"C{j}"] = self._timed[col], col
                lines.append(f"s{k} = T{j}(t)[{col.partition('.')[2]!r}]")
                lines.append(f"if s{k} - s{k} != 0.0:\n        BAD(C{j}, t, s{k})")
            else:
                lines.append(f"s{k} = H[{self.held_columns.index(col)}]")

        def tup(slots):
            return "(" + "".join(f"s{k}, " for k in slots) + ")"

        for i, r in enumerate(self.rows):
            ns[f"R{i}"], ns[f"P{i}"], ns[f"I{i}"] = r, r.p, r.instance
            r.args = (tup(r.xs), tup(r.u), f"P{i}", f"R{i}.d")
            ns[f"G{i}"], ns[f"O{i}"], ns[f"D{i}"], ns[f"U{i}"] = r.dyn.guard, r.dyn.output, r.dyn.derivative, \
                r.dyn.update
        ns["ModelDomainError"], ns["AT"] = ModelDomainError, _at
        for r in self._guarded:  # named at the instant of the state it refuses
            i = self.rows.index(r)
            lines.append(f"try:\n        G{i}(I{i}, {r.args[0]}, P{i})\n    except ModelDomainError as exc:\n"
                         f"        AT(exc, t)")

        def body(rows):
            out = list(lines)
            for r in self._order:
                if r in rows:
                    i = self.rows.index(r)
                    x, u, p, d = r.args
                    out.append(f"{tup(r.y)[1:-1]} = O{i}({x}, {u}, {p}, {d})")
            return "\n    ".join(out)

        producer = {k: r for r in self._order for k in r.y}

        def needed(slots):
            """The rows whose outputs ``slots`` read, transitively."""
            rows: set = set()
            todo = list(slots)
            while todo:
                r = producer.get(todo.pop())
                if r is not None and r not in rows:
                    rows.add(r)
                    todo += r.u
            return rows

        self._body, self._needed, self._ns = body, needed, ns

        def call(prefix, r):
            i = self.rows.index(r)
            x, u, p, d = r.args
            return f"{prefix}{i}({x}, {u}, {tup(r.y)}, {p}, {d})"

        def derivs_of(r):
            if callable(r.dyn.derivative):
                return "*" + call("D", r)
            return ", ".join(f"s{self.slots[f'{r.instance}.{v}']}" for v in r.dyn.derivative)

        derivs = ", ".join(derivs_of(r) for r in self._stateful)
        commits = "\n    ".join(f"R{self.rows.index(r)}.d = U{self.rows.index(r)}({', '.join(r.args)})"
                                   for r in self._updated) or "pass"
        every = "[" + ", ".join(f"s{k}" for k in range(len(self.slots))) + "]"
        every_row = set(self._order)
        src = (f"def derivative(t, y):\n    {body(every_row)}\n    return [{derivs}]\n\n"
               # the discrete update needs only the outputs its rows' inputs read
               f"def commit(t, y):\n    {body(needed(k for r in self._updated for k in r.u))}\n    {commits}\n\n"
               f"def signals(t, y):\n    {body(every_row)}\n    return {every}\n")
        exec(compile(src, f"<plant of {', '.join(r.instance for r in self.rows)}>", "exec"), ns)
        self.source = src
        self.derivative, self.commit, self.signals = ns["derivative"], ns["commit"], ns["signals"]
        self.derivative.__doc__ = "dy/dt at time ``t`` and states ``y`` (the state vector), under the held inputs."
        self.commit.__doc__ = "Commit the rows' discrete states at the end of an integration step, at ``t``, ``y``."

    def reader(self, columns: Sequence[str]):
        """A function ``(t, y) -> tuple`` of the plant signals ``columns`` under the held inputs,
        computing only the outputs they need."""
        unknown = [c for c in columns if c not in self.slots]
        if unknown:
            raise PmexoError(f"the plant has no signal {', '.join(unknown)}; it has {', '.join(self.slots)}")
        slots = [self.slots[c] for c in columns]
        ns = dict(self._ns)
        src = (f"def read(t, y):\n    {self._body(self._needed(slots))}\n    return ("
               + "".join(f"s{k}, " for k in slots) + ")\n")
        exec(compile(src, f"<plant signals {', '.join(columns)}>", "exec"), ns)
        return ns["read"]

    def hold(self, values: dict[str, float]) -> None:
        """Hold the inputs of :attr:`held_columns` at ``values`` (by column) until the next call."""
        self._held[:] = [values[c] for c in self.held_columns]

    def values(self, t: float, y) -> dict[str, float]:
        """Every plant signal at ``t``, ``y`` under the held inputs (``component.variable``: states,
        outputs and the external inputs)."""
        return dict(zip(self.columns, self.signals(t, y)))

    def check(self, y, t: float) -> None:
        """The states' bounds at a sample: each state finite, then each row's ``bounds`` with
        the inputs its states drive (a row after those whose states drive it)."""
        for name, value in zip(self.state_names, y):
            if not math.isfinite(value):
                comp, _, var = name.partition(".")
                raise ModelDomainError(var, value, "state is not finite", comp)
        v = [None] * len(self.slots)
        for k, value in zip(self._state_slots, y):
            v[k] = value
        for r in self._bounded:
            r.dyn.bounds(r.instance, y[r.x], tuple(v[k] for k in r.u), r.p, t)

    @property
    def discrete(self) -> dict[str, Any]:
        """The rows' discrete states by instance."""
        return {r.instance: r.d for r in self.rows if r.dyn.discrete is not None}
