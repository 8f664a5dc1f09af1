"""Run a scenario into a directory: ``results.csv``, ``summary.json``, ``tracking.png``."""

from __future__ import annotations

import os
import sys
from typing import Any

from . import __version__
from .errors import PmexoError
from .monolithic import run_monolithic
from .results import CsvRecorder, plot_tracking, tracking_metrics, write_summary
from .scenarios import ScenarioSetup, build
from .signals import COLUMNS

ENGINES = ("monolithic",)


class _Progress:
    """A one-line progress display on stderr, only when it is a terminal."""

    def __init__(self, stop_time: float, enabled: bool):
        self.stop_time = stop_time
        self.enabled = enabled and sys.stderr.isatty()
        self._last = -1

    def __call__(self, t: float) -> None:
        if not self.enabled:
            return
        pct = int(100 * t / self.stop_time)
        if pct != self._last:
            self._last = pct
            sys.stderr.write(f"\r  {t:8.2f} / {self.stop_time:g} s  [{pct:3d} %]")
            sys.stderr.flush()
            if pct >= 100:
                sys.stderr.write("\n")


def run_scenario(
    name: str,
    out_dir: str,
    overrides: dict[str, Any] | None = None,
    stop_time: float | None = None,
    engine: str = "monolithic",
    integrator: str = "rk4",
    step: float = 1.0e-3,
    figure: bool = True,
    progress: bool = False,
) -> dict[str, Any]:
    """Run one scenario and write its files into ``out_dir``; return the summary.

    If the run fails, ``results.csv`` keeps every row recorded before the
    failure and ``summary.json`` says ``"status": "failed"`` with the error;
    the exception is then re-raised.
    """
    if engine not in ENGINES:
        raise PmexoError(f"unknown engine {engine!r}; choose one of {ENGINES}")
    setup = build(name, overrides, stop_time)
    os.makedirs(out_dir, exist_ok=True)
    csv_path = os.path.join(out_dir, "results.csv")
    summary: dict[str, Any] = {
        "scenario": name,
        "engine": engine,
        "version": __version__,
        "parameters": setup.values,
        "stop_time_s": setup.stop_time,
        "integrator": integrator,
        "step_s": step if integrator == "rk4" else None,
        "controller_period_s": setup.controller.period,
    }
    with CsvRecorder(csv_path, COLUMNS) as rec:
        try:
            result = run_monolithic(
                setup, integrator=integrator, step=step, on_row=rec,
                progress=_Progress(setup.stop_time, progress),
            )
        except (PmexoError, KeyboardInterrupt) as exc:
            rec.close()
            summary.update(status="failed", error=str(exc) or type(exc).__name__, rows_recorded=rec.rows)
            write_summary(os.path.join(out_dir, "summary.json"), summary)
            raise
    summary.update(summarise(setup, result.columns, result.data, result.wall_time))
    summary["files"] = {"results": "results.csv"}
    if figure:
        title = f"{name} ({engine}): RMS knee error {summary['rms_error_deg']:.3f} deg"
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
