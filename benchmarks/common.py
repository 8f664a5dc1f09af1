"""Shared helpers of the benchmark scripts (run as ``python benchmarks/NAME.py``)."""

from __future__ import annotations

import argparse
import json
import ctypes
import time


def arguments(doc: str, stop_time: float = 10.0, repeat: int = 3) -> argparse.Namespace:
    """The usual ``--stop-time``, ``--repeat`` and ``--json`` options, with the script's docstring as help."""
    ap = argparse.ArgumentParser(description=doc)
    ap.add_argument("--stop-time", type=float, default=stop_time, help="simulated time, s")
    ap.add_argument("--repeat", type=int, default=repeat, help="runs of each case; the best counts")
    ap.add_argument("--json", help="also write the measured values to this file (the docs cite them through "
                                   "python -m pmexo_fmu.docgen.figures)")
    return ap.parse_args()


def write_json(path: str | None, values: dict) -> None:
    """``values`` into ``path`` (nothing if None)."""
    if path:
        with open(path, "w") as fh:
            json.dump(values, fh, indent=1)


def wall(fn) -> float:
    """Wall-clock seconds of one call."""
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def best_of(n: int, seconds) -> float:
    """The smallest of ``n`` calls of ``seconds()``, which returns a duration in s."""
    return min(seconds() for _ in range(n))


def best_in_turn(n: int, cases) -> list[float]:
    """The smallest of ``n`` calls of each of ``cases`` (each returns a duration in s),
    called in turn: one call of every case per round."""
    best = [float("inf")] * len(cases)
    for _ in range(n):
        for i, seconds in enumerate(cases):
            best[i] = min(best[i], seconds())
    return best


def bare_calls(slave):
    """``(fmi2SetReal, fmi2GetReal, fmi2DoStep, handle)`` of an fmpy instance, called as the
    orchestrator calls them (``orchestration.bare_calls.fmi_function``): undeclared functions of
    the library fmpy loaded, taking C values (arrays, ``c_size_t`` counts, ``c_double`` times)."""
    lib = ctypes.CDLL(slave.dll._name, handle=slave.dll._handle)
    return lib.fmi2SetReal, lib.fmi2GetReal, lib.fmi2DoStep, ctypes.c_void_p(slave.component)
