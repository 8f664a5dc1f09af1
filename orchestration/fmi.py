"""A thin host-side handle on one FMI 2.0 co-simulation instance, over fmpy.

:class:`FmuInstance` looks variables up by name (never a hard-coded value
reference), instantiates with logging on and a logger that collects the FMU's
messages, turns a failed FMI call into :class:`~orchestration.errors.CosimError`
carrying those messages (:func:`status_error`, the one place that does it), and frees the instance exactly once on every path (``with`` or
:meth:`FmuInstance.free`), without calling ``fmi2Terminate`` after a fatal status.

Unzipped FMUs are kept for the life of the process: pythonfmu FMUs in one
process share one interpreter, and a module imported from a deleted folder breaks
later imports.
"""

from __future__ import annotations

import atexit
import os
import shutil
import signal
import tempfile
import threading
import time
import zipfile
from ctypes import byref
from typing import Iterable, NamedTuple, Sequence

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException, calloc, free
from fmpy.fmi2 import (
    FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

from .errors import CosimError, OrchestrationError

_UNZIPPED: dict[tuple[str, float], str] = {}
_ROOT: list[str] = []


def _cleanup() -> None:
    """Remove this process's extraction folders at exit. The process is already ending: a further
    Ctrl-C (or another terminating signal) meanwhile is ignored, where it would stop the removal
    half-way with a traceback and leave a folder behind."""
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGHUP", None)):
            if sig is not None:
                signal.signal(sig, signal.SIG_IGN)
    for d in _ROOT:
        shutil.rmtree(d, ignore_errors=True)


def remove_private_tempdirs(pid: int) -> None:
    """Remove the private folders of a process known to have ended (e.g. a killed worker)."""
    root = tempfile.gettempdir()
    for name in os.listdir(root):
        if name.startswith("cosim_") and name.split("_")[2:3] == [str(pid)]:
            shutil.rmtree(os.path.join(root, name), ignore_errors=True)


def private_tempdir(kind: str = "fmus") -> str:
    """A fresh private folder (mode 0700) ``cosim_<kind>_<pid>_*`` named after this process;
    folders of the same kind left by processes that no longer run (killed before they
    could clean up) are removed first."""
    root = tempfile.gettempdir()
    prefix = f"cosim_{kind}_"
    for name in os.listdir(root):
        if not name.startswith(prefix):
            continue
        pid = name[len(prefix):].split("_", 1)[0]
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        path = os.path.join(root, name)
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            # an hour old as well: a process of another PID namespace sharing this folder may
            # carry the same number and still run
            try:
                if time.time() - os.path.getmtime(path) > 3600:
                    shutil.rmtree(path, ignore_errors=True)
            except OSError:
                pass  # another process cleaning up at the same moment removed it first
        except PermissionError:
            pass  # another user's process: alive, and not ours to clean
    return tempfile.mkdtemp(prefix=f"{prefix}{os.getpid()}_")


MAX_FMU_MEMBERS = 10_000
"""Most members of an FMU that is extracted (one of these FMUs has a few dozen)."""
MAX_FMU_BYTES = 2 * 1024 ** 3
"""Largest total uncompressed size of an FMU that is extracted."""
MAX_FMU_RATIO = 1000
"""Largest compression ratio of a member larger than 1 MiB (a zip bomb's is in the millions)."""


def check_members(path, members, error=OrchestrationError, most=MAX_FMU_MEMBERS, largest=MAX_FMU_BYTES,
                  ratio=MAX_FMU_RATIO) -> None:
    """Refuse an archive (an FMU, an SSP) whose extraction would exhaust the machine: more than
    ``most`` members, ``largest`` bytes in all, or a member over 1 MiB expanding more than ``ratio``
    times. Raises ``error`` naming ``path``."""
    if len(members) > most:
        raise error(f"{path}: {len(members)} members, more than {most}; refused")
    total = 0
    for m in members:
        name = m.filename.replace("\\", "/")
        if name.startswith("/") or (len(name) > 1 and name[1] == ":") or ".." in name.split("/"):
            raise error(f"{path}: member {m.filename!r} has a path outside the archive's folder (absolute, or "
                        "through '..'); refused")
        if m.file_size > 2 ** 20 and m.file_size > ratio * max(m.compress_size, 1):
            raise error(f"{path}: member {m.filename!r} expands {m.file_size // max(m.compress_size, 1)} times "
                        f"(more than {ratio}); refused")
        total += m.file_size
        if total > largest:
            raise error(f"{path}: more than {largest} bytes uncompressed; refused")


def check_archive(path: str) -> None:
    """Refuse an FMU that is not a regular file, not a zip archive, or one whose extraction
    would exhaust the machine (:func:`check_members`), before anything is extracted."""
    if os.path.islink(path) or not os.path.isfile(path):
        raise OrchestrationError(f"{path}: an FMU must be a regular file (not a link, a device or a folder)")
    try:
        with zipfile.ZipFile(path) as z:
            members = z.infolist()
    except (zipfile.BadZipFile, OSError) as exc:
        raise OrchestrationError(f"{path}: not a readable FMU (zip) archive: {exc}") from None
    check_members(path, members)


def unzipped(fmu_path: str) -> str:
    """The folder an FMU is extracted to, extracting it once per process and file version
    (after :func:`check_archive`)."""
    path = os.path.abspath(fmu_path)
    key = (path, os.path.getmtime(path))
    if key not in _UNZIPPED:
        check_archive(path)
        if not _ROOT:
            _ROOT.append(private_tempdir())
            atexit.register(_cleanup)
        folder = _ROOT[0]
        try:
            folder = tempfile.mkdtemp(dir=_ROOT[0])
            _UNZIPPED[key] = extract(path, unzipdir=folder)
        except OSError as exc:  # a full disk, a file too large for the file system, a folder not writable
            if folder != _ROOT[0]:
                shutil.rmtree(folder, ignore_errors=True)
            raise OrchestrationError(f"{path}: cannot extract it into {folder}: {exc.strerror or exc}"
                                     + (f" ({exc.filename})" if exc.filename else "")) from None
    return _UNZIPPED[key]


class LogRecord(NamedTuple):
    """One message an instance logged (or the host recorded about it)."""

    instance: str
    status: str
    """Status label: ok, warning, discard, error, fatal, pending."""
    category: str
    message: str


STATUS_LABELS = ("ok", "warning", "discard", "error", "fatal", "pending")
"""fmi2Status values by number."""


def status_label(status: int) -> str:
    return STATUS_LABELS[status] if 0 <= status < len(STATUS_LABELS) else str(status)


def status_error(component: str, function: str, time: float | None, exc: BaseException,
                 log: Sequence["LogRecord"] = ()) -> BaseException:
    """The error to raise for a failed FMI call: the one translation of an FMI status
    (or an exception inside the call) into a :class:`CosimError` that names the
    component, the function, the status, the time and the FMU's last messages.

    ``log`` is what the instance logged since the call began, or its whole log (the
    last warnings and errors are taken). Errors of this package and interrupts are
    returned unchanged.
    """
    if isinstance(exc, (OrchestrationError, KeyboardInterrupt)):
        return exc
    if isinstance(exc, FMICallException):
        bad = [r.message for r in log[-20:] if r.status in ("warning", "discard", "error", "fatal")]
        bad = list(dict.fromkeys(bad))  # each once: an FMU may log the same fault at every call that meets it
        msgs = bad[-5:] if bad else [r.message for r in log[-3:]]
        return CosimError(component, function, status_label(exc.status), time, msgs)
    return CosimError(component, function, "exception", time, [repr(exc)])


_LIVE: dict[str, "FmuInstance"] = {}
"""Instances of this process by instance name, for the logger to find the one a message is for."""


def _dispatch(component, instance, status, category, message) -> None:
    """The one logger of every instance: fmpy's logger proxy formats the variadic message
    process-wide and calls back whichever instance registered last, so each message is
    delivered by the instance name the FMU gives, not by the callback that fired."""
    name = instance.decode("utf-8", "replace") if instance else ""
    record = LogRecord(name, status_label(status), category.decode("utf-8", "replace") if category else "",
                       message.decode("utf-8", "replace") if message else "")
    target = _LIVE.get(name)
    log = target.log if target is not None else _ORPHANS
    log.append(record)
    if len(log) > MAX_LOG:  # a chatty FMU: keep the newest half
        del log[:MAX_LOG // 2]


_ORPHANS: list[LogRecord] = []
"""Messages whose instance name matches no live instance (the newest :data:`MAX_LOG`)."""
MAX_LOG = 20_000
"""The most log records kept per instance."""


_CALLBACKS: list = []


def _callbacks():
    """The one callback structure of every instance, alive for the whole process: fmpy's
    logger proxy keeps the last Python logger it was given in a C global, so a logger
    that could be freed while an FMU still logs would be called after it is gone."""
    if not _CALLBACKS:
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(_dispatch)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy  # compiled with fmpy; absent from some builds

            addLoggerProxy(byref(cb))
        except ImportError:  # without the proxy, messages arrive unformatted
            pass
        _CALLBACKS.append(cb)
    return _CALLBACKS[0]


class FmuInstance:
    """One instance of an FMI 2.0 co-simulation FMU."""

    def __init__(self, fmu_path: str, instance_name: str, logging_on: bool = True):
        if not os.path.isfile(fmu_path):
            raise OrchestrationError(f"{instance_name}: FMU file {fmu_path!r} does not exist")
        self.path = fmu_path
        self.name = instance_name
        self.md = read_model_description(fmu_path)
        if self.md.coSimulation is None:
            raise OrchestrationError(f"{instance_name}: {fmu_path} is not a co-simulation FMU")
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.log: list[LogRecord] = []
        self._fatal = False
        self._error = False
        self._freed = False
        self._instantiated = False
        self._initialized = False  # past fmi2ExitInitializationMode: fmi2Terminate is allowed (FMI 2.0)
        try:
            self.slave = FMU2Slave(
                guid=self.md.guid, unzipDirectory=unzipped(fmu_path),
                modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=instance_name,
            )
        except Exception as exc:  # fmpy raises a bare Exception when the binary for this platform is missing
            raise OrchestrationError(f"{instance_name}: cannot load {fmu_path}: {exc}") from None
        self._callbacks = self._make_callbacks()
        _LIVE[instance_name] = self
        try:
            self.slave.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
        except Exception as exc:
            self.slave.freeLibrary()
            self._freed = True
            _LIVE.pop(instance_name, None)
            said = [r.message for r in self.log if r.status in ("warning", "discard", "error", "fatal")][-3:]
            raise OrchestrationError(f"{instance_name}: could not instantiate {fmu_path}: {exc}"
                                     + (f"; the FMU said: {' | '.join(said)}" if said else "")) from exc
        self._instantiated = True

    def _make_callbacks(self):
        return _callbacks()

    # -- calls ------------------------------------------------------------------------

    def _call(self, function: str, fn, *args, time: float | None = None):
        mark = len(self.log)
        try:
            return fn(*args)
        except FMICallException as exc:
            if exc.status == 4:
                self._fatal = True
            elif exc.status == 3:
                self._error = True
            raise status_error(self.name, function, time, exc, self.log[mark:] or _ORPHANS[-5:]) from None

    def mark_failed(self, status: int) -> None:
        """A call made outside this handle (the tick loop's bare calls) answered ``status``:
        after fmi2Error :meth:`free` makes no fmi2Terminate, after fmi2Fatal no call at all."""
        if status == 4:
            self._fatal = True
        elif status == 3:
            self._error = True

    def vrs(self, names: Iterable[str]) -> list[int]:
        out = []
        for n in names:
            v = self.variables.get(n)
            if v is None:
                raise OrchestrationError(f"{self.name}: no variable {n!r} in {os.path.basename(self.path)}; "
                                 f"it has {sorted(self.variables)}")
            out.append(v.valueReference)
        return out

    def setup(self, start_time: float = 0.0, stop_time: float | None = None) -> None:
        self._call("fmi2SetupExperiment", lambda: self.slave.setupExperiment(startTime=start_time, stopTime=stop_time),
                   time=start_time)

    def enter_initialization(self, time: float | None = None) -> None:
        self._call("fmi2EnterInitializationMode", self.slave.enterInitializationMode, time=time)

    def exit_initialization(self, time: float | None = None) -> None:
        self._call("fmi2ExitInitializationMode", self.slave.exitInitializationMode, time=time)
        self._initialized = True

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
        """Terminate (unless the instance went fatal) and free; safe to call twice.

        Freeing never raises: a terminate that fails after an error is expected, and
        what failed is added to :attr:`log` (as the host's own record) so it is not lost.
        """
        if self._freed:
            return
        self._freed = True
        if _LIVE.get(self.name) is self:
            del _LIVE[self.name]
        if not self._instantiated or self._fatal:
            return  # FMI 2.0: after fmi2Fatal no further call is allowed
        calls = [("fmi2FreeInstance", self.slave.freeInstance)]
        if self._initialized and not self._error:  # FMI 2.0: after fmi2Error only fmi2Reset or fmi2FreeInstance,
            calls.insert(0, ("fmi2Terminate", self.slave.terminate))  # and fmi2Terminate ends an initialized one
        for function, call in calls:
            try:
                call()
            except Exception as exc:  # freeing must go on; the failure is recorded
                self.log.append(LogRecord(self.name, "error", "host", f"{function} failed while freeing: {exc!r}"))

    def __enter__(self) -> "FmuInstance":
        return self

    def __exit__(self, *exc) -> None:
        self.free()
