"""Run a scenario (or an SSP system) into a directory: ``results.csv``,
``summary.json`` and ``tracking.png``, the same files for every engine."""

from __future__ import annotations

import os
import sys
import threading
import time
from typing import Any

from tqdm import tqdm

from orchestration.algorithms import call_in_progress
from orchestration.errors import OrchestrationError
from orchestration.fmi import unzipped
from orchestration.master import MAX_TICKS, Execution, exchanged_outputs
from orchestration.run import run_system
from orchestration.ssp import SspNoStep, read_ssp
from orchestration.system import describe_fmu, parse_value, suggestion

from pmexo_fmu import __version__
from pmexo_fmu.engines.cosim import StepSizes, run_cosim, scenario_system
from pmexo_fmu.errors import PmexoError
from pmexo_fmu.build.fmu_set import ensure_fmus
from pmexo_fmu.engines.monolithic import INTEGRATORS, check_monolithic, run_monolithic
from pmexo_fmu.runs.metrics import safety_metrics, scenario_metrics, tracking_metrics
from pmexo_fmu.runs.results import CsvRecorder, plot_tracking, run_title, write_columns
from pmexo_fmu.runs.folders import STUCK_AFTER_S, Interrupted, RunFolder, StopRequest
from pmexo_fmu.system.plant_start import check_plant_start
from pmexo_fmu.system.scenarios import ScenarioSetup, build
from pmexo_fmu.system.loop import P0_REF, THETA, THETA_REF, columns_for

ENGINES = ("cosim", "monolithic")
USER_ERRORS = (PmexoError, OrchestrationError)
"""What a run refuses or stops with for a reason a user can act on: reported, never a traceback."""


class Progress:
    """A progress bar on stderr (tqdm) when stderr is a terminal; off a terminal (a log, a CI job)
    a line on stderr every :data:`LINE_EVERY_S` seconds of wall time."""

    LINE_EVERY_S = 5.0

    def __init__(self, stop_time: float, enabled: bool = True, label: str = ""):
        self.bar = None
        self.last = 0.0
        self.stop_time, self.label, self.lines = stop_time, label, False
        if enabled and sys.stderr.isatty():
            self.bar = tqdm(total=round(stop_time, 6), unit="s", desc=label, leave=False,
                            bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s [{elapsed}<{remaining}]")
        elif enabled:
            self.lines, self.next_line = True, time.monotonic() + self.LINE_EVERY_S

    def __call__(self, t: float) -> None:
        StopRequest.check()  # between FMI calls: an interrupt never lands inside an FMU
        if self.bar is not None and t > self.last:
            self.bar.update(t - self.last)
            self.last = t
        elif self.lines and time.monotonic() >= self.next_line:
            print(f"pmexo: {self.label}: {t:g} of {self.stop_time:g} s simulated", file=sys.stderr, flush=True)
            self.next_line = time.monotonic() + self.LINE_EVERY_S

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _failed(folder: RunFolder, rec: CsvRecorder | None, exc: BaseException, why: str | None = None) -> None:
    """Say in summary.json how the run ended (and ``why``, if given), with what it kept (never
    raises over ``exc``)."""
    if rec is not None:
        try:
            rec.close()
        except PmexoError as close_exc:  # the disk refused the last rows: say so, keep the first error
            exc.add_note(str(close_exc))
    rows = rec.rows if rec is not None else 0
    last = rec.last_time if rec is not None else None
    if isinstance(exc, KeyboardInterrupt):
        by = exc.signal_name if isinstance(exc, Interrupted) else "SIGINT"
        status, message = "interrupted", f"interrupted by {by}" + (f" at t = {last:.6g} s" if last is not None else "")
    else:
        status, message = "failed", str(exc) or type(exc).__name__
    if why:
        message += f": {why}"
    try:
        folder.write_summary(status=status, error=message, rows_recorded=rows, last_time_s=last)
    except OSError as write_exc:
        exc.add_note(f"summary.json could not be written: {write_exc}")


def _recorded(folder: RunFolder, columns, bar: Progress, simulate):
    """``simulate(recorder, progress)`` with its rows streamed to ``results.csv``; a failure or
    an interrupt is written into the summary with what was kept, then re-raised. A stop signal
    that an FMU call does not let the run hear (:data:`~pmexo_fmu.runs.folders.STUCK_AFTER_S`) is
    written the same way, naming the call, before the process ends."""
    rec = None

    def stuck(name: str, call: str | None) -> None:
        exc = Interrupted(name)
        _failed(folder, rec, exc, f"{call or 'an FMU call'} had not returned {STUCK_AFTER_S:g} s after the signal")

    main = threading.main_thread().ident
    StopRequest.where, StopRequest.on_stuck = (lambda: call_in_progress(main)), stuck
    try:
        rec = CsvRecorder(folder.file("results.csv"), columns)
        out = simulate(rec, bar)
        rec.close()
        return out
    except (*USER_ERRORS, KeyboardInterrupt) as exc:
        _failed(folder, rec, exc)
        raise
    finally:
        StopRequest.where = StopRequest.on_stuck = None
        bar.close()


def run_scenario(
    name: str,
    out_dir: str,
    overrides: dict[str, Any] | None = None,
    stop_time: float | None = None,
    engine: str = "cosim",
    integrator: str = "rk4",
    step: float = 1.0e-3,
    figure: bool = True,
    progress: bool = False,
    steps=None,
    algorithm: str = "gauss-seidel",
    fmu_dir: str = "fmus",
    max_ticks: int = MAX_TICKS,
    overwrite: bool = False,
) -> dict[str, Any]:
    """Run one scenario and write its files into ``out_dir``; return the summary.

    ``engine="cosim"`` co-simulates the FMUs (built into ``fmu_dir`` if missing or
    stale) with per-group ``steps`` (:class:`pmexo_fmu.engines.cosim.StepSizes`)
    and ``algorithm``; ``"monolithic"`` integrates the whole loop as one model
    (``integrator``, ``step``). Every option and the system are checked before the
    folder is touched; the folder is then this run's alone (:class:`RunFolder`). If
    the run fails or is interrupted, ``results.csv`` keeps every whole row recorded
    before and ``summary.json`` says ``"status": "failed"`` or ``"interrupted"`` with
    the error; the exception is then re-raised.
    """
    setup, summary, simulate = prepare_scenario(name, overrides, stop_time, engine, integrator, step, steps,
                                                algorithm, fmu_dir, max_ticks, log=progress)
    with RunFolder(out_dir, summary, overwrite) as folder:
        result = _recorded(folder, columns_for(setup), Progress(setup.stop_time, progress, name), simulate)
        summary.update(summarise(setup, result.columns, result.data, result.wall_time, result.warnings))
        return _finish(folder, summary, result, figure, f"{name} ({engine})")


def prepare_scenario(name: str, overrides: dict[str, Any] | None = None, stop_time: float | None = None,
                     engine: str = "cosim", integrator: str = "rk4", step: float = 1.0e-3, steps=None,
                     algorithm: str = "gauss-seidel", fmu_dir: str = "fmus", max_ticks: int = MAX_TICKS,
                     log: bool = False):
    """Everything a scenario run checks and sets up before it writes anything: its
    :class:`ScenarioSetup`, the summary's settings, and ``simulate(on_row, progress)``
    that runs it (the FMUs built into ``fmu_dir`` first if the engine needs them)."""
    if engine not in ENGINES:
        raise PmexoError(f"unknown engine {engine!r}; choose one of {ENGINES}")
    if engine == "monolithic" and integrator not in INTEGRATORS:
        raise PmexoError(f"unknown integrator {integrator!r}; choose one of {INTEGRATORS}")
    setup = build(name, overrides, stop_time)
    parameters = dict(setup.values)
    if "stop_time_s" in parameters:  # the scenario's own stop time, which stop_time replaces
        parameters["stop_time_s"] = setup.stop_time
    summary: dict[str, Any] = {
        "scenario": name, "engine": engine, "version": __version__, "parameters": parameters,
        "stop_time_s": setup.stop_time, "controller_period_s": setup.controller.period,
    }
    if engine == "monolithic":
        summary.update(integrator=integrator, step_s=step if integrator == "rk4" else None)
        check_monolithic(setup, integrator, step)
    else:
        steps = (steps or StepSizes()).resolved(setup.controller.period, setup.sensors.period)
        summary.update(algorithm=algorithm, fmu_dir=os.path.abspath(fmu_dir), step_sizes_s={
            "pneumatics": steps.pneumatics, "mechanics": steps.mechanics, "sensors": steps.sensors,
            "controller": steps.controller, "base": steps.base})
        with StopRequest.immediate():  # building and checking, no FMU instantiated: a signal stops it at once
            say = (lambda m: print(f"pmexo: {m}", file=sys.stderr)) if log else None
            ensure_fmus(fmu_dir, log=say)
            system = scenario_system(setup, fmu_dir, steps, log=say)
            Execution.check(system, algorithm, max_ticks=max_ticks)  # before any file
            _extract(system)

    def simulate(on_row=None, progress=None):
        if engine == "monolithic":
            return run_monolithic(setup, integrator=integrator, step=step, on_row=on_row, progress=progress)
        return run_cosim(setup, fmu_dir, steps, algorithm, on_row=on_row, progress=progress, build=False,
                         max_ticks=max_ticks)

    return setup, summary, simulate


def run_ssp(path: str, out_dir: str, stop_time: float | None = None, algorithm: str = "gauss-seidel",
            record_step: float | None = None, figure: bool = True, progress: bool = False,
            max_ticks: int = MAX_TICKS, step: float | None = None,
            start_values: dict[str, Any] | None = None, signals: list[str] | None = None,
            overwrite: bool = False) -> dict[str, Any]:
    """Co-simulate any SSP system and record every output (or ``signals``); tracking
    metrics and the figure are added when the system has the pmexo signals
    (``*.theta`` ...). ``start_values`` (``{"component.variable": value}``) override the
    SSP's parameter values, as fmpy's ``start_values`` do for one FMU.

    ``record_step`` defaults to the longest component step: every component has
    stepped at each record, so a signal held between samples (a 100 Hz reference)
    is recorded once per sample, as a scenario run records it."""
    with StopRequest.immediate():  # no FMU instantiated yet: a signal stops the extraction and checks at once
        system, summary, signals = _ssp_setup(path, stop_time, algorithm, record_step, max_ticks, step,
                                              start_values, signals)
    record_step, duration = summary["output_interval_s"], summary["stop_time_s"]
    with RunFolder(out_dir, summary, overwrite) as folder:
        result, warnings = _recorded(
            folder, ("time",) + tuple(signals), Progress(duration, progress, system.name),
            lambda rec, bar: run_system(system, algorithm, signals, record_step, rec, bar, max_ticks=max_ticks))
        summary.update(status="ok", warnings=warnings, wall_time_s=result.wall_time,
                       real_time_factor=duration / result.wall_time if result.wall_time > 0 else float("inf"),
                       rows=int(result.data.shape[0]))
        has = lambda name: any(c == name or c.endswith("." + name.split(".")[-1]) for c in result.columns)
        if all(has(n) for n in (THETA, THETA_REF, P0_REF)):
            summary.update(tracking_metrics(result.columns, result.data))
            summary.update(safety_metrics(result.columns, result.data))
        else:
            figure = False
        units = {f"{c.name}.{v}": info.unit for c in system.components
                 for v, info in describe_fmu(c.fmu).items()}
        return _finish(folder, summary, result, figure, f"{system.name} (ssp)", units)


def _ssp_setup(path, stop_time, algorithm, record_step, max_ticks, step, start_values, signals):
    """An SSP's system read and checked with its start values, its summary, and its recorded signals."""
    try:
        system = read_ssp(path, step)
    except SspNoStep as exc:
        raise PmexoError(f"{exc}: --step SECONDS on the command line") from None  # the API says step=
    _apply_start_values(system, start_values or {})
    if record_step is None:
        record_step = max((c.step for c in system.components), default=system.experiment.base_step)
    if stop_time is not None:
        system.experiment.stop = system.experiment.start + stop_time
    duration = system.experiment.stop - system.experiment.start
    summary: dict[str, Any] = {
        "ssp": os.path.abspath(path), "system": system.name, "engine": "cosim", "algorithm": algorithm,
        "version": __version__, "stop_time_s": duration, "base_step_s": system.experiment.base_step,
        "step_sizes_s": {c.name: c.step for c in system.components}, "output_interval_s": record_step,
        "start_values": dict(start_values or {}), "signals": list(signals) if signals is not None else None,
    }
    Execution.check(system, algorithm, max_ticks=max_ticks)  # before the folder is touched
    check_plant_start(system, path)  # with every value of its FMU variable's type and range
    _extract(system)
    available = exchanged_outputs(system)
    if signals is None:
        signals = available
    else:
        unknown = [s for s in signals if s not in available]
        if unknown:
            raise PmexoError(f"--output-variables: {', '.join(unknown)} not outputs of {system.name}; "
                             f"it has {', '.join(available[:12])}{' ...' if len(available) > 12 else ''}")
    return system, summary, signals


def _extract(system) -> None:
    """Extract the system's FMUs now, where a stop signal interrupts at once (the master finds them
    extracted: once per process and file)."""
    for c in system.components:
        unzipped(c.fmu)


def _apply_start_values(system, values: dict[str, Any]) -> None:
    for target, value in values.items():
        comp, _, var = target.partition(".")
        try:
            c = system.component(comp)
        except KeyError:
            names = [x.name for x in system.components]
            raise PmexoError(f"start value {target}: no component {comp!r} in {system.name} "
                             f"(components: {', '.join(names)}){suggestion(comp, names)}") from None
        infos = describe_fmu(c.fmu)
        info = infos.get(var)
        if info is None or info.causality not in ("parameter", "input"):
            settable = [n for n, v in infos.items() if v.causality in ("parameter", "input")]
            raise PmexoError(f"start value {target}: {var!r} is not a parameter or input of {comp} ({c.fmu})"
                             + suggestion(var, settable))
        text = str(value).strip()
        try:
            c.parameters[var] = parse_value(info.type, text)
        except ValueError:
            raise PmexoError(f"start value {target}: {text!r} is not a {info.type}") from None


def _finish(folder: RunFolder, summary: dict, result, figure: bool, label: str, units=None) -> dict:
    write_columns(folder.file("columns.json"), result.columns, units)
    summary["files"] = {"results": "results.csv", "columns": "columns.json"}
    if figure:
        title = run_title(label, summary)
        plot_tracking(result.columns, result.data, folder.file("tracking.png"), title)
        summary["files"]["figure"] = "tracking.png"
    folder.write_summary()
    return summary


def summarise(setup: ScenarioSetup, columns, data, wall_time: float, warnings=()) -> dict[str, Any]:
    """The summary fields that come from a finished run; ``warnings``: what the master and the
    FMUs warned of (an FMU's saturation or sampling warning, an input nothing drives)."""
    metrics = scenario_metrics(setup, columns, data)
    return {
        "status": "ok",
        **({"warnings": list(warnings)} if warnings else {}),
        "wall_time_s": wall_time,
        "real_time_factor": setup.stop_time / wall_time if wall_time > 0 else float("inf"),
        "rows": int(data.shape[0]),
        **metrics,
    }
