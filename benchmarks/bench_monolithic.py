"""Wall time of the monolithic engine on 10 s of the ``gait`` scenario.

Run: ``python benchmarks/bench_monolithic.py``. Prints the best of ``--repeat``
runs for each integrator setting and the ratios between them, all measured in
this one run. Not a test: nothing here gates CI.
"""

from __future__ import annotations

import argparse
import time

from pmexo_fmu.monolithic import run_monolithic
from pmexo_fmu.scenarios import build


def best_of(n, fn):
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--stop-time", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    setup = build("gait", stop_time=args.stop_time)
    cases = {
        "rk4, 1 ms": lambda: run_monolithic(setup, step=1e-3),
        "rk4, 0.5 ms": lambda: run_monolithic(setup, step=5e-4),
        "solve_ivp DOP853, rtol 1e-10": lambda: run_monolithic(setup, integrator="solve_ivp", rtol=1e-10),
    }
    results = {name: best_of(args.repeat, fn) for name, fn in cases.items()}
    base = results["rk4, 1 ms"]
    print(f"monolithic engine, gait scenario, {args.stop_time:g} s simulated, best of {args.repeat}")
    for name, wall in results.items():
        print(f"  {name:32s} {wall:7.3f} s wall   real-time factor {args.stop_time / wall:7.1f}   "
              f"x{wall / base:5.2f} of rk4 1 ms")


if __name__ == "__main__":
    main()
