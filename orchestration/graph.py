"""The exchange graph of an execution, and the read-only view its observers get.

:class:`ExchangeGraph` knows what drives each input of the system: a connection (with
its factor and offset), a manipulator's write (:meth:`~ExchangeGraph.override`,
:meth:`~ExchangeGraph.bias`, :meth:`~ExchangeGraph.reset`) or the input's start value.
It answers the algorithms' wiring queries (:meth:`~ExchangeGraph.input_source`,
:meth:`~ExchangeGraph.dependency_order`, ...) and takes the manipulators' writes, and
nothing else: time and the instances are the :class:`~orchestration.master.Execution`'s.

:class:`ObserverView` is what an observer sees of an execution: the buffer index of each
output, the values as a :class:`ValuesView` (read, never written), and the time.
"""

from __future__ import annotations

from collections.abc import Sequence
from types import MappingProxyType
from typing import Callable

from .errors import OrchestrationError
from .system import System, inputs_of, outputs_of, variable_graph

EXCHANGED_TYPES = frozenset(("Real", "Integer", "Enumeration", "Boolean"))
"""The variable types the master exchanges (a String is set once, as a parameter)."""
_CTYPE = EXCHANGED_TYPES  # the wiring queries below test membership only


class ExchangeGraph:
    """What drives each input of a system; the algorithms' wiring queries and the
    manipulators' writes (libcosim's manipulator role writes here, and only here).

    ``infos`` are the components' variables (``describe(fmu)``), ``index`` the buffer
    index of each exchanged output, ``start_value(component, variable)`` the start value
    of an input that nothing drives."""

    def __init__(self, system: System, infos: dict, index: dict[str, int],
                 start_value: Callable[[str, str], float]):
        self.system, self.infos, self.index = system, infos, index
        self._start = start_value
        self._driver = {(conn.dst): conn for conn in system.connections}
        self._manip: dict[tuple[str, str], tuple[str, float]] = {}
        self.ever_manipulated: set[tuple[str, str]] = set()
        """Every input a manipulator has written, reset or not."""
        self.changed = False
        """Whether a write changed what drives an input since the execution last cleared it."""

    # -- the manipulators' writes ----------------------------------------------------------------
    def check_input(self, target: str, who: str = "a manipulator") -> tuple[str, str]:
        """``(component, variable)`` of an input of the system, or an error naming ``who``."""
        comp, _, var = target.partition(".")
        v = self.infos.get(comp, {}).get(var)
        if v is None or v.causality != "input":
            raise OrchestrationError(f"{who}: {target} is not an input of the system")
        return comp, var

    def override(self, target: str, value: float) -> None:
        """From now on the input takes ``value`` instead of what drives it."""
        self._write(target, ("override", float(value)))

    def bias(self, target: str, value: float) -> None:
        """From now on ``value`` is added to what drives the input."""
        self._write(target, ("bias", float(value)))

    def reset(self, target: str) -> None:
        """The input is driven by its connection (or start value) again."""
        self._write(target, None)

    def _write(self, target: str, action) -> None:
        key = self.check_input(target)
        self.ever_manipulated.add(key)
        if action is None:
            self._manip.pop(key, None)
        else:
            self._manip[key] = action
        self.changed = True


    # -- wiring queries used by the algorithms ---------------------------------------------------
    def input_source(self, comp: str, var: str) -> tuple[int | None, float, float]:
        """(buffer index of the source or None, factor, offset) of an input, manipulators applied."""
        conn = self._driver.get((comp, var))
        manip = self._manip.get((comp, var))
        if manip and manip[0] == "override":
            return None, 1.0, manip[1]
        bias = manip[1] if manip and manip[0] == "bias" else 0.0
        if conn is None:
            start = self.system.component(comp).parameters.get(var)
            start = self._start(comp, var) if start is None else float(start)
            return None, 1.0, start + bias
        return self.index[conn.source], conn.factor, conn.offset + bias

    def source_component(self, comp: str, var: str) -> str | None:
        """The component driving an input through a connection, or None."""
        conn = self._driver.get((comp, var))
        return conn.src[0] if conn else None

    def consumers(self) -> dict[int, list[str]]:
        """Buffer index of an output -> the components whose inputs it drives (manipulators applied)."""
        out: dict[int, list[str]] = {}
        for c in self.system.components:
            info = self.infos[c.name]
            for v in inputs_of(info):
                if info[v].type in _CTYPE:
                    src = self.input_source(c.name, v)[0]
                    if src is not None:
                        out.setdefault(src, []).append(c.name)
        return out

    def connected_outputs(self, comp: str) -> list[str]:
        """Outputs of a component that the master reads (every Real/Integer/Boolean output)."""
        return [v for v in outputs_of(self.infos[comp]) if f"{comp}.{v}" in self.index]

    def dependency_order(self) -> list[tuple[str, str, str]]:
        """Every input (to set) and output (to read) as (component, kind, variable),
        topologically sorted by the variable graph; ties keep one component together."""
        graph = variable_graph(self.system, self.infos)
        nodes = []
        for c in self.system.components:
            info = self.infos[c.name]
            nodes += [f"{c.name}.{v}" for v in inputs_of(info) if info[v].type in _CTYPE]
            nodes += [f"{c.name}.{v}" for v in outputs_of(info) if f"{c.name}.{v}" in self.index]
        indeg = {n: 0 for n in nodes}
        for src, dsts in graph.items():
            for d in dsts:
                if d in indeg and src in indeg:
                    indeg[d] += 1
        pos = {n: i for i, n in enumerate(nodes)}
        ready = sorted((n for n in nodes if indeg[n] == 0), key=pos.get)
        out = []
        last_comp, last_kind = None, None
        kind_of = {}
        for c in self.system.components:
            for name, v in self.infos[c.name].items():
                kind_of[f"{c.name}.{name}"] = "set" if v.causality == "input" else "get"
        while ready:
            # prefer a node of the same component and kind as the previous one (batching)
            pick = next((n for n in ready if n.split(".", 1)[0] == last_comp and kind_of[n] == last_kind),
                        next((n for n in ready if n.split(".", 1)[0] == last_comp), ready[0]))
            ready.remove(pick)
            comp, var = pick.split(".", 1)
            out.append((comp, kind_of[pick], var))
            last_comp, last_kind = comp, kind_of[pick]
            for d in graph.get(pick, ()):
                if d in indeg:
                    indeg[d] -= 1
                    if indeg[d] == 0:
                        ready.append(d)
            ready.sort(key=pos.get)
        return out



class ValuesView(Sequence):
    """The exchanged values of the instant, read only (an observer cannot write them)."""

    __slots__ = ("_values",)

    def __init__(self, values: list[float]):
        self._values = values

    def __getitem__(self, i):
        return self._values[i]  # a slice is a copy

    def __len__(self) -> int:
        return len(self._values)

    def __iter__(self):
        return iter(self._values)


class ObserverView:
    """What an observer sees of an execution (libcosim's observer role): the system, the
    buffer index of each output, the values and the time, all read only."""

    __slots__ = ("_ex", "_index", "_values")

    def __init__(self, execution):
        object.__setattr__(self, "_ex", execution)
        object.__setattr__(self, "_index", MappingProxyType(execution.index))
        object.__setattr__(self, "_values", ValuesView(execution.values))

    def __setattr__(self, name, value):
        raise AttributeError(f"an observer reads the execution; it cannot set {name!r}")

    @property
    def index(self):
        """Output (``component.variable``) -> its position in :attr:`values`."""
        return self._index

    @property
    def values(self) -> ValuesView:
        return self._values

    @property
    def system(self) -> System:
        return self._ex.system

    @property
    def base_step(self) -> float:
        return self._ex.base_step

    @property
    def start_time(self) -> float:
        return self._ex.start_time

    @property
    def n_ticks(self) -> int:
        return self._ex.n_ticks

    @property
    def tick(self) -> int:
        return self._ex.tick

    @property
    def time(self) -> float:
        return self._ex.time
