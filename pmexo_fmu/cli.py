"""The ``pmexo`` command."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import warnings

from orchestration.errors import CosimError, SimulationError
from orchestration.master import ALGORITHMS, MAX_TICKS
from orchestration.ssp import export_ssp
from orchestration.system import check_system

from .beyond import assist_study, integral_study
from .converge import run_study
from .cosim import StepSizes, scenario_system
from .crosscheck import crosscheck
from .errors import PmexoError
from .fmu_build import BuildWarning, build_fmus, ensure_fmus
from .monolithic import INTEGRATORS
from .reproduce import READINGS, reproduce
from .rundir import Interrupted, StopRequest
from .runner import ENGINES, USER_ERRORS, run_scenario, run_ssp
from .scenarios import SCENARIOS, build, describe
from .sweep import parse_grid, sweep
from .validate import validate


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
    if not (v > 0.0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return v


def _ms(text: str) -> float:
    return _positive_float(text) / 1e3


def _add_scenario_args(p) -> None:
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="scenario parameter (repeatable); see 'pmexo scenarios'")
    p.add_argument("--stop-time", type=_positive_float, help="simulated time, s (overrides the scenario's)")


def _add_cosim_args(p) -> None:
    g = p.add_argument_group("co-simulation")
    g.add_argument("--algorithm", choices=tuple(ALGORITHMS), default="gauss-seidel",
                   help="exchange: dependency-ordered (default) or libcosim's Jacobi")
    g.add_argument("--pneumatics-step", type=_ms, metavar="MS", help="ValveFlow, MusclePressure step, ms (1)")
    g.add_argument("--mechanics-step", type=_ms, metavar="MS", help="MuscleForce, KneeLoad, HumanTorque step, ms (1)")
    g.add_argument("--fmu-dir", default="fmus", help="where the FMUs are (built there if missing): fmus/")


def _add_batch_args(p) -> None:
    p.add_argument("--jobs", type=int, help="local worker processes (default: all cores)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run on this Dask cluster instead")
    p.add_argument("--fmu-dir", default="fmus")


def _batch_progress(outcome, done, total):
    mark = "ok" if outcome.status == "ok" else f"FAILED: {outcome.error}"
    print(f"  [{done}/{total}] {outcome.name} ({outcome.wall_time_s:.1f} s) {mark}", file=sys.stderr)


def _steps(args):

    d = StepSizes()
    return StepSizes(args.pneumatics_step or d.pneumatics, args.mechanics_step or d.mechanics)


def _print_summary(summary: dict, out: str, figure: bool) -> None:
    keys = ("scenario", "system", "engine", "algorithm", "stop_time_s", "wall_time_s", "real_time_factor",
            "rms_error_deg", "max_error_deg", "rms_pressure_error_kpa")
    print(json.dumps({k: summary[k] for k in keys if k in summary}, indent=2))
    for seg in summary.get("segments", []):
        extra = ""
        if "rise_time_s" in seg:
            extra = f", rise {seg['rise_time_s']:.2f} s, overshoot {seg['overshoot_kpa']:.2f} kPa"
        print(f"  {seg['start_s']:6.1f}-{seg['end_s']:6.1f} s at {seg['p0_kpa']:5.0f} kPa: "
              f"RMS {seg['rms_error_deg']:.3f} deg, max {seg['max_error_deg']:.3f} deg{extra}")
    for w in summary.get("warnings", []):
        print(f"  warning: {w}")
    files = ", ".join(f"{out}/{f}" for f in summary.get("files", {}).values())
    print(f"wrote {files}, {out}/summary.json")


def _validate(paths: list[str]) -> int:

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

    ap = argparse.ArgumentParser(
        prog="pmexo",
        description="Co-simulate the pneumatic-muscle knee exoskeleton and its MIMO sliding-mode controller.",
    )
    ap.add_argument("--debug", action="store_true", help="show the Python traceback of an error")
    sub = ap.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="run a scenario (or an SSP system) and write results.csv, summary.json, a figure")
    run.add_argument("scenario", nargs="?", help=f"one of: {', '.join(SCENARIOS)}")
    run.add_argument("--ssp", metavar="FILE", help="run any SSP system (.ssp, .ssd or folder) instead of a scenario")
    run.add_argument("--engine", choices=ENGINES, default="cosim",
                     help="cosim: the FMUs with the co-simulation master (default); monolithic: one ODE")
    run.add_argument("--out", help="output directory (default: results/SCENARIO)")
    _add_scenario_args(run)
    _add_cosim_args(run)
    run.add_argument("--max-ticks", type=int, default=MAX_TICKS, metavar="N",
                     help=f"refuse a co-simulation of more base steps than this before it starts ({MAX_TICKS:.0e})")
    g = run.add_argument_group("monolithic engine")
    g.add_argument("--integrator", choices=INTEGRATORS, help="plant integrator (rk4)")
    g.add_argument("--step", type=_positive_float,
                   help="RK4 step, s (monolithic; must divide the controller period, and with sensors=realistic "
                        "the 1 ms sensing period; 0.001); with --ssp: the base step of an SSP that gives none")
    run.add_argument("--no-figure", action="store_true", help="do not draw tracking.png")

    sc = sub.add_parser("scenarios", help="list the scenarios and their parameters")
    sc.add_argument("name", nargs="?", help="show one scenario only")

    bd = sub.add_parser("build", help="build the FMUs (FMI 2.0 co-simulation) into a directory")
    bd.add_argument("--out", default="fmus", help="output directory (default: fmus)")
    bd.add_argument("names", nargs="*", help="FMUs to build (default: all)")

    va = sub.add_parser("validate", help="validate FMUs: fmpy's checks plus units, dependencies, ranges")
    va.add_argument("fmus", nargs="*", help="FMU files (default: every .fmu in fmus/)")

    ex = sub.add_parser("export-ssp", help="write a scenario's system as a self-contained .ssp archive")
    ex.add_argument("scenario", help=f"one of: {', '.join(SCENARIOS)}")
    ex.add_argument("--out", required=True, metavar="FILE.ssp")
    _add_scenario_args(ex)
    _add_cosim_args(ex)

    cv = sub.add_parser("converge", help="step-size study of the co-simulation against the monolithic engine")
    cv.add_argument("scenario", help=f"one of: {', '.join(SCENARIOS)}")
    cv.add_argument("--out", help="output directory (default: results/converge-SCENARIO)")
    _add_scenario_args(cv)
    cv.add_argument("--tolerance", type=_positive_float, default=0.1,
                    help="knee-angle RMS difference to stay under, deg (0.1)")
    cv.add_argument("--steps", default="0.25,0.5,1,2,5", help="step sizes to try, ms (0.25,0.5,1,2,5)")
    cv.add_argument("--window", metavar="START:END", help="compare only over this time window, s")
    cv.add_argument("--algorithm", choices=tuple(ALGORITHMS), default="gauss-seidel",
                    help="exchange of the co-simulation under study (gauss-seidel)")
    cv.add_argument("--fmu-dir", default="fmus")

    xc = sub.add_parser("crosscheck", help="run a scenario's exported SSP in libcosim and in this master; compare")
    xc.add_argument("scenario", help=f"one of: {', '.join(SCENARIOS)}")
    xc.add_argument("--out", help="output directory (default: results/crosscheck-SCENARIO)")
    _add_scenario_args(xc)
    xc.add_argument("--fmu-dir", default="fmus")

    sw = sub.add_parser("sweep", help="run a scenario over the cartesian product of parameter values")
    sw.add_argument("scenario", help=f"one of: {', '.join(SCENARIOS)}")
    sw.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...", help="repeatable")
    sw.add_argument("--out", help="output directory (default: results/sweep-SCENARIO)")
    _add_scenario_args(sw)
    _add_batch_args(sw)
    sw.add_argument("--engine", choices=ENGINES, default="cosim")

    rp = sub.add_parser("reproduce", help="run the paper's experiments (Fig 3-5): figures, report, trends")
    rp.add_argument("--out", default=os.path.join("results", "reproduce"), help="results/reproduce")
    rp.add_argument("--only", metavar="PREFIXES", help="run only these experiments, e.g. fig3,fig5")
    rp.add_argument("--stop-time", type=_positive_float, help="shorten every run (s), e.g. for a quick look")
    rp.add_argument("--readings", metavar="NAMES", default=",".join(READINGS),
                    help=f"model readings to judge every trend under (default: all of {','.join(READINGS)})")
    _add_batch_args(rp)

    st = sub.add_parser("study", help="beyond the paper: 'integral' (the integral surface after a release) or "
                                      "'assist' (the gait-assessment module against the fixed set point)")
    st.add_argument("name", choices=("integral", "assist"))
    st.add_argument("--out", help="results/study-NAME")
    st.add_argument("--engine", choices=("cosim", "monolithic"), default="cosim")
    st.add_argument("--fmu-dir", default="fmus")
    st.add_argument("--jobs", type=int, help="worker processes (default: all cores)")

    args = ap.parse_args(argv)
    default_show = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, BuildWarning):
            print(f"pmexo: warning: {message}", file=sys.stderr)
        else:
            default_show(message, category, filename, lineno, file, line)

    with warnings.catch_warnings():  # restores showwarning after the command
        warnings.showwarning = show
        return _main(args)


def _main(args) -> int:
    try:
        with StopRequest():
            return _run(args)
    except Interrupted as exc:
        out = getattr(args, "out", None)
        print(f"\npmexo: {exc}" + (f"; what was recorded is in {out}" if out else ""), file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("\npmexo: interrupted", file=sys.stderr)
        return 130
    except (*USER_ERRORS, OSError) as exc:
        if args.debug:
            raise
        if isinstance(exc, OSError):
            where = f" {exc.filename!r}" if exc.filename else ""
            print(f"pmexo: error: cannot use{where}: {exc.strerror or exc}", file=sys.stderr)
        else:
            print(f"pmexo: error: {exc}", file=sys.stderr)
        for note in getattr(exc, "__notes__", ()):
            print(f"pmexo:   {note}", file=sys.stderr)
        return 2


def _run(args) -> int:
    out = getattr(args, "out", None)
    try:
        if args.command == "build":

            for path in build_fmus(args.out, args.names or None):
                print(f"built {path}")
            return 0
        if args.command == "validate":
            return _validate(args.fmus)
        if args.command == "scenarios":

            names = [args.name] if args.name else list(SCENARIOS)
            for n in names:
                if n not in SCENARIOS:
                    raise PmexoError(f"unknown scenario {n!r}; choose one of {sorted(SCENARIOS)}")
                print(describe(n))
                print()
            return 0
        if args.command == "export-ssp":


            setup = build(args.scenario, _parse_sets(args.set), args.stop_time)
            ensure_fmus(args.fmu_dir)
            system = scenario_system(setup, args.fmu_dir, _steps(args))

            for w in check_system(system):
                print(f"warning: {w}", file=sys.stderr)
            print(f"wrote {export_ssp(system, args.out)}")
            return 0
        if args.command == "sweep":

            out = out or os.path.join("results", f"sweep-{args.scenario}")
            if args.jobs is not None and args.jobs < 1:
                raise PmexoError(f"--jobs {args.jobs} must be >= 1")
            outcomes = sweep(args.scenario, parse_grid(args.grid), out, _parse_sets(args.set), args.stop_time,
                             args.engine, args.jobs, args.scheduler, args.fmu_dir, _batch_progress)
            bad = [x for x in outcomes if x.status != "ok"]
            print(f"{len(outcomes) - len(bad)} of {len(outcomes)} runs ok; wrote {out}/sweep.csv, {out}/sweep.json")
            for x in outcomes:
                m = x.metrics
                if x.status == "ok":
                    print(f"  {x.name:40s} RMS {m['rms_error_deg']:.3f} deg, max {m['max_error_deg']:.3f} deg, "
                          f"pressure RMS {m['rms_pressure_error_kpa']:.2f} kPa")
                else:
                    print(f"  {x.name:40s} FAILED: {x.error}")
            return 1 if bad else 0
        if args.command == "study":
            out = args.out or os.path.join("results", f"study-{args.name}")
            fn = integral_study if args.name == "integral" else assist_study
            rep = fn(out, args.engine, args.fmu_dir, args.jobs)
            if args.name == "integral":
                print(f"paper's claim: {rep['verdict']['paper_claim']}")
            print(f"wrote {out}/{args.name}.md, {args.name}.json, {args.name}.png")
            return 0
        if args.command == "reproduce":

            if args.jobs is not None and args.jobs < 1:
                raise PmexoError(f"--jobs {args.jobs} must be >= 1")
            only = [s.strip() for s in args.only.split(",")] if args.only else None
            readings = [s.strip() for s in args.readings.split(",") if s.strip()]
            rep = reproduce(out, args.jobs, args.scheduler, args.fmu_dir, only, args.stop_time, _batch_progress,
                            readings)
            print(f"{rep['runs']} runs in {rep['wall_time_s']:.1f} s with {rep['jobs']} worker(s)")
            for t in rep["trends"]:
                print(f"  {t['verdict']:16s} {t['claim']}: {t['summary']}")
            for f in rep["failed"]:
                print(f"  FAILED {f['name']}: {f['error']}")
            print(f"wrote {out}/report.md, reproduce.json, runs.csv, figures")
            return 1 if rep["failed"] else 0
        if args.command == "crosscheck":

            out = out or os.path.join("results", f"crosscheck-{args.scenario}")
            crosscheck(args.scenario, out, _parse_sets(args.set), args.stop_time or 10.0, args.fmu_dir, verbose=True)
            print(f"wrote {out}/crosscheck.json, crosscheck.md, crosscheck.png")
            return 0
        if args.command == "converge":

            out = out or os.path.join("results", f"converge-{args.scenario}")
            try:
                steps = [float(s) / 1e3 for s in args.steps.split(",")]
                window = tuple(float(x) for x in args.window.split(":")) if args.window else None
            except ValueError:
                raise PmexoError("--steps takes comma-separated milliseconds, --window START:END seconds") from None
            if window is not None and (len(window) != 2 or not window[0] < window[1]):
                raise PmexoError(f"--window {args.window!r}: expected START:END with START < END")
            run_study(args.scenario, out, _parse_sets(args.set), args.stop_time or 10.0, steps, args.tolerance,
                      args.algorithm, args.fmu_dir, verbose=True, window=window)
            return 0
        # run

        if args.ssp:
            if args.scenario:
                raise PmexoError("give a scenario or --ssp FILE, not both")
            out = out or os.path.join("results", os.path.splitext(os.path.basename(args.ssp.rstrip("/")))[0])
            summary = run_ssp(args.ssp, out, args.stop_time, args.algorithm, figure=not args.no_figure,
                              progress=True, max_ticks=args.max_ticks, step=args.step)
        else:
            if not args.scenario:
                raise PmexoError("give a scenario (one of: " + ", ".join(SCENARIOS) + ") or --ssp FILE")
            if args.engine == "cosim" and (args.integrator or args.step):
                raise PmexoError("--integrator and --step apply to the monolithic engine; the co-simulation "
                                 "takes --pneumatics-step and --mechanics-step")
            out = out or os.path.join("results", args.scenario)
            summary = run_scenario(
                args.scenario, out, _parse_sets(args.set), args.stop_time, args.engine, args.integrator or "rk4",
                args.step or 1.0e-3, figure=not args.no_figure, progress=True, steps=_steps(args),
                algorithm=args.algorithm, fmu_dir=args.fmu_dir, max_ticks=args.max_ticks,
            )
    except (SimulationError, CosimError) as exc:
        if args.debug:
            raise
        print(f"pmexo: run failed: {exc}", file=sys.stderr)
        if out and args.command == "run":
            print(f"pmexo: what was recorded before the failure is in {out}/results.csv", file=sys.stderr)
        return 1
    _print_summary(summary, out, not args.no_figure)
    return 0


if __name__ == "__main__":
    sys.exit(main())
