"""A thin host-side handle on one FMI 2.0 co-simulation instance, over fmpy.

:class:`FmuInstance` looks variables up by name (never a hard-coded value
reference), instantiates with logging on and a logger that collects the FMU's
messages, turns a failed FMI call into :class:`FmuCallError` carrying those
messages, and frees the instance exactly once on every path (``with`` or
:meth:`FmuInstance.free`), without calling ``fmi2Terminate`` after a fatal status.

Unzipped FMUs are kept for the life of the process: pythonfmu FMUs in one
process share one interpreter, and a module imported from a deleted folder breaks
later imports.
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from typing import Iterable, Sequence

from .errors import PmexoError

_UNZIPPED: dict[tuple[str, float], str] = {}
_ROOT: list[str] = []


def _cleanup() -> None:
    for d in _ROOT:
        shutil.rmtree(d, ignore_errors=True)


def unzipped(fmu_path: str) -> str:
    """The folder an FMU is extracted to, extracting it once per process and file version."""
    from fmpy import extract

    path = os.path.abspath(fmu_path)
    key = (path, os.path.getmtime(path))
    if key not in _UNZIPPED:
        if not _ROOT:
            _ROOT.append(tempfile.mkdtemp(prefix="pmexo_fmus_"))
            atexit.register(_cleanup)
        _UNZIPPED[key] = extract(path, unzipdir=tempfile.mkdtemp(dir=_ROOT[0]))
    return _UNZIPPED[key]


class LogRecord(tuple):
    """(instance name, status label, category, message)."""

    @property
    def instance(self) -> str:
        return self[0]

    @property
    def status(self) -> str:
        return self[1]

    @property
    def message(self) -> str:
        return self[3]


_LABELS = ("ok", "warning", "discard", "error", "fatal", "pending")


class FmuCallError(PmexoError):
    """An FMI call on an instance returned discard, error or fatal."""

    def __init__(self, instance: str, function: str, status: str, time: float | None, messages: Sequence[str]):
        self.instance = instance
        self.function = function
        self.status = status
        self.time = time
        self.messages = list(messages)
        at = f" at t = {time:.6g} s" if time is not None else ""
        detail = ("; ".join(self.messages)) if self.messages else "the FMU logged no message"
        super().__init__(f"{instance}: {function}{at} returned {status}: {detail}")


class FmuInstance:
    """One instance of an FMI 2.0 co-simulation FMU."""

    def __init__(self, fmu_path: str, instance_name: str, logging_on: bool = True):
        from fmpy import read_model_description
        from fmpy.fmi2 import FMU2Slave

        if not os.path.isfile(fmu_path):
            raise PmexoError(f"{instance_name}: FMU file {fmu_path!r} does not exist")
        self.path = fmu_path
        self.name = instance_name
        self.md = read_model_description(fmu_path)
        if self.md.coSimulation is None:
            raise PmexoError(f"{instance_name}: {fmu_path} is not a co-simulation FMU")
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.log: list[LogRecord] = []
        self._fatal = False
        self._freed = False
        self._instantiated = False
        self.slave = FMU2Slave(
            guid=self.md.guid, unzipDirectory=unzipped(fmu_path),
            modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=instance_name,
        )
        self._callbacks = self._make_callbacks()
        try:
            self.slave.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
        except Exception as exc:
            self.slave.freeLibrary()
            self._freed = True
            raise PmexoError(f"{instance_name}: could not instantiate {fmu_path}: {exc}") from exc
        self._instantiated = True

    def _make_callbacks(self):
        from ctypes import byref

        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )
        from fmpy.fmi1 import calloc, free

        def logger(component, instance, status, category, message):
            label = _LABELS[status] if 0 <= status < len(_LABELS) else str(status)
            self.log.append(LogRecord((instance.decode("utf-8", "replace") if instance else self.name, label,
                                       category.decode("utf-8", "replace") if category else "",
                                       message.decode("utf-8", "replace") if message else "")))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(byref(cb))
        except Exception:  # without the proxy, messages arrive unformatted
            pass
        self._logger_ref = logger
        return cb

    # -- calls ------------------------------------------------------------------------

    def _call(self, function: str, fn, *args, time: float | None = None):
        from fmpy.fmi1 import FMICallException

        mark = len(self.log)
        try:
            return fn(*args)
        except FMICallException as exc:
            status = _LABELS[exc.status] if 0 <= exc.status < len(_LABELS) else str(exc.status)
            if exc.status == 4:
                self._fatal = True
            msgs = [r.message for r in self.log[mark:] if r.status in ("warning", "discard", "error", "fatal")]
            raise FmuCallError(self.name, function, status, time, msgs) from None

    def vrs(self, names: Iterable[str]) -> list[int]:
        out = []
        for n in names:
            v = self.variables.get(n)
            if v is None:
                raise PmexoError(f"{self.name}: no variable {n!r} in {os.path.basename(self.path)}; "
                                 f"it has {sorted(self.variables)}")
            out.append(v.valueReference)
        return out

    def setup(self, start_time: float = 0.0, stop_time: float | None = None) -> None:
        self._call("fmi2SetupExperiment", lambda: self.slave.setupExperiment(startTime=start_time, stopTime=stop_time))

    def enter_initialization(self) -> None:
        self._call("fmi2EnterInitializationMode", self.slave.enterInitializationMode)

    def exit_initialization(self) -> None:
        self._call("fmi2ExitInitializationMode", self.slave.exitInitializationMode)

    def set(self, values: dict, time: float | None = None) -> None:
        """Set variables by name; the type is taken from the model description."""
        by_type: dict[str, tuple[list, list]] = {}
        for name, value in values.items():
            v = self.variables.get(name)
            if v is None:
                self.vrs([name])
            names, vals = by_type.setdefault(v.type, ([], []))
            names.append(v.valueReference)
            vals.append(value)
        for typ, (vrs, vals) in by_type.items():
            fn = {"Real": self.slave.setReal, "Integer": self.slave.setInteger, "Enumeration": self.slave.setInteger,
                  "Boolean": self.slave.setBoolean, "String": self.slave.setString}[typ]
            if typ == "String":
                vals = [str(x) for x in vals]
            self._call(f"fmi2Set{typ}", fn, vrs, vals, time=time)

    def get(self, names: Sequence[str]) -> dict:
        """Values by name (Real, Integer, Boolean, String)."""
        out = {}
        for name in names:
            v = self.variables.get(name) or self.vrs([name])
            fn = {"Real": self.slave.getReal, "Integer": self.slave.getInteger, "Enumeration": self.slave.getInteger,
                  "Boolean": self.slave.getBoolean, "String": self.slave.getString}[v.type]
            out[name] = self._call(f"fmi2Get{v.type}", fn, [v.valueReference])[0]
        return out

    def step(self, t: float, h: float) -> None:
        self._call("fmi2DoStep", self.slave.doStep, t, h, time=t)

    # -- end of life --------------------------------------------------------------------

    def free(self) -> None:
        """Terminate (unless the instance went fatal) and free; safe to call twice."""
        if self._freed:
            return
        self._freed = True
        if not self._instantiated:
            return
        try:
            if self._fatal:
                return  # FMI 2.0: after fmi2Fatal no further call is allowed
            try:
                self.slave.terminate()
            except Exception:
                pass  # terminate may fail after an error; freeing must still happen
            self.slave.freeInstance()
        except Exception:
            pass

    def __enter__(self) -> "FmuInstance":
        return self

    def __exit__(self, *exc) -> None:
        self.free()
