"""Per-call cost of fmi2SetReal / fmi2DoStep / fmi2GetReal on every pmexo FMU, through fmpy.

Run: ``python benchmarks/bench_fmu_calls.py``. Builds the FMUs into a temporary
folder, then times N calls of each kind on one instance of each FMU: setReal of
all inputs at once (and of one), doStep of the FMU's default step, getReal of all
outputs at once (after an input change, so that feedthrough outputs recompute).
The last row is a trivial pythonfmu FMU (4 inputs, 4 outputs, methods that do
nothing): the cost of an FMI call through pythonfmu's C++ layer and fmpy alone,
the floor under every other row. All figures come from this one run. Not a test.
"""

from __future__ import annotations

import argparse
import tempfile
import time

from pythonfmu.builder import FmuBuilder

from pmexo_fmu.fmu_build import build_fmus
from orchestration.fmi import FmuInstance
from pmexo_fmu.fmus import FMU_CLASSES, fmu_class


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


class _TrivialSpec:
    PORTS = ()
    DEFAULT_STEP = 1.0e-3


def per_call_us(fn, n):
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("-n", type=int, default=3000, help="calls per measurement")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        build_fmus(tmp)
        with open(f"{tmp}/Trivial.py", "w") as fh:
            fh.write(TRIVIAL)
        FmuBuilder.build_FMU(f"{tmp}/Trivial.py", dest=tmp)
        print(f"{'FMU':24s} {'inputs':>6s} {'outputs':>7s} {'setReal all':>12s} {'setReal 1':>10s} "
              f"{'doStep':>8s} {'getReal all':>12s} {'set+step+get':>13s}   (us per call)")
        for name in [*FMU_CLASSES, "Trivial"]:
            if name == "Trivial":
                cls = _TrivialSpec
                ins, outs = [f"u{i}" for i in range(4)], [f"y{i}" for i in range(4)]
            else:
                cls = fmu_class(name)
                ins = [p.name for p in cls.PORTS if p.causality == "input"]
                outs = [p.name for p in cls.PORTS if p.causality == "output"]
            with FmuInstance(f"{tmp}/{name}.fmu", name.lower()) as inst:
                inst.setup(0.0)
                inst.enter_initialization()
                inst.exit_initialization()
                vin, vout = inst.vrs(ins), inst.vrs(outs)
                vals = [0.1] * len(vin)
                h = cls.DEFAULT_STEP
                clock = {"t": 0.0}

                def step():
                    inst.slave.doStep(clock["t"], h)
                    clock["t"] += h

                def cycle():
                    if vin:
                        inst.slave.setReal(vin, vals)
                    step()
                    inst.slave.getReal(vout)

                s_all = per_call_us(lambda: inst.slave.setReal(vin, vals), args.n) if vin else float("nan")
                s_one = per_call_us(lambda: inst.slave.setReal(vin[:1], vals[:1]), args.n) if vin else float("nan")
                d = per_call_us(step, args.n)

                def get_after_set():
                    if vin:
                        inst.slave.setReal(vin[:1], vals[:1])
                    inst.slave.getReal(vout)

                g = per_call_us(get_after_set, args.n) - (s_one if vin else 0.0)
                c = per_call_us(cycle, args.n)
            print(f"{name:24s} {len(ins):6d} {len(outs):7d} {s_all:12.1f} {s_one:10.1f} {d:8.1f} {g:12.1f} {c:13.1f}")


if __name__ == "__main__":
    main()
