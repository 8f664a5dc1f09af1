"""The value exchange of a pmexo slave: fmi2GetReal and fmi2SetReal, fast or plain.

The fast path (the default): the first time a host asks for a list of value references,
a function written out for that list (``exec``) reads, or checks and writes, those
attributes with no per-variable dispatch; later calls with the same list run it. A value
out of range, a parameter, an unknown reference or a variable of another type goes through
the checked per-variable path, which logs what is wrong.

The plain path: pythonfmu's own ``get_real`` and ``set_real``, which call each variable's
getter and setter (the same checks, one variable at a time). Both give the same values,
statuses and messages, bit for bit (tests/test_fast_paths.py).

Which one an instance takes is decided when it is constructed, from the environment
variable ``PMEXO_FAST_PATHS`` (docs/using-fmus.md): unset, empty, ``all`` or ``1``: every
fast path; ``none`` or ``0``: none; otherwise a comma-separated list of the fast paths to
keep, among :data:`FAST_PATHS`. ``exchange`` is this module's; ``loader`` the Linux
binary's direct step calls (``pmexo_fmu/build/loader.c``, which reads the same variable);
``master`` the co-simulation master's bare C calls (``orchestration/bare_calls.py``).

Standard library (and pythonfmu) only: this module travels inside every FMU.
"""

from __future__ import annotations

import math
import os

from pythonfmu import Fmi2Causality
from pythonfmu.variables import Boolean, Integer, Real, String

from .ports import fmt_time

FAST_PATHS_VARIABLE = "PMEXO_FAST_PATHS"
"""The environment variable that switches the fast paths off (docs/using-fmus.md)."""
FAST_PATHS = ("exchange", "loader", "master")
"""The fast paths by name: this module's, the loader's and the master's."""


def fast_paths(value: str | None = None) -> frozenset:
    """The fast paths that ``value`` (default: ``$PMEXO_FAST_PATHS``) keeps on; a word that
    names none of them raises :class:`ValueError` naming it."""
    if value is None:
        value = os.environ.get(FAST_PATHS_VARIABLE, "")
    words = [w.strip() for w in value.split(",") if w.strip()]
    if not words or words in (["all"], ["1"]):
        return frozenset(FAST_PATHS)
    if words in (["none"], ["0"]):
        return frozenset()
    unknown = [w for w in words if w not in FAST_PATHS]
    if unknown:
        raise ValueError(f"{FAST_PATHS_VARIABLE}={value!r}: {unknown[0]!r} is not a fast path; give 'all', 'none' "
                         f"or a comma-separated list of {', '.join(FAST_PATHS)}")
    return frozenset(words)


MAX_PLANS = 256
"""The most reference lists an instance remembers how to get or set."""


def _compiled(source: str, name: str):
    """The function ``name`` defined by ``source``: the value exchange of one list of
    value references, written out so that a call does no per-variable dispatch."""
    namespace = {"_inf": math.inf}
    exec(compile(source, f"<pmexo exchange {name}>", "exec"), namespace)
    return namespace[name]


def get_plan(slave, vrs):
    """How to answer fmi2GetReal for these references: a function of the instance that
    computes the outputs if they are stale and returns the values, or None for the
    checked path (an unknown reference, or one of another type)."""
    names = slave._real_names
    try:
        attrs = [names[vr] for vr in vrs]
    except (KeyError, TypeError):
        return None
    if not attrs:
        return None
    before = not slave._refresh_vrs.isdisjoint(vrs)  # reading these computes the outputs...
    after = not slave._refresh_vrs_stepped.isdisjoint(vrs)  # ... and still does once the FMU has stepped
    refresh = ("    if self._dirty:\n        self._refresh()\n" if after else
               "    if self._dirty and not self.stepped:\n        self._refresh()\n" if before else "")
    return _compiled(f"def get(self):\n{refresh}    d = self.__dict__\n"
                     f"    return [{', '.join(f'd[{a!r}]' for a in attrs)}]\n", "get")


def set_plan(slave, vrs):
    """How to take fmi2SetReal for these references: (a function of the instance and the
    values that stores them all if each is a float in its input's range and returns whether
    it did, each input's (attribute, lowest, highest, checked setter)), or None for the
    checked path (a parameter, or a reference that cannot be set)."""
    inputs = slave._real_inputs
    try:
        specs = [inputs[vr] for vr in vrs]
    except (KeyError, TypeError):
        return None
    if not specs:
        return None
    tests, stores = [], []
    for i, (name, lo, hi, _) in enumerate(specs):
        v = f"v{i}"
        low = f"{lo!r} <= {v}" if lo > -math.inf else f"-_inf < {v}"
        high = f"{v} <= {hi!r}" if hi < math.inf else f"{v} < _inf"
        # a nan fails every comparison; an infinity fails the one it meets (or the difference)
        tests.append(f"{v}.__class__ is float and " +
                     (f"{v} - {v} == 0.0" if lo == -math.inf and hi == math.inf else f"{low} and {high}"))
        stores.append(f"        d[{name!r}] = {v}\n")
    unpack = ", ".join(f"v{i}" for i in range(len(specs))) + ("," if len(specs) == 1 else "")
    take = _compiled(f"def take(self, values):\n    {unpack} = values\n"
                     f"    if {' and '.join(tests)}:\n        d = self.__dict__\n{''.join(stores)}"
                     f"        self._dirty = True\n        return True\n    return False\n", "take")
    return take, specs


class ExchangePlans:
    """The value exchange of a pmexo slave, every type (mixed into :class:`~.base.PmexoSlave`,
    which provides the reference tables, ``_refresh`` and the faults). An unknown value
    reference, or one of another type, is a logged fault, never an exception."""

    fast_exchange: bool = True
    """Whether this instance takes the fast path (set when it is constructed)."""

    def _init_exchange(self, enabled: bool) -> None:
        self.fast_exchange = enabled
        self._get_plans: dict = {}
        self._set_plans: dict = {}
        # the answers to the reference lists a host has asked for (at most MAX_PLANS of each)

    def get_real(self, vrs):
        if self._mode == "instantiated" and len(vrs):  # (the loader drains the log queue with an empty get)
            self._refuse_get("Real")
            return [math.nan] * len(vrs)
        try:
            key = tuple(vrs)
            plan = self._get_plans[key]  # stays empty on the plain path
        except KeyError:
            plan = None
            if self.fast_exchange:  # the plain path makes no plans
                plan = get_plan(self, vrs)
                if len(self._get_plans) < MAX_PLANS:
                    self._get_plans[key] = plan
        except TypeError:  # not a sequence of hashable references: the checked path says what is wrong
            plan = None
        if plan is None:  # pythonfmu's path, which says which reference is wrong
            return super().get_real(vrs) if self._checked(vrs, "Real", Real) else [math.nan] * len(vrs)
        return plan(self)

    def set_real(self, vrs, values):
        try:
            key = tuple(vrs)
            plan = self._set_plans[key]
        except KeyError:
            plan = None
            if self.fast_exchange:  # the plain path makes no plans
                plan = set_plan(self, vrs)
                if len(self._set_plans) < MAX_PLANS:
                    self._set_plans[key] = plan
        except TypeError:
            plan = None
        if plan is None:
            if self._checked(vrs, "Real", Real, setting=True):
                super().set_real(vrs, values)
            return
        take, specs = plan
        faults = self._faults
        try:
            taken = take(self, values)  # every value a finite float in range: all taken at once
        except (TypeError, ValueError):  # not a sequence of as many values
            taken = False
        if taken:
            if faults:
                for name, *_ in specs:
                    faults.pop(name, None)
            return
        d, accepted = self.__dict__, False
        for (name, lo, hi, checked_setter), value in zip(specs, values):
            if value.__class__ is float and lo <= value <= hi and value - value == 0.0:
                d[name] = value
                accepted = True
                if faults:
                    faults.pop(name, None)
            else:  # not finite, out of range or not a float: the setter refuses it with the message, or converts
                checked_setter(value)
        if accepted:
            self._dirty = True

    def _checked(self, vrs, kind: str, typ, setting: bool = False) -> bool:
        for vr in vrs:
            var = self.vars.get(vr)
            settable = var is not None and var.causality in (Fmi2Causality.input, Fmi2Causality.parameter)
            if var is None or not isinstance(var, typ) or (setting and not settable):
                what = ("no variable" if var is None else f"variable {var.name!r} is not {kind}"
                        if not isinstance(var, typ) else f"{var.name!r} is an {var.causality.name}: it cannot be set")
                message = f"fmi2Get/Set{kind} with value reference {vr}: {what}"
                self._fault("value_reference", f"{message} (at t = {fmt_time(self.time)} s)")
                self._refuse_call()
                return False
        return True

    def get_integer(self, vrs):
        ok = self._mode != "instantiated" or not len(vrs) or self._refuse_get("Integer")
        return super().get_integer(vrs) if ok and self._checked(vrs, "Integer", Integer) else [0] * len(vrs)

    def get_boolean(self, vrs):
        ok = self._mode != "instantiated" or not len(vrs) or self._refuse_get("Boolean")
        return super().get_boolean(vrs) if ok and self._checked(vrs, "Boolean", Boolean) else [False] * len(vrs)

    def get_string(self, vrs):
        ok = self._mode != "instantiated" or not len(vrs) or self._refuse_get("String")
        return super().get_string(vrs) if ok and self._checked(vrs, "String", String) else [""] * len(vrs)

    def set_integer(self, vrs, values):
        if self._checked(vrs, "Integer", Integer, setting=True):
            super().set_integer(vrs, values)

    def set_boolean(self, vrs, values):
        if self._checked(vrs, "Boolean", Boolean, setting=True):
            super().set_boolean(vrs, values)

    def set_string(self, vrs, values):
        if self._checked(vrs, "String", String, setting=True):
            super().set_string(vrs, values)
