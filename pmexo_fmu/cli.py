"""The ``pmexo`` command."""

from __future__ import annotations

import argparse
import json
import os
import sys

from .errors import PmexoError, SimulationError


def _parse_sets(items: list[str]) -> dict[str, str]:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise PmexoError(f"--set expects KEY=VALUE, got {item!r}")
        out[key.strip()] = value.strip()
    return out


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not v > 0.0 or v != v or v == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return v


def _validate(paths: list[str]) -> int:
    from .validate import validate

    if not paths:
        folder = "fmus"
        paths = sorted(os.path.join(folder, f) for f in os.listdir(folder)) if os.path.isdir(folder) else []
        paths = [p for p in paths if p.endswith(".fmu")]
        if not paths:
            raise PmexoError("no FMUs given and none in fmus/; run 'pmexo build' first")
    total = 0
    for path in paths:
        problems = validate(path)
        total += len(problems)
        print(f"{path}: {'ok' if not problems else f'{len(problems)} problem(s)'}")
        for p in problems:
            print(f"  - {p}")
    return min(total, 125)


def main(argv: list[str] | None = None) -> int:
    from .runner import ENGINES
    from .scenarios import SCENARIOS

    ap = argparse.ArgumentParser(
        prog="pmexo",
        description="Simulate the pneumatic-muscle knee exoskeleton and its MIMO sliding-mode controller.",
    )
    sub = ap.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="run a scenario and write results.csv, summary.json and a figure")
    run.add_argument("scenario", help=f"one of: {', '.join(SCENARIOS)}")
    run.add_argument("--engine", choices=ENGINES, default="monolithic",
                     help="simulation engine (default: monolithic)")
    run.add_argument("--out", help="output directory (default: results/SCENARIO)")
    run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                     help="scenario parameter (repeatable); see 'pmexo scenarios'")
    run.add_argument("--stop-time", type=_positive_float, help="simulated time, s (overrides the scenario's)")
    run.add_argument("--integrator", choices=("rk4", "solve_ivp"), default="rk4",
                     help="plant integrator of the monolithic engine (default: rk4)")
    run.add_argument("--step", type=_positive_float, default=1.0e-3,
                     help="RK4 step, s; must divide the controller period (default: 0.001)")
    run.add_argument("--no-figure", action="store_true", help="do not draw tracking.png")

    sc = sub.add_parser("scenarios", help="list the scenarios and their parameters")
    sc.add_argument("name", nargs="?", help="show one scenario only")

    bd = sub.add_parser("build", help="build the FMUs (FMI 2.0 co-simulation) into a directory")
    bd.add_argument("--out", default="fmus", help="output directory (default: fmus)")
    bd.add_argument("names", nargs="*", help="FMUs to build (default: all)")

    va = sub.add_parser("validate", help="validate FMUs: fmpy's checks plus units, dependencies, ranges")
    va.add_argument("fmus", nargs="*", help="FMU files (default: every .fmu in fmus/)")

    args = ap.parse_args(argv)
    try:
        if args.command == "build":
            from .build import build_fmus

            for path in build_fmus(args.out, args.names or None):
                print(f"built {path}")
            return 0
        if args.command == "validate":
            return _validate(args.fmus)
        if args.command == "scenarios":
            from .scenarios import describe

            names = [args.name] if args.name else list(SCENARIOS)
            for n in names:
                if n not in SCENARIOS:
                    raise PmexoError(f"unknown scenario {n!r}; choose one of {sorted(SCENARIOS)}")
                print(describe(n))
                print()
            return 0
        from .runner import run_scenario

        out = args.out or os.path.join("results", args.scenario)
        summary = run_scenario(
            args.scenario, out, _parse_sets(args.set), args.stop_time, args.engine,
            args.integrator, args.step, figure=not args.no_figure, progress=True,
        )
    except SimulationError as exc:
        print(f"pmexo: run failed: {exc}", file=sys.stderr)
        print(f"pmexo: what was recorded before the failure is in {out}/results.csv", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"\npmexo: interrupted; what was recorded is in {out}/results.csv", file=sys.stderr)
        return 130
    except PmexoError as exc:
        print(f"pmexo: error: {exc}", file=sys.stderr)
        return 2
    keys = ("scenario", "engine", "stop_time_s", "wall_time_s", "real_time_factor",
            "rms_error_deg", "max_error_deg", "rms_pressure_error_kpa")
    print(json.dumps({k: summary[k] for k in keys}, indent=2))
    for seg in summary.get("segments", []):
        extra = ""
        if "rise_time_s" in seg:
            extra = f", rise {seg['rise_time_s']:.2f} s, overshoot {seg['overshoot_kpa']:.2f} kPa"
        print(f"  {seg['start_s']:6.1f}-{seg['end_s']:6.1f} s at {seg['p0_kpa']:5.0f} kPa: "
              f"RMS {seg['rms_error_deg']:.3f} deg, max {seg['max_error_deg']:.3f} deg{extra}")
    print(f"wrote {out}/results.csv, {out}/summary.json" + ("" if args.no_figure else f", {out}/tracking.png"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
