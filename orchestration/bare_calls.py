"""The master's fast path: bare C calls of the FMI functions fmpy has loaded, or fmpy's wrappers.

The tick loop calls fmi2SetReal, fmi2GetReal (and the other types) and fmi2DoStep many
thousand times a second. fmpy's wrappers declare each function's argument types and log
and check every call; declared argument types alone cost about 0.5 us a call, a third of
a call into a pythonfmu FMU. The fast path calls the C functions of the library fmpy
loaded, undeclared, with arguments that already are C values (the handle as a
``c_void_p``, counts as ``c_size_t``, arrays, times as ``c_double``), and the loop checks
the status itself. It rests on fmpy's private attributes (:data:`FMPY_INTERNALS`), which
is why ``pyproject.toml`` pins fmpy to the versions that have them and
``tests/test_fast_paths.py`` names each one when it changes.

The plain path calls fmpy's own wrappers (``FMU2Slave.fmi2SetReal`` and the rest), which
declare the argument types and raise on a failed status. Both give the same results, bit
for bit (tests/test_fast_paths.py).

The switch: :class:`~orchestration.master.Execution`'s ``fast_calls`` argument, or when
that is ``None`` the environment variable ``PMEXO_FAST_PATHS`` (docs/cosimulation.md):
unset, empty, ``all`` or ``1`` keeps every fast path, ``none`` or ``0`` none, otherwise it
is a comma-separated list of the fast paths to keep among ``exchange`` and ``loader`` (the
FMUs') and ``master`` (this module's).
"""

from __future__ import annotations

import ctypes
import os

from .errors import OrchestrationError

FAST_PATHS_VARIABLE = "PMEXO_FAST_PATHS"
FAST_PATHS = ("exchange", "loader", "master")

FMPY_INTERNALS = {
    "fmpy.fmi2.FMU2Slave.dll": "the ctypes library of the instance's binary (its _name and _handle)",
    "fmpy.fmi2.FMU2Slave._functions": "the names of the FMI functions fmpy declared (absent: not loaded)",
    "fmpy.fmi2.FMU2Slave.fmiCallLogger": "None unless fmpy logs every call (then the wrappers are taken)",
    "fmpy.fmi2.FMU2Slave.component": "the instance's fmi2Component handle",
    "fmpy.fmi1.calloc": "the allocator orchestration/fmi.py hands every instance (also on the plain path)",
    "fmpy.fmi1.free": "its deallocator",
    "fmpy.logging.addLoggerProxy": "formats the FMUs' variadic log messages (orchestration/fmi.py)",
}
"""The private attributes of fmpy the master reads, and what it takes them for."""


def fast_calls_enabled(value: str | None = None) -> bool:
    """Whether ``value`` (default: ``$PMEXO_FAST_PATHS``) keeps the master's fast path; a word
    that names no fast path raises :class:`~orchestration.errors.OrchestrationError` naming it."""
    if value is None:
        value = os.environ.get(FAST_PATHS_VARIABLE, "")
    words = [w.strip() for w in value.split(",") if w.strip()]
    if not words or words in (["all"], ["1"]):
        return True
    if words in (["none"], ["0"]):
        return False
    unknown = [w for w in words if w not in FAST_PATHS]
    if unknown:
        raise OrchestrationError(f"{FAST_PATHS_VARIABLE}={value!r}: {unknown[0]!r} is not a fast path; give 'all', "
                                 f"'none' or a comma-separated list of {', '.join(FAST_PATHS)}")
    return "master" in words


def fmi_function(inst, name: str, fast: bool = True):
    """The FMI function ``name`` of an instance as the tick loop calls it, with the
    instance handle to pass it and whether it is the bare C function: ``(function, handle, bare)``.

    With ``fast``, where fmpy has loaded the library and logs no calls, the C function
    itself, declared with no argument types, returning the status for the loop to check.
    Otherwise fmpy's own wrapper of the instance (which logs the call and raises on a
    failed status)."""
    slave = inst.slave
    dll = getattr(slave, "dll", None)
    if fast and dll is not None and name in getattr(slave, "_functions", {}) and \
            getattr(slave, "fmiCallLogger", None) is None:
        lean = getattr(inst, "_lean_library", None)
        if lean is None:  # the library fmpy loaded (no second dlopen), its functions undeclared
            lean = inst._lean_library = ctypes.CDLL(dll._name, handle=dll._handle)
        fn = getattr(lean, name)
        fn.restype = ctypes.c_int  # fmi2Status
        return fn, ctypes.c_void_p(slave.component), True
    return getattr(slave, name), slave.component, False
