"""The Delay FMU's page and reference result: ``pmexo_fmu/components/delay/Delay.md`` and
``Delay_ref.csv`` (its equations, its ports from :mod:`pmexo_fmu.build.c_delay`, and a run of
``Delay2`` in fmpy on a reference input).

``python -m pmexo_fmu.docgen.delay_page [ROOT]`` builds ``Delay2`` into a temporary folder, runs
it and writes both files under ``ROOT`` (by default the checkout); the test suite checks that the
committed files match the code.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
from fmpy import simulate_fmu

from pmexo_fmu.build.c_delay import COUNTERS, PARAMETERS, build_delay_fmu

ROOT = Path(__file__).resolve().parents[2]
FOLDER = Path("pmexo_fmu") / "components" / "delay"
PAGE, CSV = FOLDER / "Delay.md", FOLDER / "Delay_ref.csv"
REFERENCE = {"stop": 0.1, "step": 0.001,
             "start": {"delay": 0.005, "jitter": 0.002, "seed": 1},
             "inputs": {"u1": lambda t: np.sin(2 * np.pi * 10 * t), "u2": lambda t: t}}
"""The reference run: Delay2, 5 ms ± 2 ms, a 10 Hz sine on ``u1`` and a ramp on ``u2``."""

EQUATIONS = """\
A sample of the inputs is sent at every communication point t_n, or, with a sample-and-hold
period T_h > 0, at the first communication point at or after each multiple of T_h from the
start. Sample i, sent at s_i with the values u(s_i), arrives at

  a_i = s_i + d + j_i,   j_i uniform in [−J, J]   (d = `delay`, J = `jitter`, J ≤ d),

where j_i comes from a seeded generator (splitmix64 from `seed`): the same seed gives the same
run on every platform. It is lost, and never arrives, with probability `loss_probability`
(a second stream of the same seed). With `drop_late` false the line is first in, first out:
a_i = max(a_i, a_{i−1}), so a sample that would overtake the one sent before it waits for it;
with `drop_late` true a sample that arrives after a newer one has been delivered is dropped
(`samples_dropped` counts them). The outputs at a communication point t are the values of the
newest sample that has arrived, a_i ≤ t; until the first arrives, the first sample sent (the
line starts full of the initial value, as a bus that has been running does; in initialization
mode the outputs are the inputs).

So with J = 0 and a delay of k communication steps, y(t_n) = u(t_{n−k}): the inputs shifted by
exactly k samples, and with d = 0 the outputs are the inputs (direct feedthrough: the model
description declares each y_k depending on its u_k). `delay` and `hold_period` must be whole
multiples of the communication step (else a sample could not arrive on a communication point):
the first step that shows otherwise is discarded with a message naming the parameter, its
value and the step. A parameter outside its range (a negative or non-finite time, a loss
probability outside [0, 1)) is refused at the call, and J > d at the end of initialization.
The channel count N is fixed per build (FMI 2.0 has no arrays): `DelayN` carries
`u1`..`uN` and `y1`..`yN`."""


def port_table() -> str:
    rows = ["| name | causality | type | unit | start | meaning |", "|---|---|---|---|---|---|",
            "| `u1`..`uN` | input | Real | its channel's, or none | 0 | the values sent, one channel each |",
            "| `y1`..`yN` | output | Real | its channel's, or none | | the newest sample arrived — depends "
            "directly on its `u` |"]
    for name, ptype, start, unit, description in PARAMETERS:
        rows.append(f"| `{name}` | parameter | {ptype} | {unit or '-'} | {str(start).lower()} | {description} |")
    for name, description in COUNTERS:
        rows.append(f"| `{name}` | output | Integer | - | | {description} |")
    return "\n".join(rows)


def document() -> str:
    starts = ", ".join(f"`{k}` = {v!r}" for k, v in REFERENCE["start"].items())
    return f"""# Delay

A transport delay with jitter, sample-and-hold and packet loss on N real channels: the bus
between sensors, controller and valves (CAN, EtherCAT, a DAQ card) as an FMU any master can put
on a connection.

FMI 2.0 co-simulation source FMU in C (C99 and libm, no Python), built by
`pmexo_fmu.build.c_delay.build_delay_fmu(N, folder)` as `DelayN.fmu` (model identifier `DelayN`;
with `units=`, one SI unit a channel, each channel's ports declare it and the FMU is
`DelayN_<digest of the units>`: the scenarios' buses are built so, in the units of the inputs they
drive)
with its sources (`delay_fmu.c`, `pmexo_fmi2.h`, `pmexo_fmi2_common.h` and the generated
`delay_model.h`), the linux64
binary of the machine's C compiler and a win64 one where mingw-w64 is installed. Every call out
of the calling sequence, an unknown value reference, a non-finite input and a parameter outside
its range is refused at the call with fmi2Error and a message naming the FMU, the instance, the
variable, the time and the value; a freed instance is recognised. It cannot get or set its state.

## Equations

{EQUATIONS}

## Ports

{port_table()}

## Reference result

[`Delay_ref.csv`](Delay_ref.csv): `Delay2` in fmpy's `simulate_fmu` to {REFERENCE['stop']:g} s with
communication step {REFERENCE['step']:g} s, parameters {starts}, `u1` a 10 Hz sine and `u2` = t
(fmpy sets each input at the start of a step and records the outputs at its end). The test suite
re-runs it.
"""


def reference_result(fmu: str) -> np.ndarray:
    t = np.arange(0.0, REFERENCE["stop"] + REFERENCE["step"] / 2, REFERENCE["step"])
    inp = np.zeros(len(t), dtype=[("time", float), ("u1", float), ("u2", float)])
    inp["time"] = t
    for k, f in REFERENCE["inputs"].items():
        inp[k] = f(t)
    return simulate_fmu(fmu, stop_time=REFERENCE["stop"], step_size=REFERENCE["step"], input=inp,
                        start_values=REFERENCE["start"], output=["y1", "y2"])


def write(root: Path, fmu: str) -> None:
    (root / PAGE).write_text(document())
    result = reference_result(fmu)
    with open(root / CSV, "w") as fh:
        fh.write(",".join(result.dtype.names) + "\n")
        for row in result:
            fh.write(",".join(repr(float(v)) for v in row) + "\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pmexo_fmu.docgen.delay_page", description=__doc__.split("\n")[0])
    ap.add_argument("root", nargs="?", default=str(ROOT), help="the checkout to write into (default: this one)")
    root = Path(ap.parse_args(argv).root)
    with tempfile.TemporaryDirectory() as tmp:
        write(root, str(build_delay_fmu(2, tmp)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
