"""Run a scenario (or an SSP system) into a directory: ``results.csv``,
``summary.json`` and ``tracking.png``, the same files for every engine."""

from __future__ import annotations

import os
import sys
from typing import Any

from tqdm import tqdm

from orchestration.errors import OrchestrationError
from orchestration.master import exchanged_outputs
from orchestration.run import run_system
from orchestration.ssp import read_ssp
from orchestration.system import check_system

from . import __version__
from .cosim import StepSizes, run_cosim
from .errors import PmexoError
from .fmu_build import ensure_fmus
from .monolithic import INTEGRATORS, run_monolithic
from .results import CsvRecorder, plot_tracking, tracking_metrics, write_summary
from .scenarios import ScenarioSetup, build
from .signals import COLUMNS, P0_REF, THETA, THETA_REF

ENGINES = ("cosim", "monolithic")
USER_ERRORS = (PmexoError, OrchestrationError)
"""What a run refuses or stops with for a reason a user can act on: reported, never a traceback."""


class Progress:
    """A progress bar on stderr (tqdm) when stderr is a terminal; silent otherwise."""

    def __init__(self, stop_time: float, enabled: bool = True, label: str = ""):
        self.bar = None
        self.last = 0.0
        if enabled and sys.stderr.isatty():
            self.bar = tqdm(total=round(stop_time, 6), unit="s", desc=label, leave=False,
                            bar_format="{desc} {l_bar}{bar}| {n:.2f}/{total:.2f} s [{elapsed}<{remaining}]")

    def __call__(self, t: float) -> None:
        if self.bar is not None and t > self.last:
            self.bar.update(t - self.last)
            self.last = t

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _failed(out_dir: str, summary: dict, rec: CsvRecorder, exc: BaseException) -> None:
    rec.close()
    message = str(exc) or type(exc).__name__
    if isinstance(exc, KeyboardInterrupt):
        message = f"interrupted at t = {rec.last_time:.6g} s" if rec.last_time is not None else "interrupted"
    summary.update(status="failed", error=message, rows_recorded=rec.rows, last_time_s=rec.last_time)
    write_summary(os.path.join(out_dir, "summary.json"), summary)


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
) -> dict[str, Any]:
    """Run one scenario and write its files into ``out_dir``; return the summary.

    ``engine="cosim"`` co-simulates the FMUs (built into ``fmu_dir`` if missing or
    stale) with per-group ``steps`` (:class:`pmexo_fmu.cosim.StepSizes`)
    and ``algorithm``; ``"monolithic"`` integrates the whole loop as one model
    (``integrator``, ``step``). If the run fails, ``results.csv`` keeps every row
    recorded before the failure and ``summary.json`` says ``"status": "failed"``
    with the error; the exception is then re-raised.
    """
    if engine not in ENGINES:
        raise PmexoError(f"unknown engine {engine!r}; choose one of {ENGINES}")
    if engine == "monolithic" and integrator not in INTEGRATORS:
        raise PmexoError(f"unknown integrator {integrator!r}; choose one of {INTEGRATORS}")
    setup = build(name, overrides, stop_time)
    summary: dict[str, Any] = {
        "scenario": name, "engine": engine, "version": __version__, "parameters": setup.values,
        "stop_time_s": setup.stop_time, "controller_period_s": setup.controller.period,
    }
    if engine == "monolithic":
        summary.update(integrator=integrator, step_s=step if integrator == "rk4" else None)
    else:
        steps = (steps or StepSizes()).resolved(setup.controller.period, setup.sensors.period)
        summary.update(algorithm=algorithm, step_sizes_s={
            "pneumatics": steps.pneumatics, "mechanics": steps.mechanics, "sensors": steps.sensors,
            "controller": steps.controller, "base": steps.base})
        ensure_fmus(fmu_dir, log=(lambda m: print(f"pmexo: {m}", file=sys.stderr)) if progress else None)
    os.makedirs(out_dir, exist_ok=True)
    bar = Progress(setup.stop_time, progress, name)
    with CsvRecorder(os.path.join(out_dir, "results.csv"), COLUMNS) as rec:
        try:
            if engine == "monolithic":
                result = run_monolithic(setup, integrator=integrator, step=step, on_row=rec, progress=bar)
            else:
                result = run_cosim(setup, fmu_dir, steps, algorithm, on_row=rec, progress=bar, build=False)
        except (*USER_ERRORS, KeyboardInterrupt) as exc:
            _failed(out_dir, summary, rec, exc)
            raise
        finally:
            bar.close()
    summary.update(summarise(setup, result.columns, result.data, result.wall_time))
    return _finish(out_dir, summary, result, figure, f"{name} ({engine})")


def run_ssp(path: str, out_dir: str, stop_time: float | None = None, algorithm: str = "gauss-seidel",
            record_step: float | None = None, figure: bool = True, progress: bool = False) -> dict[str, Any]:
    """Co-simulate any SSP system and record every output; tracking metrics and the
    figure are added when the system has the pmexo signals (``*.theta`` ...)."""
    system = read_ssp(path)
    if stop_time is not None:
        system.experiment.stop = system.experiment.start + stop_time
    duration = system.experiment.stop - system.experiment.start
    summary: dict[str, Any] = {
        "ssp": os.path.abspath(path), "system": system.name, "engine": "cosim", "algorithm": algorithm,
        "version": __version__, "stop_time_s": duration, "base_step_s": system.experiment.base_step,
        "step_sizes_s": {c.name: c.step for c in system.components},
    }
    os.makedirs(out_dir, exist_ok=True)
    bar = Progress(duration, progress, system.name)
    rec = None
    try:
        check_system(system)  # before describing the FMUs for the recorder's columns
        signals = exchanged_outputs(system)
        with CsvRecorder(os.path.join(out_dir, "results.csv"), ("time",) + tuple(signals)) as rec:
            result, warnings = run_system(system, algorithm, signals, record_step, rec, bar)
    except (*USER_ERRORS, KeyboardInterrupt) as exc:
        if rec is not None:
            _failed(out_dir, summary, rec, exc)
        raise
    finally:
        bar.close()
    summary.update(status="ok", warnings=warnings, wall_time_s=result.wall_time,
                   real_time_factor=duration / result.wall_time if result.wall_time > 0 else float("inf"),
                   rows=int(result.data.shape[0]))
    has = lambda name: any(c == name or c.endswith("." + name.split(".")[-1]) for c in result.columns)
    if all(has(n) for n in (THETA, THETA_REF, P0_REF)):
        summary.update(tracking_metrics(result.columns, result.data))
    else:
        figure = False
    return _finish(out_dir, summary, result, figure, f"{system.name} (ssp)")


def _finish(out_dir: str, summary: dict, result, figure: bool, label: str) -> dict:
    summary["files"] = {"results": "results.csv"}
    if figure:
        title = f"{label}: RMS knee error {summary['rms_error_deg']:.3f} deg"
        plot_tracking(result.columns, result.data, os.path.join(out_dir, "tracking.png"), title)
        summary["files"]["figure"] = "tracking.png"
    write_summary(os.path.join(out_dir, "summary.json"), summary)
    return summary


def summarise(setup: ScenarioSetup, columns, data, wall_time: float) -> dict[str, Any]:
    """The summary fields that come from a finished run."""
    metrics = tracking_metrics(columns, data, setup.metrics_start, setup.schedule.levels)
    return {
        "status": "ok",
        "wall_time_s": wall_time,
        "real_time_factor": setup.stop_time / wall_time if wall_time > 0 else float("inf"),
        "rows": int(data.shape[0]),
        **metrics,
    }
