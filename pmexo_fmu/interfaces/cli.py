"""The ``pmexo`` command.

Only what the parser needs is imported at start (the standard library and the
scenario names), so that ``pmexo --version`` and every ``--help`` answer at once;
each command imports its own modules (numpy, scipy, matplotlib, fmpy through them)
when it runs. The parser, whose option choices are the values of the modules that
use them, is :mod:`pmexo_fmu.interfaces.cli_parser`.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import sys
import warnings

from orchestration.errors import CosimError, OrchestrationError, SimulationError

from pmexo_fmu.errors import PmexoError
from pmexo_fmu.runs.folders import Interrupted, StopRequest, json_safe
from pmexo_fmu.interfaces.cli_parser import MAX_TICKS, step_seconds, parser
from pmexo_fmu.system.scenarios import SCENARIOS, build, parse_grid, resolve

USER_ERRORS = (PmexoError, OrchestrationError)
"""pmexo_fmu.runs.runner.USER_ERRORS"""


def _parse_sets(items: list[str]) -> dict[str, str]:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise PmexoError(f"--set expects KEY=VALUE, got {item!r}")
        key = key.strip()
        if key in out:
            raise PmexoError(f"--set {key} is given twice ({out[key]!r}, then {value.strip()!r}): give it once")
        out[key] = value.strip()
    return out


def _batch_progress(outcome, done, total):
    mark = "ok" if outcome.status == "ok" else f"FAILED: {outcome.error}"
    print(f"  [{done}/{total}] {outcome.name} ({outcome.wall_time_s:.1f} s) {mark}", file=sys.stderr)


def _steps(args):
    from pmexo_fmu.engines.cosim import StepSizes

    d = StepSizes()
    return StepSizes(args.pneumatics_step or d.pneumatics, args.mechanics_step or d.mechanics)


def _print_summary(summary: dict, out: str) -> None:
    what = summary.get("scenario") or summary.get("system")
    how = summary.get("engine", "")
    if summary.get("algorithm") and how == "cosim":
        how += f", {summary['algorithm']}"
    rtf = summary.get("real_time_factor")
    print(f"{what} ({how}): {summary.get('stop_time_s', 0):g} s simulated in {summary.get('wall_time_s', 0):.2f} s"
          + (f" ({rtf:.1f}x real time)" if rtf and math.isfinite(rtf) else ""))
    if "rms_error_deg" in summary:
        start = summary.get("metrics_start_s")
        since = f" from t = {start:g} s" if start else ""
        print(f"  knee angle error{since}: RMS {summary['rms_error_deg']:.3f} deg, max {summary['max_error_deg']:.3f} deg"
              + (f"; average pressure error RMS {summary['rms_pressure_error_kpa']:.2f} kPa"
                 if "rms_pressure_error_kpa" in summary else ""))
    if summary.get("too_short"):
        print("  knee angle error: none, the run recorded too little to measure (fewer than two rows)")
    for seg in summary.get("segments", []):
        if seg.get("too_short"):
            print(f"  {seg['start_s']:6.1f}-{seg['end_s']:6.1f} s at {seg['p0_kpa']:5.0f} kPa: too short to measure "
                  "(less than a controller period recorded)")
            continue
        extra = ""
        if "rise_time_s" in seg:
            extra = f", rise {seg['rise_time_s']:.2f} s, overshoot {seg['overshoot_kpa']:.2f} kPa"
        print(f"  {seg['start_s']:6.1f}-{seg['end_s']:6.1f} s at {seg['p0_kpa']:5.0f} kPa: "
              f"RMS {seg['rms_error_deg']:.3f} deg, max {seg['max_error_deg']:.3f} deg{extra}")
    _print_safety(summary)
    for w in summary.get("warnings", []):
        print(f"pmexo: warning: {w}", file=sys.stderr)
    files = ", ".join(f"{out}/{f}" for f in summary.get("files", {}).values())
    print(f"wrote {files}, {out}/summary.json")


def _print_safety(summary: dict) -> None:
    """The run's safety metrics (D27) in one line, and each bar it goes beyond as a line of its own."""
    if "valve_reversals_per_s" not in summary:
        return
    parts = []
    if summary.get("release_overshoot_deg") is not None:
        parts.append(f"{summary['release_overshoot_deg']:.1f} deg past the reference after a release, "
                     f"{summary['release_excess_speed_deg_s']:.0f} deg/s faster than it there "
                     f"(its peak: {summary['reference_peak_speed_deg_s']:.0f} deg/s)")
    elif summary.get("releases") == 0:
        parts.append("no release of the subject's torque")
    if "time_above_speed_limit_s" in summary:
        parts.append(f"{summary['time_above_speed_limit_s']:.2f} s above the reference's peak speed")
    valves = [f"{summary[k]:.1f} ({v})" for v in ("flexor", "extensor")
              if (k := f"{v}_valve_reversals_per_s") in summary]
    parts.append(f"valve reversals a second: {' and '.join(valves)}")
    print("  safety: " + "; ".join(parts))
    for w in summary.get("safety_warnings", []):
        print(f"  UNSAFE: {w}")


def _validate(args) -> int:
    from pmexo_fmu.build.validate import python_support, validate

    paths = args.fmus
    if not paths:
        from pmexo_fmu.build.fmu_build import default_fmu_dir

        folder = default_fmu_dir()
        paths = sorted(os.path.join(folder, f) for f in os.listdir(folder)) if os.path.isdir(folder) else []
        paths = [p for p in paths if p.endswith(".fmu")]
        if not paths:
            raise PmexoError(f"no FMUs given and none in {folder}; run 'pmexo build' first")
    missing = [p for p in paths if not os.path.exists(p)]
    if missing:  # bad input (exit 2), not an FMU with problems (exit 1 and up)
        raise PmexoError(f"no such FMU file: {', '.join(missing)}")
    total = 0
    args.result = {}
    for path in paths:
        problems = validate(path)
        args.result[path] = problems
        total += len(problems)
        support = python_support(path) if os.path.isfile(path) else None
        print(f"{path}: {'ok' if not problems else f'{len(problems)} problem(s)'}" + (f" ({support})" if support else ""))
        for p in problems:
            print(f"  - {p}")
    return min(total, 125)


def main(argv: list[str] | None = None) -> int:
    words = sys.argv[1:] if argv is None else list(argv)
    if "--version" in words and len(words) > 1:  # argparse would print it and exit 0 over the rest
        print(f"pmexo: error: --version takes no other argument (got {' '.join(w for w in words if w != '--version')})",
              file=sys.stderr)
        return 2
    args = parser().parse_args(argv)
    default_show = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        build = sys.modules.get("pmexo_fmu.build.fmu_build")  # a BuildWarning comes only from there
        ssp = sys.modules.get("orchestration.ssp")  # an SspWarning only from there
        if (build is not None and issubclass(category, build.BuildWarning)) or \
                (ssp is not None and issubclass(category, ssp.SspWarning)):
            print(f"pmexo: warning: {message}", file=sys.stderr)
        else:
            default_show(message, category, filename, lineno, file, line)

    with warnings.catch_warnings():  # restores showwarning after the command
        warnings.showwarning = show
        try:
            return _main(args)
        except BrokenPipeError:  # the reader went away (pmexo scenarios | head): stop quietly, as cat does
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            return 141


def _main(args) -> int:
    args.debug = getattr(args, "debug", False)
    args.quiet = getattr(args, "quiet", False)
    args.json = getattr(args, "json", False)
    stdout = sys.stdout
    try:
        with StopRequest():
            if args.quiet or args.json:  # the human-readable text goes nowhere
                sys.stdout = open(os.devnull, "w")
            try:
                code = _run(args)
            finally:
                if sys.stdout is not stdout:
                    sys.stdout.close()
                    sys.stdout = stdout
            if args.json and hasattr(args, "result"):
                print(json.dumps(json_safe(args.result), indent=2))
            return code
    except Interrupted as exc:
        out = getattr(args, "out", None) if args.command in _FOLDER_COMMANDS else None
        kept = out and any(os.path.isfile(os.path.join(out, f)) for f in ("summary.json", "study.json"))
        print(f"\npmexo: {exc}" + (f"; what was recorded is in {out}" if kept else
                                   "; nothing was written" if out else ""), file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("\npmexo: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        raise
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


def _refuse_unused(args) -> None:
    """Refuse, by name and with what to use instead, every option given that this command,
    engine or input would not use: nothing given is silently ignored."""
    given = lambda *names: [f"--{n.replace('_', '-')}" for n in names if getattr(args, n, None) not in (None, [], False)]
    refused = []  # (options, why and what instead)
    cmd = args.command
    if cmd == "run" and args.ssp and args.scenario:
        raise PmexoError(f"--ssp does not apply to 'pmexo run {args.scenario}': give a scenario or --ssp FILE, "
                         "not both")
    if cmd == "run" and args.ssp:
        refused += [
            ([f"--engine {args.engine}"] if args.engine != "cosim" else [],
             "another engine; an SSP system runs with the co-simulation engine"),
            (given("set"), "a scenario's parameters; an SSP system takes --start-values COMPONENT.VAR VALUE "
                           "(e.g. --start-values controller.lam 20)"),
            (given("pneumatics_step", "mechanics_step"),
             "a scenario's step groups; an SSP system's component steps are its own (export the scenario with "
             "them: pmexo export-ssp SCENARIO --pneumatics-step S --out FILE.ssp), --step sets its base step"),
            (given("fmu_dir"), "where a scenario's FMUs are; an SSP system carries its own"),
            (given("integrator"), "the monolithic engine's; an SSP system runs with the co-simulation engine"),
        ]
    elif cmd == "run":
        refused.append((given("start_values", "output_interval", "output_variables"),
                        "an SSP run's start values and recording; a scenario takes --set KEY=VALUE "
                        f"(see 'pmexo scenarios{' ' + args.scenario if args.scenario else ''}') and records "
                        "one row per controller sample"))
        if args.engine == "monolithic":
            refused.append((given("algorithm", "pneumatics_step", "mechanics_step", "fmu_dir", "max_ticks"),
                            "the co-simulation engine's; the monolithic engine takes --integrator and --step "
                            "(or drop --engine monolithic)"))
        else:
            refused.append((given("integrator", "step"), "the monolithic engine's; the co-simulation takes "
                                                         "--pneumatics-step and --mechanics-step"))
    elif cmd == "export-ssp":
        refused.append((given("algorithm"), "the exchange, which an SSP does not hold: choose it when the system "
                                            f"runs, pmexo run --ssp FILE.ssp --algorithm {args.algorithm}"))
    elif cmd in ("sweep", "study") and args.engine == "monolithic":
        refused.append((given("fmu_dir"), "where the co-simulation's FMUs are; the monolithic engine needs none"))
    if cmd == "study" and args.name != "latency":
        refused.append((given("readings"), "the model readings of 'pmexo study latency' (or 'pmexo reproduce')"))
    if cmd in ("sweep", "reproduce") and args.scheduler:
        refused.append((given("jobs"), "the local worker processes; with --scheduler the Dask cluster's workers "
                                       "run the tasks"))
    for options, why in refused:
        if options:
            what = f"{cmd} --ssp" if cmd == "run" and args.ssp else \
                f"{cmd} --engine {args.engine}" if getattr(args, "engine", "cosim") != "cosim" else \
                f"{cmd} {args.name}" if cmd == "study" else cmd
            raise PmexoError(f"{', '.join(options)} {'does' if len(options) == 1 else 'do'} not apply to "
                             f"'pmexo {what}': {'it sets' if len(options) == 1 else 'they set'} {why}")
    # the defaults of the options left out (None above: not given)
    if getattr(args, "algorithm", "") is None:
        args.algorithm = "gauss-seidel"
    if getattr(args, "max_ticks", "") is None:
        args.max_ticks = MAX_TICKS


def _run(args) -> int:
    _refuse_unused(args)
    out = getattr(args, "out", None)
    if out is not None and not out.strip():
        raise PmexoError(f"--out {out!r} names no folder or file: give a path, or leave --out out for the default")
    if args.command in ("run", "converge", "crosscheck") and getattr(args, "scenario", None) and \
            not getattr(args, "ssp", None):
        # the scenario and its values checked by the standard library alone: a bad name or value is
        # refused at once, before the engines' modules load
        build(args.scenario, _parse_sets(args.set), args.stop_time)
    elif args.command == "sweep":  # each value alone: a combination is checked per run
        for key, value in _parse_sets(args.set).items():
            resolve(args.scenario, {key: value})
        for key, values in parse_grid(args.grid or []).items():
            for value in values:
                resolve(args.scenario, {key: value})
    with StopRequest.immediate():  # the command's modules (scipy, matplotlib, fmpy: a second or two), before
        for module in _MODULES.get(args.command, ()):  # any FMU: Ctrl-C stops the import at once
            importlib.import_module(module)
        if getattr(args, "fmu_dir", "") is None:  # not given: the one rule of the CLI and the API
            args.fmu_dir = importlib.import_module("pmexo_fmu.build.fmu_build").default_fmu_dir()
    try:
        if args.command in _IMMEDIATE:  # no FMU is loaded: a stop signal ends them at once
            with StopRequest.immediate():
                return _COMMANDS[args.command](args)
        return _COMMANDS[args.command](args)
    except (SimulationError, CosimError) as exc:
        if args.debug:
            raise
        print(f"pmexo: run failed: {exc}", file=sys.stderr)
        folder = getattr(args, "run_folder", None)
        if folder and args.command == "run":
            print(f"pmexo: what was recorded before the failure is in {folder}/results.csv", file=sys.stderr)
        return 1


def _cmd_build(args) -> int:
    from pmexo_fmu.build.fmu_build import default_fmu_dir
    from pmexo_fmu.build.fmu_set import build_fmus

    paths = build_fmus(args.out or default_fmu_dir(), args.names or None,
                       log=None if args.json or args.quiet else print)
    for path in paths:
        print(f"built {path}")
    args.result = {"fmus": [str(p) for p in paths]}
    return 0


def _cmd_scenarios(args) -> int:
    from pmexo_fmu.system.scenarios import describe, scenario_info

    names = [args.name] if args.name else list(SCENARIOS)
    args.result = {n: scenario_info(n) for n in names}  # refuses an unknown name with the closest one
    for n in names:
        print(describe(n))
        print()
    return 0


def _cmd_export_ssp(args) -> int:
    from orchestration.ssp import export_ssp
    from orchestration.system import check_system

    from pmexo_fmu.engines.cosim import scenario_system
    from pmexo_fmu.build.fmu_set import ensure_fmus
    from pmexo_fmu.system.scenarios import build

    setup = build(args.scenario, _parse_sets(args.set), args.stop_time)
    say = None if args.quiet else (lambda m: print(f"pmexo: {m}", file=sys.stderr))
    ensure_fmus(args.fmu_dir, log=say)
    system = scenario_system(setup, args.fmu_dir, _steps(args), log=say)
    for w in check_system(system):
        print(f"pmexo: warning: {w}", file=sys.stderr)
    path = export_ssp(system, args.out)
    print(f"wrote {path}")
    args.result = {"ssp": str(path)}
    return 0


def _cmd_compare(args) -> int:
    from pmexo_fmu.runs.compare import compare, default_figure_path

    out = args.out
    signals = [x.strip() for x in args.signals.split(",") if x.strip()] if args.signals else None
    labels = [x.strip() for x in args.labels.split(",")] if args.labels else None
    rep = compare(args.runs, signals, labels, out or default_figure_path(args.runs[0]))
    _print_compare(rep)
    args.result = rep
    return 0


def _cmd_sweep(args) -> int:
    from pmexo_fmu.studies.sweep import sweep

    batch_progress = _batch_progress if not args.quiet and not args.json else None
    out = args.out or os.path.join("results", f"sweep-{args.scenario}")
    if args.jobs is not None and args.jobs < 1:
        raise PmexoError(f"--jobs {args.jobs} must be >= 1")
    outcomes = sweep(args.scenario, parse_grid(args.grid), out, _parse_sets(args.set), args.stop_time,
                     args.engine, args.jobs, args.scheduler, args.fmu_dir, batch_progress,
                     keep_series=args.keep_series, overwrite=args.overwrite, max_runs=args.max_runs)
    bad = [x for x in outcomes if x.status != "ok"]
    print(f"{len(outcomes) - len(bad)} of {len(outcomes)} runs ok; wrote {out}/sweep.csv, {out}/sweep.json"
          + (f", {out}/runs/" if args.keep_series else ""))
    for x in outcomes:
        m = x.metrics
        if x.status == "ok" and m.get("too_short"):
            print(f"  {x.name:40s} too short to measure (fewer than two rows)")
        elif x.status == "ok":
            print(f"  {x.name:40s} RMS {m['rms_error_deg']:.3f} deg, max {m['max_error_deg']:.3f} deg, "
                  f"pressure RMS {m['rms_pressure_error_kpa']:.2f} kPa")
        else:
            print(f"  {x.name:40s} FAILED: {x.error}")
    args.result = [{"name": x.name, "status": x.status, "overrides": x.overrides, "metrics": x.metrics,
                    "error": x.error} for x in outcomes]
    return 1 if bad else 0


def _cmd_study(args) -> int:
    from pmexo_fmu.studies.further import assist_study, integral_study
    from pmexo_fmu.studies.latency import latency_study

    out = args.out or os.path.join("results", f"study-{args.name}")
    fn = {"integral": integral_study, "assist": assist_study, "latency": latency_study}[args.name]
    if args.jobs is not None and args.jobs < 1:
        raise PmexoError(f"--jobs {args.jobs} must be >= 1")
    extra = {}
    if args.readings is not None:  # _refuse_unused refused it for the other studies
        extra["readings"] = [s.strip() for s in args.readings.split(",") if s.strip()]
    rep = fn(out, args.engine, args.fmu_dir, args.jobs, overwrite=args.overwrite,
             progress=_batch_progress if not args.quiet and not args.json else None, **extra)
    if args.name == "integral":
        print(f"paper's claim: {rep['verdict']['paper_claim']}")
    if args.name == "latency":
        for reading, by_bus in rep["margins_ms"].items():
            for bus, m in by_bus.items():
                within = [v for v in m.values()]
                print(f"{reading}: {bus} bus within every bar up to "
                      f"{'no delay' if None in within else f'{min(within):g} ms'} "
                      f"({', '.join(f'{k} ' + ('lost' if v is None else f'{v:g} ms') for k, v in m.items())})")
    print(f"wrote {out}/{args.name}.md, {args.name}.json, {args.name}.png")
    args.result = rep
    return 0


def _cmd_reproduce(args) -> int:
    from pmexo_fmu.studies.paper import READINGS
    from pmexo_fmu.studies.reproduce import reproduce

    out = args.out
    batch_progress = _batch_progress if not args.quiet and not args.json else None
    if args.jobs is not None and args.jobs < 1:
        raise PmexoError(f"--jobs {args.jobs} must be >= 1")
    only = [s.strip() for s in args.only.split(",")] if args.only is not None else None
    readings = [s.strip() for s in args.readings.split(",") if s.strip()] if args.readings else list(READINGS)
    out = out or os.path.join("results", default_reproduce_name(only, args.stop_time, args.readings and readings))
    rep = reproduce(out, args.jobs, args.scheduler, args.fmu_dir, only, args.stop_time, batch_progress,
                    readings, overwrite=args.overwrite)
    n = rep["runs"]
    print(f"{n} run{'s' if n != 1 else ''} in {rep['wall_time_s']:.1f} s with {rep['jobs']} worker(s)")
    for t in rep["trends"]:
        print(f"  {t['verdict']:16s} {t['claim']}: {t['summary']}")
    for f in rep["failed"]:
        print(f"  FAILED {f['name']}: {f['error']}")
    print(f"wrote {out}/report.md, reproduce.json, runs.csv, figures")
    args.result = rep
    return 1 if rep["failed"] else 0


def _cmd_crosscheck(args) -> int:
    from pmexo_fmu.studies.crosscheck import crosscheck

    progress = not args.quiet and not args.json
    out = args.out or os.path.join("results", f"crosscheck-{args.scenario}")
    args.result = crosscheck(args.scenario, out, _parse_sets(args.set), args.stop_time or 10.0, args.fmu_dir,
                             verbose=progress, overwrite=args.overwrite)
    print(f"wrote {out}/crosscheck.json, crosscheck.md, crosscheck.png")
    return 0


def _cmd_converge(args) -> int:
    from pmexo_fmu.studies.converge import run_study

    progress = not args.quiet and not args.json
    out = args.out or os.path.join("results", f"converge-{args.scenario}")
    try:
        steps = [step_seconds(s) for s in args.steps.split(",")]
        window = tuple(float(x) for x in args.window.split(":")) if args.window else None
    except (ValueError, argparse.ArgumentTypeError) as exc:
        raise PmexoError(f"--steps takes comma-separated steps in seconds, --window START:END seconds "
                         f"({exc})") from None
    if window is not None and (len(window) != 2 or not window[0] < window[1]):
        raise PmexoError(f"--window {args.window!r}: expected START:END with START < END")
    args.result = run_study(args.scenario, out, _parse_sets(args.set), args.stop_time or 10.0, steps,
                            args.tolerance, args.algorithm, args.fmu_dir, verbose=progress, window=window,
                            overwrite=args.overwrite)
    return 0


def _cmd_run(args) -> int:
    from pmexo_fmu.runs.runner import run_scenario, run_ssp

    out = args.out
    progress = not args.quiet and not args.json
    if args.ssp:  # _refuse_unused has refused the options it does not take
        stem = os.path.splitext(os.path.basename(args.ssp.rstrip("/")))[0]
        out = out or os.path.join("results", f"{stem}-ssp")
        args.run_folder = out
        summary = run_ssp(args.ssp, out, args.stop_time, args.algorithm, args.output_interval,
                          figure=not args.no_figure, progress=progress, max_ticks=args.max_ticks, step=args.step,
                          start_values=_start_values(args.start_values), signals=args.output_variables,
                          overwrite=args.overwrite)
    else:
        if not args.scenario:
            raise PmexoError("give a scenario (one of: " + ", ".join(SCENARIOS) + ") or --ssp FILE")
        out = out or os.path.join("results", default_run_name(args))
        args.run_folder = out
        summary = run_scenario(
            args.scenario, out, _parse_sets(args.set), args.stop_time, args.engine, args.integrator or "rk4",
            args.step or 1.0e-3, figure=not args.no_figure, progress=progress, steps=_steps(args),
            algorithm=args.algorithm, fmu_dir=args.fmu_dir, max_ticks=args.max_ticks, overwrite=args.overwrite,
        )
    _print_summary(summary, out)
    args.result = summary
    return 0


_COMMANDS = {"build": _cmd_build, "validate": _validate, "scenarios": _cmd_scenarios, "export-ssp": _cmd_export_ssp,
             "compare": _cmd_compare, "sweep": _cmd_sweep, "study": _cmd_study, "reproduce": _cmd_reproduce,
             "crosscheck": _cmd_crosscheck, "converge": _cmd_converge, "run": _cmd_run}
"""Each command's function: it prints, sets ``args.result`` (what ``--json`` prints) and returns the exit status."""

_IMMEDIATE = ("build", "export-ssp")
"""The commands that load no FMU (they build and pack them; each file is written whole or not at all)."""

_FOLDER_COMMANDS = ("run", "sweep", "converge", "crosscheck", "reproduce", "study")
"""The commands that write a run or study folder (``--out``): an interrupt says what it kept there."""

_MODULES = {"build": ("pmexo_fmu.build.fmu_build",), "validate": ("pmexo_fmu.build.validate",),
            "export-ssp": ("pmexo_fmu.engines.cosim", "pmexo_fmu.build.fmu_build"), "compare": ("pmexo_fmu.runs.compare",),
            "sweep": ("pmexo_fmu.studies.sweep",), "study": ("pmexo_fmu.studies.further",),
            "reproduce": ("pmexo_fmu.studies.reproduce",), "crosscheck": ("pmexo_fmu.studies.crosscheck",),
            "converge": ("pmexo_fmu.studies.converge",), "run": ("pmexo_fmu.runs.runner",)}
"""The modules each command imports: loaded where a stop signal interrupts at once (no FMU is loaded yet)."""


def default_run_name(args) -> str:
    """A scenario run's default folder name: the scenario, then what of the engine and its
    settings is not the default (gait, gait-monolithic, gait-jacobi, gait-pneumatics0.5ms,
    gait-monolithic-solve_ivp), so that runs of other settings never share a folder. The
    scenario parameters are not in it: another --set into the same folder is refused, naming
    the difference (pmexo_fmu.runs.folders.check_folder)."""
    parts = [args.scenario]
    if args.engine != "cosim":
        parts.append(args.engine)
        if args.integrator and args.integrator != "rk4":
            parts.append(args.integrator)
        if args.step and args.step != 1.0e-3:
            parts.append(f"step{args.step * 1e3:g}ms")
    else:
        if args.algorithm != "gauss-seidel":
            parts.append(args.algorithm)
        for group in ("pneumatics", "mechanics"):
            step = getattr(args, f"{group}_step")
            if step and step != 1.0e-3:
                parts.append(f"{group}{step * 1e3:g}ms")
    return "-".join(parts)


def default_reproduce_name(only, stop_time, readings) -> str:
    """``pmexo reproduce``'s default folder name: reproduce, then what of the selection is not
    the default (reproduce-fig3_fig5, reproduce-5s, reproduce-default_clip), so that a part or a
    quick look never meets the whole set's results."""
    parts = ["reproduce"]
    if only:
        parts.append("_".join("".join(c if c.isalnum() or c in ".-_" else "_" for c in o) for o in only))
    if stop_time:
        parts.append(f"{stop_time:g}s")
    if readings:
        parts.append("_".join(readings))
    return "-".join(parts)


def _start_values(items: list[str]) -> dict[str, str]:
    if len(items) % 2:
        raise PmexoError(f"--start-values takes NAME VALUE pairs; {items[-1]!r} has no value")
    return {items[i]: items[i + 1] for i in range(0, len(items), 2)}


def _print_compare(rep: dict) -> None:
    print(f"baseline: {rep['baseline']}")
    for r in rep["runs"]:
        m = f", RMS knee error {r['rms_error_deg']:.3f} deg" if "rms_error_deg" in r else ""
        print(f"  {r['label']}: {r['rows']} rows{m}")
    for label, diffs in rep["differences"].items():
        print(f"{label} - {rep['baseline']} (RMS / max difference):")
        for name, d in diffs.items():  # every common signal
            print(f"  {name:28s} {d['rms']:.4g} / {d['max']:.4g} {d['unit']}")
    print(f"wrote {rep['figure']}")


if __name__ == "__main__":
    from pmexo_fmu.interfaces.entry import finished

    sys.exit(finished(main()))
