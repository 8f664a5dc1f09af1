"""The ``pmexo`` command's parser: its subcommands, options and their checks.

Standard library and the scenario names only (:mod:`pmexo_fmu.interfaces.cli` imports it at start, so
that ``pmexo --version`` and every ``--help`` answer at once). The option choices are the
values of the modules that use them (``tests/test_cli_startup.py`` checks that they stay equal).
"""

from __future__ import annotations

import argparse
import math
import sys

from pmexo_fmu import __version__
from pmexo_fmu.system.scenarios import SCENARIOS

ALGORITHMS = ("gauss-seidel", "jacobi")
"""orchestration.master.ALGORITHMS"""
MAX_TICKS = 100_000_000
"""orchestration.master.MAX_TICKS"""
ENGINES = ("cosim", "monolithic")
"""pmexo_fmu.runs.runner.ENGINES"""
INTEGRATORS = ("rk4", "solve_ivp")
"""pmexo_fmu.engines.monolithic.INTEGRATORS"""
MAX_RUNS = 10_000
"""pmexo_fmu.studies.sweep.MAX_RUNS"""


def _versions() -> str:
    from importlib.metadata import PackageNotFoundError, version

    def v(pkg):
        try:
            return version(pkg)
        except PackageNotFoundError:
            return "not installed"

    return (f"pmexo {__version__} (fmpy {v('fmpy')}, pythonfmu {v('pythonfmu')}, "
            f"Python {sys.version_info.major}.{sys.version_info.minor}.{sys.version_info.micro})")


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (v > 0.0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return v


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text!r}")
    return v


def step_seconds(text: str) -> float:
    """A communication step typed on the command line: a positive number of seconds, below 0.1 s."""
    v = _positive_float(text)
    if v >= 0.1:
        raise argparse.ArgumentTypeError(
            f"{text} s is not a communication step of this loop (steps are in seconds: for {v:g} ms write {v / 1e3:g})")
    return v


def _add_scenario_args(p) -> None:
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="scenario parameter (repeatable); see 'pmexo scenarios'")
    p.add_argument("--stop-time", type=_positive_float, help="simulated time, s (overrides the scenario's)")


def _add_cosim_args(p, algorithm: bool = True) -> None:
    g = p.add_argument_group("co-simulation")
    g.add_argument("--algorithm", choices=tuple(ALGORITHMS),  # None: not given (gauss-seidel)
                   help="exchange: dependency-ordered (default) or libcosim's Jacobi" if algorithm
                   else argparse.SUPPRESS)  # export-ssp: refused with a hint (an SSP holds no algorithm)
    g.add_argument("--pneumatics-step", type=step_seconds, metavar="S",
                   help="ValveFlow, MusclePressure step, s (0.001)")
    g.add_argument("--mechanics-step", type=step_seconds, metavar="S",
                   help="MuscleForce, KneeLoad, HumanTorque step, s (0.001)")
    _add_fmu_dir(g)


def _add_fmu_dir(p) -> None:
    p.add_argument("--fmu-dir",  # None: not given (fmu_build.default_fmu_dir)
                   help="where the FMUs are; built there if missing or built from other sources (default: "
                        "$PMEXO_FMU_DIR, ./fmus if there is one, the checkout's fmus/ inside it, else a per-user "
                        "cache: docs/cli.md)")


def _add_batch_args(p) -> None:
    p.add_argument("--jobs", type=int, help="local worker processes (default: all cores)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run on this Dask cluster instead (needs the [dask] extra: pip install 'pmexo-fmu[dask]')")
    _add_fmu_dir(p)


def parser() -> argparse.ArgumentParser:
    """The command's parser: every command and option (what ``--help`` lists)."""
    ap = argparse.ArgumentParser(
        prog="pmexo",
        description="Co-simulate the pneumatic-muscle knee exoskeleton and its MIMO sliding-mode controller.",
        epilog="Times and steps are in seconds, values in SI units (pressures gauge, Pa); printed metrics say "
               "their unit. Exit status: 0 ok, 1 a run failed, 2 bad input, 130/143 interrupted.",
    )
    ap.add_argument("--version", action="version", version=_versions())
    # accepted before or after the command: pmexo --quiet run gait, pmexo run gait --quiet
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="show the Python traceback of an error")
    common.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS,
                        help="print nothing but errors and warnings (no progress, no summary)")
    common.add_argument("--json", action="store_true", default=argparse.SUPPRESS,
                        help="print the result as JSON only, on stdout")
    for a in common._actions:
        ap._add_action(a)
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(name, **kw):
        return sub.add_parser(name, parents=[common], **kw)

    for command in _PARSERS:
        command(add)
    return ap


def _parser_run(add) -> None:
    run = add("run", help="run a scenario (or an SSP system): results.csv, columns.json, summary.json, a figure")
    run.add_argument("scenario", nargs="?", help=f"one of: {', '.join(SCENARIOS)}")
    run.add_argument("--ssp", metavar="FILE", help="run any SSP system (.ssp, .ssd or folder) instead of a scenario")
    run.add_argument("--engine", choices=ENGINES, default="cosim",
                     help="cosim: the FMUs with the co-simulation master (default); monolithic: one ODE")
    run.add_argument("--out", help="output directory (default: results/SCENARIO for cosim, results/SCENARIO-"
                                   "monolithic, with what of the engine is not the default, e.g. "
                                   "results/gait-jacobi; results/NAME-ssp for --ssp NAME.ssp)")
    _add_scenario_args(run)
    _add_cosim_args(run)
    run.add_argument("--max-ticks", type=_positive_int, metavar="N",
                     help=f"refuse a co-simulation of more base steps than this before it starts ({MAX_TICKS:.0e})")
    g = run.add_argument_group("monolithic engine")
    g.add_argument("--integrator", choices=INTEGRATORS, help="plant integrator (rk4)")
    g.add_argument("--step", type=_positive_float,
                   help="RK4 step, s (monolithic; must divide the controller period, and with sensors=realistic "
                        "the 1 ms sensing period; 0.001); with --ssp: the base step of an SSP that gives none")
    g = run.add_argument_group("SSP systems (--ssp), as fmpy's simulate names them")
    g.add_argument("--start-values", nargs="+", metavar="NAME VALUE", default=[],
                   help="start values of component parameters, e.g. --start-values knee.J 0.7 controller.lam 20")
    g.add_argument("--output-interval", type=_positive_float, metavar="S",
                   help="record every S seconds (default: the longest component step)")
    g.add_argument("--output-variables", nargs="+", metavar="NAME", default=None,
                   help="record only these outputs, component.variable (default: every exchanged output)")
    run.add_argument("--no-figure", action="store_true", help="do not draw tracking.png")
    run.add_argument("--overwrite", action="store_true",
                     help="replace the run of another configuration that the output folder holds "
                          "(without it such a folder is refused, with the difference)")


def _parser_scenarios(add) -> None:
    sc = add("scenarios", help="list the scenarios and their parameters")
    sc.add_argument("name", nargs="?", help="show one scenario only")


def _parser_build(add) -> None:
    bd = add("build", help="build the FMUs (FMI 2.0 co-simulation) into a directory")
    bd.add_argument("--out", help="output directory (default: where the runs look for them, as --fmu-dir)")
    bd.add_argument("names", nargs="*", help="FMUs to build (default: all)")


def _parser_validate(add) -> None:
    va = add("validate", help="validate FMUs: fmpy's checks plus units, dependencies, ranges")
    va.add_argument("fmus", nargs="*", help="FMU files (default: every .fmu where the runs look for them)")


def _parser_export_ssp(add) -> None:
    ex = add("export-ssp", help="write a scenario's system as a self-contained .ssp archive")
    ex.add_argument("scenario", help=f"one of: {', '.join(SCENARIOS)}")
    ex.add_argument("--out", required=True, metavar="FILE.ssp", help="the archive to write (FMUs included)")
    _add_scenario_args(ex)
    _add_cosim_args(ex, algorithm=False)


def _parser_converge(add) -> None:
    cv = add("converge", help="step-size study of the co-simulation against the monolithic engine")
    cv.add_argument("scenario", help=f"one of: {', '.join(SCENARIOS)}")
    cv.add_argument("--out", help="output directory (default: results/converge-SCENARIO)")
    _add_scenario_args(cv)
    cv.add_argument("--tolerance", type=_positive_float, default=0.1,
                    help="knee-angle RMS difference to stay under, deg (0.1)")
    cv.add_argument("--steps", default="0.00025,0.0005,0.001,0.002,0.005",
                    help="step sizes to try, s, comma-separated (0.00025,0.0005,0.001,0.002,0.005)")
    cv.add_argument("--window", metavar="START:END", help="compare only over this time window, s")
    cv.add_argument("--algorithm", choices=tuple(ALGORITHMS), default="gauss-seidel",
                    help="exchange of the co-simulation under study (gauss-seidel)")
    _add_fmu_dir(cv)
    cv.add_argument("--overwrite", action="store_true",
                    help="replace the results of another configuration that the output folder holds")


def _parser_crosscheck(add) -> None:
    xc = add("crosscheck", help="run a scenario's exported SSP in libcosim and in this master; compare "
                                "(needs the [crosscheck] extra)")
    xc.add_argument("scenario", help=f"one of: {', '.join(SCENARIOS)}")
    xc.add_argument("--out", help="output directory (default: results/crosscheck-SCENARIO)")
    _add_scenario_args(xc)
    _add_fmu_dir(xc)
    xc.add_argument("--overwrite", action="store_true",
                    help="replace the results of another configuration that the output folder holds")


def _parser_sweep(add) -> None:
    sw = add("sweep", help="run a scenario over the cartesian product of parameter values")
    sw.add_argument("scenario", help=f"one of: {', '.join(SCENARIOS)}")
    sw.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                    help="a parameter and its values (repeatable); see 'pmexo scenarios'")
    sw.add_argument("--out", help="output directory (default: results/sweep-SCENARIO)")
    _add_scenario_args(sw)
    _add_batch_args(sw)
    sw.add_argument("--engine", choices=ENGINES, default="cosim", help="engine of every run (cosim)")
    sw.add_argument("--max-runs", type=_positive_int, default=MAX_RUNS, metavar="N",
                    help=f"the most runs the grid may make ({MAX_RUNS}); a larger grid is refused before anything "
                         "runs")
    sw.add_argument("--keep-series", action="store_true",
                    help="also keep each run's time series, as runs/NAME/results.csv with columns.json")
    sw.add_argument("--overwrite", action="store_true",
                    help="replace the results of another configuration that the output folder holds")


def _parser_reproduce(add) -> None:
    rp = add("reproduce", help="run the paper's experiments (Fig 3-5): figures, report, trends")
    rp.add_argument("--out", help="output directory (default: results/reproduce, followed by the --only prefixes, "
                                  "--stop-time and --readings given, e.g. results/reproduce-fig3_fig5)")
    rp.add_argument("--only", metavar="PREFIXES", help="run only these experiments, e.g. fig3,fig5")
    rp.add_argument("--stop-time", type=_positive_float,
                    help="shorten every run (s), e.g. for a quick look; the settling left out of the metrics "
                         "then spans at most half of each run")
    rp.add_argument("--readings", metavar="NAMES",
                    help="model readings to judge every trend under, comma-separated (default: all; "
                         "docs/reproduce.md lists them)")
    _add_batch_args(rp)
    rp.add_argument("--overwrite", action="store_true",
                    help="replace the results of another configuration that the output folder holds")


def _parser_compare(add) -> None:
    cp = add("compare", help="compare recorded runs: differences per signal and an overlay figure")
    cp.add_argument("runs", nargs="+", metavar="RUN", help="run folders (with results.csv) or results.csv files; "
                                                           "the first is the baseline")
    cp.add_argument("--signals", metavar="NAMES",
                    help="comma-separated signals to plot (default: knee.theta and the pressures)")
    cp.add_argument("--labels", metavar="NAMES", help="comma-separated legend labels (default: folder names)")
    cp.add_argument("--out", help="figure to write (default: compare-NAME.png beside the first run's folder "
                                  "NAME, e.g. results/compare-gait.png)")


def _parser_study(add) -> None:
    st = add("study", help="beyond the paper: 'integral' (the integral surface after a release), "
                           "'assist' (the gait-assessment module against the fixed set point) or 'latency' "
                           "(the loop against transport delay and jitter on its buses)")
    st.add_argument("name", choices=("integral", "assist", "latency"), help="which study")
    st.add_argument("--out", help="output directory (default: results/study-NAME)")
    st.add_argument("--engine", choices=("cosim", "monolithic"), default="cosim",
                    help="engine of every run (cosim; monolithic is about 10x faster)")
    _add_fmu_dir(st)
    st.add_argument("--jobs", type=int, help="local worker processes (default: all cores)")
    st.add_argument("--readings", metavar="NAMES",
                    help="latency only: the model readings to run it under, comma-separated (default: default; "
                         "docs/reproduce.md lists them, e.g. default,table,clip)")
    st.add_argument("--overwrite", action="store_true",
                    help="replace the results of another configuration that the output folder holds")


_PARSERS = (_parser_run, _parser_scenarios, _parser_build, _parser_validate, _parser_export_ssp, _parser_converge,
            _parser_crosscheck, _parser_sweep, _parser_reproduce, _parser_compare, _parser_study)
"""Each command's parser, in the order ``--help`` lists them."""
