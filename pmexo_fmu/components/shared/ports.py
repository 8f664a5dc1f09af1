"""Port registration of a pmexo slave: the declared ports made FMI variables, with checked setters.

A pmexo FMU declares its ports once (:attr:`PortRegistry.PORTS`: name, causality, unit,
range, meaning) and which outputs depend directly on which inputs
(:attr:`PortRegistry.DEPENDENCIES`); the build writes both into the model description.
:meth:`PortRegistry._register_ports` makes each one a pythonfmu variable whose setter
checks the value (an input outside its range, a parameter set after initialization: a
logged fault, never an exception) and whose getter computes stale outputs first, and
indexes the value references for the exchange (:mod:`.exchange`).

Standard library (and pythonfmu) only: this module travels inside every FMU.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from pythonfmu import Fmi2Causality, Fmi2Variability
from pythonfmu.enums import Fmi2Initial
from pythonfmu.variables import Boolean, Integer, Real, String


class Port(NamedTuple):
    """One FMI variable of a pmexo FMU."""

    name: str
    causality: str
    """``"input"``, ``"output"``, ``"parameter"`` or ``"local"``."""
    unit: str
    """Unit name as in the model description (``"1"`` for dimensionless); ``""`` for non-Real."""
    description: str
    start: object = None
    min: float | None = None
    max: float | None = None
    type: str = "Real"
    """``"Real"``, ``"Integer"``, ``"Boolean"`` or ``"String"``."""
    derivative: str | None = None
    """Name of the state this variable is the time derivative of."""


_CAUSALITY = {
    "input": Fmi2Causality.input,
    "output": Fmi2Causality.output,
    "parameter": Fmi2Causality.parameter,
    "local": Fmi2Causality.local,
}
_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}



def fmt_time(t: float) -> str:
    return f"{t:.6g}"



class PortRegistry:
    """The ports of a pmexo slave (mixed into :class:`~.base.PmexoSlave`, which provides
    the faults, ``_refresh`` and the FMI mode the setters consult)."""

    PORTS: tuple[Port, ...] = ()
    DEPENDENCIES: dict[str, tuple[str, ...]] = {}
    """Output -> the inputs it depends on directly (feedthrough). Outputs not listed
    depend on no input (they are functions of state and time)."""
    STATES: dict[str, str] = {}
    """State variable -> the parameter that gives its start value. Until the first
    step the states follow their start parameters; ``integrate_states`` advances them."""
    STEP_OUTPUTS: tuple[str, ...] | None = None
    """Outputs (and locals) that ``advance`` sets, so that once the FMU has stepped
    reading them needs no ``compute_outputs``; ``None``: the :attr:`STATES`."""

    def _register_ports(self) -> None:
        """Every port an attribute at its start value, a registered variable, and indexed."""
        for p in self.PORTS:  # a Real is a float from the start: fmi2GetReal returns the attributes as they are
            setattr(self, p.name, (0.0 if p.start is None else float(p.start)) if p.type == "Real"
                    else p.start)
        for p in self.PORTS:
            self._register(p)
        self._index_variables()

    def _index_variables(self) -> None:
        """The value reference -> attribute tables of the lean FMI path, made once."""
        held = set(self.STATES if self.STEP_OUTPUTS is None else self.STEP_OUTPUTS)
        self._real_names: dict[int, str] = {}
        """vr -> attribute of every Real variable."""
        self._real_inputs: dict[int, tuple] = {}
        """vr -> (attribute, lowest, highest, checked setter) of every Real input."""
        computed, computed_once = set(), set()
        for vr, var in self.vars.items():
            if not isinstance(var, Real):
                continue
            self._real_names[vr] = var.name
            p = self.port(var.name)
            if p.causality == "input":
                lo = -math.inf if p.min is None else float(p.min)
                hi = math.inf if p.max is None else float(p.max)
                self._real_inputs[vr] = (var.name, lo, hi, var.setter)
            elif p.causality in ("output", "local"):
                computed.add(vr)
                if var.name not in held:
                    computed_once.add(vr)
        self._refresh_vrs = frozenset(computed)
        """Reading one of these after an input changed computes the outputs (before the first step)."""
        self._refresh_vrs_stepped = frozenset(computed_once)
        """The same once the FMU has stepped: the outputs that advance does not set."""
        self._state_names = tuple(self.STATES)

    # -- registration -------------------------------------------------------------

    def _register(self, p: Port) -> None:
        kw = {"causality": _CAUSALITY[p.causality], "description": p.description}
        if p.causality == "parameter":
            kw["variability"] = Fmi2Variability.fixed
        elif p.type != "Real":
            kw["variability"] = Fmi2Variability.discrete
        else:
            kw["variability"] = Fmi2Variability.continuous
        if p.causality == "input":
            kw["setter"] = self._input_setter(p)
            kw["getter"] = (lambda name=p.name: getattr(self, name))
        elif p.causality in ("output", "local"):
            kw["getter"] = self._output_getter(p.name)
            kw["setter"] = None
            kw["initial"] = Fmi2Initial.calculated
        else:
            kw["setter"] = self._parameter_setter(p)
            kw["getter"] = (lambda name=p.name: getattr(self, name))
        var = _TYPES[p.type](p.name, **kw)
        self.register_variable(var, nested=False)

    def _input_setter(self, p: Port):
        def setter(value):
            try:
                value = float(value)
                if not math.isfinite(value):
                    self._fault(p.name, f"input {p.name} = {value!r} at t = {fmt_time(self.time)} s is not finite")
                    return
                lo, hi = p.min, p.max
                if (lo is not None and value < lo) or (hi is not None and value > hi):
                    bounds = f"[{lo if lo is not None else '-inf'}, {hi if hi is not None else 'inf'}] {p.unit}"
                    self._fault(p.name, f"input {p.name} = {value!r} at t = {fmt_time(self.time)} s is outside "
                                        f"the model's range {bounds}")
                    return
                self._faults.pop(p.name, None)
                setattr(self, p.name, value)
                self._dirty = True
            except Exception as exc:  # never let an exception reach pythonfmu
                self._fault(p.name, f"setting input {p.name} = {value!r} failed: {exc!r}")

        return setter

    def _parameter_setter(self, p: Port):
        def setter(value):
            try:
                if self._mode in ("stepping", "terminated"):
                    self._fault(p.name, f"parameter {p.name} is fixed: it can be set before initialization ends, "
                                        f"not at t = {fmt_time(self.time)} s (value {value!r} ignored)")
                    self._refuse_call()
                    return
                if p.type == "Real":
                    value = float(value)
                    lo, hi = p.min, p.max
                    if not math.isfinite(value) or (lo is not None and value < lo) or (hi is not None and value > hi):
                        bounds = f"[{lo if lo is not None else '-inf'}, {hi if hi is not None else 'inf'}] {p.unit}"
                        self._fault(p.name, f"parameter {p.name} = {value!r} is outside its range {bounds}")
                        return
                elif p.type == "Integer":
                    value = int(value)
                elif p.type == "Boolean":
                    value = bool(value)
                else:
                    value = str(value)
                setattr(self, p.name, value)
                self._configured = False
                self._dirty = True
            except Exception as exc:
                self._fault(p.name, f"setting parameter {p.name} = {value!r} failed: {exc!r}")

        return setter

    def _output_getter(self, name: str):
        def getter():
            if self._dirty:
                self._refresh()
            return getattr(self, name)

        return getter


    @classmethod
    def port(cls, name: str) -> Port:
        for p in cls.PORTS:
            if p.name == name:
                return p
        raise KeyError(name)
