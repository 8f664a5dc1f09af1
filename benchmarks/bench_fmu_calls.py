"""Per-call cost of fmi2SetReal / fmi2DoStep / fmi2GetReal on every pmexo FMU, as the master calls them.

Run: ``python benchmarks/bench_fmu_calls.py``. Builds the FMUs into a temporary
folder, then, on one instance of each FMU, times ``-n`` calls of each kind the way
the orchestrator makes them: the bare C function on preallocated ctypes arrays
(no fmpy wrapper): setReal of all inputs at once, doStep of the FMU's default step,
getReal of all outputs at once (read again: computed once, then taken as they are),
and the cycle of a co-simulation step, the three in a row (the get after the set
computes the feedthrough outputs). Best of ``--repeat`` rounds.

Each FMU is measured twice in this one run, on two instances side by side:

- ``loader``: through the FMU's own binary, the loader, which takes these three
  calls straight to the slave's methods (docs/using-fmus.md);
- ``pythonfmu``: through pythonfmu's library beside it, as a host that loads that
  library itself would: pythonfmu's generic call machinery for every call.

The last row is a trivial pythonfmu FMU (4 inputs, 4 outputs, methods that do
nothing, pythonfmu's library alone): the cost of a call through pythonfmu's C++
layer and ctypes with no model code.

Then the C controller, SlidingModeControllerC (the same law in C, its own binary, no
Python), beside the Python controller through its loader, with the ratio of their cycles.
Not a test.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import tempfile
import time

from common import bare_calls, write_json
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
from pythonfmu.builder import FmuBuilder

from orchestration.fmi import unzipped
from pmexo_fmu.build.c_controller import MODEL_NAME as C_CONTROLLER
from pmexo_fmu.build.fmu_set import build_fmus
from pmexo_fmu.components import FMU_CLASSES, fmu_class

TRIVIAL = """
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class Trivial(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, causality in [(f"u{i}", Fmi2Causality.input) for i in range(4)] + \\
                [(f"y{i}", Fmi2Causality.output) for i in range(4)]:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=causality))

    def get_real(self, vrs):
        return [0.0] * len(vrs)

    def set_real(self, vrs, values):
        pass

    def do_step(self, current_time, step_size):
        return True
"""


class Bare:
    """One instance, called through undeclared C functions with C arguments (as the master does)."""

    def __init__(self, fmu: str, name: str, library: str | None):
        md = read_model_description(fmu)
        folder = unzipped(fmu)
        path = None if library is None else os.path.join(folder, "binaries", "linux64", library)
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                               instanceName=name, libraryPath=path)
        self.slave.instantiate()
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        self.slave.exitInitializationMode()
        self.set, self.get, self.step, self.c = bare_calls(self.slave)
        self.vr = {v.name: v.valueReference for v in md.modelVariables}

    def close(self) -> None:
        self.slave.terminate()
        self.slave.freeInstance()


def measure(inst: Bare, ins: list[str], outs: list[str], h: float, n: int, repeat: int) -> list[float]:
    """µs per call: setReal all, doStep, getReal all, the three."""
    vin = (ctypes.c_uint * max(1, len(ins)))(*(inst.vr[x] for x in ins))
    vout = (ctypes.c_uint * len(outs))(*(inst.vr[x] for x in outs))
    nin, nout = ctypes.c_size_t(len(ins)), ctypes.c_size_t(len(outs))
    values = (ctypes.c_double * max(1, len(ins)))(*([0.1] * len(ins)))
    got = (ctypes.c_double * len(outs))()
    c, set_, get, step = inst.c, inst.set, inst.get, inst.step
    hh, clock = ctypes.c_double(h), [0.0]

    def do_set():
        set_(c, vin, nin, values)

    def do_step():
        step(c, ctypes.c_double(clock[0]), hh, 1)
        clock[0] += h

    def do_get():
        get(c, vout, nout, got)

    def cycle():
        if ins:
            set_(c, vin, nin, values)
        do_step()
        get(c, vout, nout, got)

    def timed(fn):
        best = float("inf")
        for _ in range(repeat):
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            best = min(best, (time.perf_counter() - t0) / n * 1e6)
        return best

    return [timed(do_set) if ins else float("nan"), timed(do_step), timed(do_get), timed(cycle)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("-n", type=int, default=2000, help="calls per round")
    ap.add_argument("--repeat", type=int, default=5, help="rounds; the best counts")
    ap.add_argument("--json", help="also write the us per call (loader and pythonfmu's library, by FMU) to this file")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        build_fmus(tmp)
        with open(f"{tmp}/Trivial.py", "w") as fh:
            fh.write(TRIVIAL)
        FmuBuilder.build_FMU(f"{tmp}/Trivial.py", dest=tmp)
        cols = ("setReal", "doStep", "getReal", "cycle")
        print(f"{'':24s} {'':>3s} {'':>3s}  {'loader (us per call)':^31s}  {'pythonfmu (us per call)':^31s}"
              f"  {'cycle':>6s}")
        print(f"{'FMU':24s} {'in':>3s} {'out':>3s}  " + " ".join(f"{c:>7s}" for c in cols) + "  "
              + " ".join(f"{c:>7s}" for c in cols) + f"  {'ratio':>6s}")
        results, table = {}, {}
        for name in [*FMU_CLASSES, "Trivial"]:
            if name == "Trivial":
                ins, outs, h = [f"u{i}" for i in range(4)], [f"y{i}" for i in range(4)], 1e-3
            else:
                cls = fmu_class(name)
                ins = [p.name for p in cls.PORTS if p.causality == "input"]
                outs = [p.name for p in cls.PORTS if p.causality == "output"]
                h = cls.DEFAULT_STEP
            fmu = f"{tmp}/{name}.fmu"
            plain = Bare(fmu, f"{name}-pythonfmu", "libpythonfmu-export.so" if name != "Trivial" else None)
            loader = Bare(fmu, f"{name}-loader", None) if name != "Trivial" else None
            try:
                p = measure(plain, ins, outs, h, args.n, args.repeat)
                d = measure(loader, ins, outs, h, args.n, args.repeat) if loader else [float("nan")] * 4
            finally:
                plain.close()
                if loader:
                    loader.close()
            print(f"{name:24s} {len(ins):3d} {len(outs):3d}  " + " ".join(f"{x:7.2f}" for x in d) + "  "
                  + " ".join(f"{x:7.2f}" for x in p) + f"  {d[3] / p[3]:6.2f}")
            results[name] = d
            table[name] = {"loader": dict(zip(cols, d)), "pythonfmu": dict(zip(cols, p))}
        cls = fmu_class("SlidingModeController")  # the C controller has the same ports
        ins = [p.name for p in cls.PORTS if p.causality == "input"]
        outs = [p.name for p in cls.PORTS if p.causality == "output"]
        native = Bare(f"{tmp}/{C_CONTROLLER}.fmu", f"{C_CONTROLLER}-c", None)
        try:
            c = measure(native, ins, outs, cls.DEFAULT_STEP, args.n, args.repeat)
        finally:
            native.close()
        py = results["SlidingModeController"]
        print()
        print(f"{'the controller in C and in Python':40s}  " + " ".join(f"{x:>7s}" for x in cols) + "  (us per call)")
        print(f"{'SlidingModeController (Python, loader)':40s}  " + " ".join(f"{x:7.2f}" for x in py))
        print(f"{C_CONTROLLER + ' (C, no Python)':40s}  " + " ".join(f"{x:7.2f}" for x in c))
        print(f"cycle (setReal + doStep + getReal): the C controller takes {c[3] / py[3]:.3f} of the Python one's time "
              f"({py[3] / c[3]:.0f}x faster)")
        table[C_CONTROLLER] = {"c": dict(zip(cols, c))}
        write_json(args.json, {"n": args.n, "repeat": args.repeat, "us_per_call": table})


if __name__ == "__main__":
    main()
