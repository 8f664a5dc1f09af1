"""The model's parameters as FMU parameter ports, each bound to the dataclass field it sets.

A :class:`Group` declares, once, which FMU parameter sets which field of one model
dataclass (with a unit, a range, a description and its source), and derives from
that one declaration the ports (start values: the dataclass defaults, TABLE I and
the decisions D1-D25 of docs/model.md), the object an FMU builds from its
parameters (:meth:`Group.build`), and the parameter values that give a host's
object (:meth:`Group.values`). A field whose FMU form differs says how both ways:
the choices ``ValveParams.model``, ``ForceParams.k_switch``,
``ControllerParams.acceleration``, ``ControllerParams.surface``, ``SensorParams.mode`` and ``HumanTorque.mode``
become Booleans, a set-point schedule becomes text; ``ControllerParams.saturation`` stays text.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Callable

from ...errors import ParameterError
from .base import Port
from .common import GasParams, MuscleGeometry

def _same(v):
    return v

@dataclass(frozen=True)
class Binding:
    """One FMU parameter bound to one field of a model dataclass."""

    port: Port
    field: str
    encode: Callable[[Any], Any] = _same
    """Field value -> FMU value."""
    decode: Callable[[Any], Any] = _same
    """FMU value -> field value."""

@dataclass(frozen=True)
class Group:
    """The FMU parameters of one model dataclass (see the module docstring)."""

    cls: type
    bindings: tuple[Binding, ...]
    factory: Callable[..., Any] | None = None
    """Builds the object from the decoded fields (default: ``cls`` itself)."""

    @property
    def ports(self) -> tuple[Port, ...]:
        return tuple(b.port for b in self.bindings)

    def build(self, slave, **extra):
        """The model object from a slave's parameter attributes (fields not bound keep their defaults)."""
        kw = {b.field: b.decode(getattr(slave, b.port.name)) for b in self.bindings}
        kw.update(extra)
        return (self.factory or self.cls)(**kw)

    def values(self, obj) -> dict[str, Any]:
        """The FMU parameter values that give ``obj``."""
        return {b.port.name: b.encode(getattr(obj, b.field)) for b in self.bindings}

    def __add__(self, other: "Group") -> "Group":
        """The same dataclass with more bound fields."""
        assert other.cls is self.cls
        return Group(self.cls, self.bindings + other.bindings, self.factory or other.factory)

def _defaults(cls) -> dict[str, Any]:
    obj = cls()
    return {f.name: getattr(obj, f.name) for f in fields(cls)}

def group(cls, *specs, factory=None, defaults=None) -> Group:
    """A :class:`Group` of ``cls`` from ``(field, unit, description, lo, hi)`` specs, or
    ``(field, unit, description, lo, hi, dict(port=, type=, encode=, decode=))``."""
    d = defaults if defaults is not None else _defaults(cls)
    out = []
    for spec in specs:
        name, unit, description, lo, hi, *rest = spec
        opt = rest[0] if rest else {}
        encode, decode = opt.get("encode", _same), opt.get("decode", _same)
        typ = opt.get("type", "Real")
        port = Port(opt.get("port", name), "parameter", unit if typ == "Real" else "", description,
                    encode(d[name]), lo, hi, typ)
        out.append(Binding(port, name, encode, decode))
    return Group(cls, tuple(out), factory)

def choice(true_value: str, false_value: str) -> dict:
    """A two-way choice of a dataclass as a Boolean port."""
    return dict(type="Boolean", encode=lambda v: v == true_value,
                decode=lambda b: true_value if b else false_value)

BOOL = dict(type="Boolean", encode=bool, decode=bool)

INT = dict(type="Integer", encode=int, decode=int)

GAS = group(
    GasParams,
    ("gamma", "1", "ratio of specific heats of air (TABLE I)", 1.0, None),
    ("R", "J/(kg.K)", "specific gas constant of air (TABLE I)", 0.0, None),
    ("T", "K", "gas temperature (D8)", 0.0, None),
    ("P_atm", "Pa", "atmospheric pressure, absolute (TABLE I)", 0.0, None),
)

GEOMETRY = group(
    MuscleGeometry,
    ("r", "m", "cable moment arm (TABLE I)", 0.0, None),
    ("theta_F0", "rad", "knee angle of zero flexor contraction (TABLE I)", None, None),
    ("theta_E0", "rad", "knee angle of zero extensor contraction (TABLE I)", None, None),
    ("a1", "m", "volume fit coefficient (eq 9, TABLE I)", None, None),
    ("a2", "m2", "volume fit coefficient (eq 9, TABLE I)", None, None),
    ("a3", "m3", "volume fit coefficient (eq 9, TABLE I)", 0.0, None),
    ("muscles_per_side", "", "muscles in parallel on each side", 1, None, INT),
)

def require_positive(slave, name: str) -> None:
    """A step-like parameter must be a finite number > 0."""
    v = getattr(slave, name)
    if not (isinstance(v, (int, float)) and v > 0 and v != float("inf")):
        raise ParameterError(type(slave).__name__, name, v, "must be > 0")
