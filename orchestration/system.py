"""A co-simulation system as data: components, connections, experiment.

The same description is written to and read from SSP (:mod:`orchestration.ssp`)
and run by the master (:mod:`orchestration.master`). :func:`check_system` validates
it against the FMUs' model descriptions before anything is instantiated.
"""

from __future__ import annotations

import difflib

import math
import os
from dataclasses import dataclass, field
from typing import Any

from fmpy import read_model_description

from .errors import SystemDefinitionError


@dataclass
class Component:
    """One FMU instance of the system."""

    name: str
    fmu: str
    """Path of the FMU file."""
    step: float
    """Communication step size, s: a whole multiple of the experiment's base step."""
    parameters: dict[str, Any] = field(default_factory=dict)
    """Start values of parameters (or of unconnected inputs), by variable name."""


@dataclass(frozen=True)
class Connection:
    """``target = factor * source + offset``, both written ``component.variable``."""

    source: str
    target: str
    factor: float = 1.0
    offset: float = 0.0

    @property
    def src(self) -> tuple[str, str]:
        return _split(self.source)

    @property
    def dst(self) -> tuple[str, str]:
        return _split(self.target)


def _split(ref: str) -> tuple[str, str]:
    comp, sep, var = ref.partition(".")
    if not sep or not comp or not var:
        raise SystemDefinitionError([f"connection end {ref!r} is not 'component.variable'"])
    return comp, var


@dataclass
class Experiment:
    start: float = 0.0
    stop: float = 10.0
    base_step: float = 1.0e-3
    """The master's tick, s; every component's step is a whole multiple of it."""


@dataclass
class System:
    name: str
    components: list[Component]
    connections: list[Connection]
    experiment: Experiment = field(default_factory=Experiment)

    def component(self, name: str) -> Component:
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(name)


@dataclass
class VariableInfo:
    name: str
    causality: str
    type: str
    unit: str | None
    variability: str | None
    dependencies: list[str] | None = None
    """For outputs: the inputs it depends on directly; None if the FMU does not say (all)."""
    min: float | None = None
    """The smallest value the model description allows (its own or its declared type's); None: no bound."""
    max: float | None = None
    """The largest value the model description allows; None: no bound."""


_MD_CACHE: dict[tuple[str, float], dict[str, VariableInfo]] = {}


def describe_fmu(path: str) -> dict[str, VariableInfo]:
    """The variables of an FMU (FMI 2.0 co-simulation), read from its model description."""
    key = (os.path.abspath(path), os.path.getmtime(path))
    if key in _MD_CACHE:
        return _MD_CACHE[key]
    md = read_model_description(path)
    if md.fmiVersion != "2.0" or md.coSimulation is None:
        raise SystemDefinitionError([f"{path}: not an FMI 2.0 co-simulation FMU (fmiVersion {md.fmiVersion})"])
    info = {}
    for v in md.modelVariables:
        info[v.name] = VariableInfo(v.name, v.causality, v.type, _declared(v, "unit"), v.variability,
                                    min=_bound(_declared(v, "min")), max=_bound(_declared(v, "max")))
    for u in md.outputs:
        if u.dependencies is not None:
            info[u.variable.name].dependencies = [d.name for d in u.dependencies]
    _MD_CACHE[key] = info
    return info


def _declared(v, attr: str):
    """A variable's attribute, else its declared type's (FMI 2.0: the variable's own wins)."""
    value = getattr(v, attr, None)
    if value is None and v.declaredType is not None:
        value = getattr(v.declaredType, attr, None)
    return value


def _bound(raw) -> float | None:
    if raw is None or raw == "":
        return None
    try:
        return float(raw)
    except (TypeError, ValueError):
        return None  # a bound fmpy could not read is left to the FMU's own check


FMI_INTEGER = (-2 ** 31, 2 ** 31 - 1)
"""The range of an FMI 2.0 Integer (fmi2Integer, 32 bits)."""


def parse_value(fmi_type: str, text: str) -> Any:
    """A value of an FMI type from its text (a model description's start value, a command line's
    value): a Real a float, an Integer or Enumeration an int, a Boolean ``true``/``false``/``1``/``0``
    (any case), a String the text itself. Raises ValueError for a text that is not one."""
    text = text.strip()
    if fmi_type == "Real":
        return float(text)
    if fmi_type in ("Integer", "Enumeration"):
        return int(text)
    if fmi_type == "Boolean":
        if text.lower() not in ("true", "false", "1", "0"):
            raise ValueError(f"{text!r} is not a Boolean")
        return text.lower() in ("true", "1")
    return text


def value_problem(v: VariableInfo, value) -> str | None:
    """Why ``value`` cannot be a start value of ``v`` (its FMI type, then its min and max), or None.

    The types as FMI 2.0 defines them, with no coercion: a Real takes an int or a float, an
    Integer or Enumeration an int (32 bits), a Boolean a bool, a String a str."""
    if v.type == "Real":
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        if ok and not math.isfinite(value):
            return f"{value!r} is not finite"
    elif v.type in ("Integer", "Enumeration"):
        ok = isinstance(value, int) and not isinstance(value, bool)
        if ok and not FMI_INTEGER[0] <= value <= FMI_INTEGER[1]:
            return f"{value!r} is outside an FMI Integer's range ({FMI_INTEGER[0]} to {FMI_INTEGER[1]})"
    elif v.type == "Boolean":
        ok = isinstance(value, bool)
    elif v.type == "String":
        ok = isinstance(value, str)
    else:
        return None
    if not ok:
        return f"{value!r} ({type(value).__name__}) is not a value of its type {v.type}"
    if v.type in ("Real", "Integer", "Enumeration"):
        if v.min is not None and value < v.min:
            return f"{value!r} is below its min {v.min!r} (the model description's range)"
        if v.max is not None and value > v.max:
            return f"{value!r} is above its max {v.max!r} (the model description's range)"
    return None


def unit_definitions(path: str) -> dict[str, tuple[dict[str, int], float, float]]:
    """The units an FMU defines (its ``UnitDefinitions``): name -> (SI base-unit exponents,
    factor, offset), as the FMI standard defines them."""
    md = read_model_description(path)
    out = {}
    for u in md.unitDefinitions:
        b = u.baseUnit
        exps = {}
        factor, offset = 1.0, 0.0
        if b is not None:
            for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"):
                e = getattr(b, k, 0)
                if e:
                    exps[k] = int(e)
            factor, offset = float(getattr(b, "factor", 1.0)), float(getattr(b, "offset", 0.0))
        out[u.name] = (exps, factor, offset)
    return out


def inputs_of(info: dict[str, VariableInfo]) -> list[str]:
    return [n for n, v in info.items() if v.causality == "input"]


def outputs_of(info: dict[str, VariableInfo]) -> list[str]:
    return [n for n, v in info.items() if v.causality == "output"]


def output_dependencies(info: dict[str, VariableInfo], output: str) -> list[str]:
    deps = info[output].dependencies
    if deps is None:
        return inputs_of(info)  # undeclared: depends on every input
    return [d for d in deps if info[d].causality == "input"]


def step_gcd(steps) -> float:
    """The greatest common divisor of step sizes (s), to the nanosecond: the base step on
    which every one of them is a whole number of ticks."""
    ns = []
    for h in steps:
        n = round(h * 1e9)
        if n < 1 or abs(n * 1e-9 - h) > 1e-6 * h:
            raise SystemDefinitionError([f"step size {h!r} s is not a whole number of nanoseconds"])
        ns.append(n)
    return math.gcd(*ns) * 1e-9


def _multiple(value: float, base: float) -> int | None:
    n = round(value / base)
    if n >= 1 and abs(n * base - value) <= 1e-9 * max(abs(value), base):
        return int(n)
    return None


def check_system(system: System, describe=describe_fmu) -> list[str]:
    """Validate a system; return warnings, raise :class:`SystemDefinitionError` on errors.

    Errors: duplicate or unknown components, missing FMU files, unknown variables,
    wrong causality, type or unit mismatch, an input driven twice, a parameter that
    is not settable or whose value is not of its variable's type or outside its declared
    min/max, a step size (or stop time) that is not a whole multiple of the
    base step, a cycle of direct feedthrough (an algebraic loop, named).
    Warnings: unconnected inputs that keep their start value. ``describe(fmu)`` reads a
    component's variables (its model description by default).
    """
    errors: list[str] = []
    _check_experiment(system, errors)
    infos, seen = _check_components(system, describe, errors)
    driven = _check_connections(system, infos, seen, errors)
    if errors:
        raise SystemDefinitionError(errors)
    warnings: list[str] = []
    for c in system.components:
        for name in inputs_of(infos[c.name]):
            if (c.name, name) not in driven and name not in c.parameters:
                warnings.append(f"input {c.name}.{name} is not connected: it keeps its start value")
    cycle = find_algebraic_loop(system, infos)
    if cycle:
        raise SystemDefinitionError([f"algebraic loop (a cycle of direct feedthrough): {' -> '.join(cycle)}"])
    return warnings


def _check_experiment(system: System, errors: list[str]) -> None:
    """The experiment's times and every component's step against them (a bad base step raises at once)."""
    ex = system.experiment
    if not (math.isfinite(ex.base_step) and ex.base_step > 0):
        errors.append(f"experiment: base step {ex.base_step!r} s must be > 0")
        raise SystemDefinitionError(errors)
    if not (math.isfinite(ex.stop) and math.isfinite(ex.start) and ex.stop > ex.start):
        errors.append(f"experiment: stop time {ex.stop!r} s must be after start time {ex.start!r} s")
    elif _multiple(ex.stop - ex.start, ex.base_step) is None:
        errors.append(f"experiment: duration {ex.stop - ex.start!r} s is not a whole multiple of the "
                      f"base step {ex.base_step!r} s")
    else:
        for c in system.components:
            if isinstance(c.step, (int, float)) and c.step > 0 and _multiple(ex.stop - ex.start, c.step) is None:
                errors.append(f"component {c.name!r}: the duration {ex.stop - ex.start!r} s is not a whole "
                              f"multiple of its step {c.step!r} s (its last step would pass the stop time)")


def _check_components(system: System, describe,
                      errors: list[str]) -> tuple[dict[str, dict[str, VariableInfo]], set[str]]:
    """Each component: its name, its FMU's variables (``describe``), its step and its parameters.
    Returns the variables of the components whose FMU could be read, and every component's name."""
    ex = system.experiment
    infos: dict[str, dict[str, VariableInfo]] = {}
    seen = set()
    for c in system.components:
        if c.name in seen:
            errors.append(f"component {c.name!r} is defined twice")
        seen.add(c.name)
        if "." in c.name or not c.name:
            errors.append(f"component name {c.name!r} must be non-empty and contain no '.'")
        if describe is describe_fmu and not os.path.isfile(c.fmu):
            errors.append(f"component {c.name!r}: FMU file {c.fmu!r} does not exist")
            continue
        try:
            infos[c.name] = describe(c.fmu)
        except SystemDefinitionError as exc:
            errors.extend(f"component {c.name!r}: {p}" for p in exc.problems)
            continue
        except Exception as exc:
            errors.append(f"component {c.name!r}: cannot read {c.fmu!r}: {exc}")
            continue
        if not (isinstance(c.step, (int, float)) and math.isfinite(c.step) and c.step > 0):
            errors.append(f"component {c.name!r}: step size {c.step!r} s must be > 0")
        elif _multiple(c.step, ex.base_step) is None:
            errors.append(f"component {c.name!r}: step size {c.step!r} s is not a whole multiple of the "
                          f"base step {ex.base_step!r} s")
        for pname, value in c.parameters.items():
            v = infos[c.name].get(pname)
            if v is None:
                errors.append(f"component {c.name!r}: no variable {pname!r} to set (value {value!r})"
                              + suggestion(pname, infos[c.name]))
            elif v.causality not in ("parameter", "input") or v.variability == "constant":
                errors.append(f"component {c.name!r}: {pname!r} has causality {v.causality!r} and cannot be "
                              f"set (value {value!r})")
            elif (why := value_problem(v, value)) is not None:
                errors.append(f"component {c.name!r}: {pname!r} = {why}")
    return infos, seen


def suggestion(name: str, names) -> str:
    """``"; did you mean 'x'?"`` with the closest of ``names`` (difflib), or nothing."""
    match = difflib.get_close_matches(str(name), [str(n) for n in names], n=1, cutoff=0.6)
    return f"; did you mean {match[0]!r}?" if match else ""


def _check_connections(system: System, infos, seen, errors: list[str]) -> dict[tuple[str, str], str]:
    """Each connection: its ends, their causality, type and unit, and no input driven twice.
    Returns the driven inputs, (component, variable) -> the source."""
    driven: dict[tuple[str, str], str] = {}
    for conn in system.connections:
        try:
            (sc, sv), (dc, dv) = conn.src, conn.dst
        except SystemDefinitionError as exc:
            errors.extend(exc.problems)
            continue
        ok = True
        for comp, var, role in ((sc, sv, "source"), (dc, dv, "target")):
            if comp not in seen:
                errors.append(f"connection {conn.source} -> {conn.target}: unknown component {comp!r}"
                              + suggestion(comp, seen))
                ok = False
            elif comp in infos and var not in infos[comp]:
                errors.append(f"connection {conn.source} -> {conn.target}: component {comp!r} has no "
                              f"variable {var!r}" + suggestion(var, infos[comp]))
                ok = False
        if not ok or sc not in infos or dc not in infos:
            continue
        s, d = infos[sc][sv], infos[dc][dv]
        if s.causality != "output":
            errors.append(f"connection {conn.source} -> {conn.target}: source has causality {s.causality!r}, not 'output'")
        if d.causality != "input":
            errors.append(f"connection {conn.source} -> {conn.target}: target has causality {d.causality!r}, not 'input'")
        if s.type != d.type:
            errors.append(f"connection {conn.source} -> {conn.target}: type {s.type} does not match {d.type}")
        elif s.type == "String":
            errors.append(f"connection {conn.source} -> {conn.target}: String connections are not supported")
        elif s.type != "Real" and (conn.factor != 1.0 or conn.offset != 0.0):
            errors.append(f"connection {conn.source} -> {conn.target}: a linear transformation needs Real "
                          f"variables")
        transformed = conn.factor != 1.0 or conn.offset != 0.0
        if s.unit and d.unit and s.unit != d.unit and not transformed:
            errors.append(f"connection {conn.source} -> {conn.target}: unit {s.unit!r} does not match "
                          f"{d.unit!r} (add a linear transformation to convert)")
        if (dc, dv) in driven:
            errors.append(f"input {conn.target} is driven twice: by {driven[(dc, dv)]} and by {conn.source}")
        driven[(dc, dv)] = conn.source
    return driven


def variable_graph(system: System, infos) -> dict[str, list[str]]:
    """Edges between ``component.variable`` nodes: output -> connected input, and
    input -> each output of the same component that depends on it directly."""
    graph: dict[str, list[str]] = {}
    for c in system.components:
        info = infos[c.name]
        for out in outputs_of(info):
            for inp in output_dependencies(info, out):
                graph.setdefault(f"{c.name}.{inp}", []).append(f"{c.name}.{out}")
    for conn in system.connections:
        graph.setdefault(conn.source, []).append(conn.target)
    return graph


def find_algebraic_loop(system: System, infos) -> list[str] | None:
    """A cycle in the variable graph, as a list of nodes ending where it starts; None if acyclic."""
    graph = variable_graph(system, infos)
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node):
        state[node] = 1
        stack.append(node)
        for nxt in graph.get(node, ()):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if state.get(nxt) is None:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in list(graph):
        if state.get(node) is None:
            found = visit(node)
            if found:
                return found
    return None
