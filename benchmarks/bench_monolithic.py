"""Wall time of the monolithic engine on 10 s of the ``gait`` scenario.

Run: ``python benchmarks/bench_monolithic.py``. Prints the best of ``--repeat``
runs for each integrator setting and the ratios between them, all measured in
this one run. Not a test: nothing here gates CI.
"""

from __future__ import annotations

from common import arguments, best_of, wall

from pmexo_fmu.engines.monolithic import run_monolithic
from pmexo_fmu.system.scenarios import build


def main() -> None:
    args = arguments(__doc__)
    setup = build("gait", stop_time=args.stop_time)
    cases = {
        "rk4, 1 ms": lambda: run_monolithic(setup, step=1e-3),
        "rk4, 0.5 ms": lambda: run_monolithic(setup, step=5e-4),
        "solve_ivp DOP853, rtol 1e-10": lambda: run_monolithic(setup, integrator="solve_ivp", rtol=1e-10),
    }
    results = {name: best_of(args.repeat, lambda fn=fn: wall(fn)) for name, fn in cases.items()}
    base = results["rk4, 1 ms"]
    print(f"monolithic engine, gait scenario, {args.stop_time:g} s simulated, best of {args.repeat}")
    for name, seconds in results.items():
        print(f"  {name:32s} {seconds:7.3f} s wall   real-time factor {args.stop_time / seconds:7.1f}   "
              f"x{seconds / base:5.2f} of rk4 1 ms")


if __name__ == "__main__":
    main()
