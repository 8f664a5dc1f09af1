"""Compare recorded runs: the difference of every common signal from a baseline run,
and an overlay figure (``pmexo compare``).

Any run folder with a ``results.csv`` works (a co-simulation, the monolithic engine,
an SSP run, a sweep's ``runs/NAME``), as does a bare ``results.csv``. Runs recorded
on other time grids are compared on the baseline's grid, over the time both cover,
by linear interpolation; signals are compared in their display unit (deg, kPa).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
from matplotlib.figure import Figure

from pmexo_fmu.errors import PmexoError
from pmexo_fmu.runs.results import DISPLAY_UNITS, column_info, read_results
from pmexo_fmu.system.scenarios import closest

DEFAULT_SIGNALS = ("knee.theta", "muscle_pressure.P_F", "muscle_pressure.P_E")


@dataclass
class Run:
    """A recorded run read back from its folder."""

    label: str
    path: str
    columns: tuple[str, ...]
    data: np.ndarray
    units: dict[str, str | None] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name)]


def load_run(path: str, label: str | None = None) -> Run:
    """Read a run folder (or its ``results.csv``), with its ``columns.json`` and
    ``summary.json`` when present."""
    folder = path if os.path.isdir(path) else os.path.dirname(path) or "."
    csv_path = os.path.join(path, "results.csv") if os.path.isdir(path) else path
    if not os.path.isfile(csv_path):
        raise PmexoError(f"{path}: no results.csv (give a run folder or a results.csv file)")
    try:
        columns, data = read_results(csv_path)
    except (OSError, ValueError) as exc:
        raise PmexoError(f"{csv_path}: cannot read it as a results file: {exc}") from None
    if data.ndim != 2 or data.shape[0] < 2 or columns[0] != "time":
        raise PmexoError(f"{csv_path}: needs a time column and at least two rows")
    units: dict[str, str | None] = {}
    meta = os.path.join(folder, "columns.json")
    if os.path.isfile(meta):
        with open(meta) as f:
            units = {c["name"]: c.get("unit") for c in json.load(f).get("columns", [])}
    else:
        units = {c["name"]: c["unit"] for c in column_info(columns)}
    summary = {}
    sp = os.path.join(folder, "summary.json")
    if os.path.isfile(sp):
        with open(sp) as f:
            summary = json.load(f)
    name = label or os.path.basename(os.path.normpath(folder)) or csv_path
    return Run(name, path, tuple(columns), data, units, summary)


def _display(unit: str | None) -> tuple[str, float]:
    return DISPLAY_UNITS.get(unit, (unit or "", 1.0))


def differences(base: Run, other: Run, signals: Sequence[str] | None = None) -> dict[str, dict[str, Any]]:
    """RMS and largest difference ``other - base`` of each common signal (display units),
    on the base's time grid over the span both runs cover."""
    t0, t1 = max(base["time"][0], other["time"][0]), min(base["time"][-1], other["time"][-1])
    tb = base["time"]
    keep = (tb >= t0 - 1e-12) & (tb <= t1 + 1e-12)
    if keep.sum() < 2:
        raise PmexoError(f"{base.label} and {other.label} share no time span to compare")
    names = [c for c in base.columns[1:] if c in other.columns] if signals is None else list(signals)
    out = {}
    for name in names:
        if name not in base.columns or name not in other.columns:
            continue
        unit, factor = _display(base.units.get(name))
        y = np.interp(tb[keep], other["time"], other[name])
        d = (y - base[name][keep]) * factor
        out[name] = {"unit": unit, "rms": float(np.sqrt(np.mean(d ** 2))), "max": float(np.max(np.abs(d)))}
    return out


def _load(paths: Sequence[str], labels: Sequence[str] | None) -> list[Run]:
    if isinstance(paths, (str, os.PathLike)):
        raise PmexoError(f"compare takes a list of runs, the baseline first (got the single path {paths!r})")
    if len(paths) < 2:
        raise PmexoError("compare needs at least two runs: a baseline and one to compare with it")
    if labels is not None and len(labels) != len(paths):
        raise PmexoError(f"{len(labels)} labels for {len(paths)} runs")
    runs = [load_run(p, labels[i] if labels else None) for i, p in enumerate(paths)]
    seen: dict[str, int] = {}
    for r in runs:  # distinct legend labels
        n = seen.get(r.label, 0)
        seen[r.label] = n + 1
        if n:
            r.label = f"{r.label} ({n + 1})"
    return runs


def _plot_signals(runs, signals: Sequence[str] | None) -> list[str]:
    """The signals to overlay: ``signals`` (each recorded in every run), or the default ones
    every run has, or else the first three the runs have in common."""
    plot = list(signals) if signals else [s for s in DEFAULT_SIGNALS if all(s in r.columns for r in runs)]
    for s in plot:
        missing = [r.label for r in runs if s not in r.columns]
        if missing:
            hint = closest(s, [c for c in runs[0].columns[1:] if all(c in r.columns for r in runs)])
            raise PmexoError(f"signal {s!r} is not recorded in {', '.join(missing)}"
                             + (f" ({hint})" if hint.startswith("did you mean") else ""))
    if not plot:
        common = [c for c in runs[0].columns[1:] if all(c in r.columns for r in runs)]
        if not common:
            raise PmexoError("the runs have no signal in common")
        plot = common[:3]
    return plot


def compare(paths: Sequence[str], signals: Sequence[str] | None = None, labels: Sequence[str] | None = None,
            figure: str | None = None) -> dict[str, Any]:
    """Compare runs against the first: a report of the differences of every common
    signal. Nothing is written unless ``figure`` names a file: the overlay figure of
    ``signals`` (default: the knee angle and both pressures) is then saved there and
    ``report["figure"]`` is its path (None otherwise); :func:`compare_figure` draws it
    as a matplotlib Figure."""
    if figure is not None:
        check_figure_path(figure)
    runs = _load(paths, labels)
    base = runs[0]
    plot = _plot_signals(runs, signals)
    report: dict[str, Any] = {"baseline": base.label, "signals": plot, "runs": [], "differences": {}}
    for r in runs:
        report["runs"].append({"label": r.label, "path": r.path, "rows": int(r.data.shape[0]),
                               **{k: r.summary[k] for k in ("engine", "algorithm", "rms_error_deg", "max_error_deg",
                                                            "rms_pressure_error_kpa") if k in r.summary}})
    for r in runs[1:]:
        report["differences"][r.label] = differences(base, r)
    report["figure"] = None
    if figure is not None:
        try:
            _plot(runs, plot).savefig(figure, dpi=110)
        except OSError as exc:
            raise PmexoError(f"cannot write the figure {figure!r}: {exc.strerror or exc}") from None
        report["figure"] = figure
    return report


def check_figure_path(path) -> None:
    """Refuse a figure path whose extension matplotlib cannot write, before any work."""
    ext = os.path.splitext(str(path))[1].lstrip(".").lower()
    supported = Figure().canvas.get_supported_filetypes()
    if ext not in supported:
        raise PmexoError(f"cannot write a figure as {path!r}: give it one of the extensions "
                         f"{', '.join('.' + e for e in sorted(supported))}")


def compare_figure(paths: Sequence[str], signals: Sequence[str] | None = None,
                   labels: Sequence[str] | None = None) -> Figure:
    """The overlay figure :func:`compare` saves, as a matplotlib Figure (nothing written)."""
    runs = _load(paths, labels)
    return _plot(runs, _plot_signals(runs, signals))


def default_figure_path(baseline: str) -> str:
    """Where ``pmexo compare`` saves its figure unless told: ``compare-NAME.png`` beside
    the baseline's folder (never inside a run folder, which holds only its run's files), or for
    a run inside a study's folder (a sweep's ``runs/NAME``) ``compare-STUDY-NAME.png`` beside the
    study's folder (never inside it: the study's next run would remove it)."""
    folder = baseline if os.path.isdir(baseline) else os.path.dirname(baseline) or "."
    folder = os.path.normpath(folder)
    name = os.path.basename(folder) if folder not in (".", os.sep) else "run"
    parent = os.path.dirname(folder)
    # a run of a study (a sweep's runs/NAME): beside the study's folder, which the study owns and
    # replaces whole when it runs again
    study = next((d for d in (os.path.dirname(parent), parent)  # STUDY/runs/NAME, or STUDY/NAME
                  if os.path.isfile(os.path.join(d or ".", "study.json"))), None)
    if study is not None:
        study = os.path.normpath(study)
        return os.path.join(os.path.dirname(study), f"compare-{os.path.basename(study)}-{name}.png")
    return os.path.join(parent, f"compare-{name}.png")


def _plot(runs: Sequence[Run], signals: Sequence[str]) -> Figure:
    n = len(signals)
    fig = Figure(figsize=(9, 2.3 * (n + 1)), layout="constrained")
    axes = fig.subplots(n + 1, 1, sharex=True)
    base = runs[0]
    for ax, name in zip(axes, signals):
        unit, factor = _display(base.units.get(name))
        if name == "knee.theta" and "reference.theta_ref" in base.columns:
            ax.plot(base["time"], base["reference.theta_ref"] * factor, color="0.6", lw=2.5, alpha=0.5,
                    label=f"reference ({base.label})")
        for k, r in enumerate(runs):
            ax.plot(r["time"], r[name] * factor, color=f"C{k}", lw=1.2 if k == 0 else 0.9, ls="-" if k == 0 else "--",
                    label=r.label)
        ax.set_ylabel(f"{name}\n({unit})" if unit else name, fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    first = signals[0]
    unit, factor = _display(base.units.get(first))
    ax = axes[-1]
    for k, r in enumerate(runs[1:], start=1):
        t = base["time"]
        keep = (t >= r["time"][0]) & (t <= r["time"][-1])
        ax.plot(t[keep], (np.interp(t[keep], r["time"], r[first]) - base[first][keep]) * factor, color=f"C{k}",
                lw=0.9, label=f"{r.label} - {base.label}")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_ylabel(f"{first} difference\n({unit})" if unit else f"{first} difference", fontsize=8)
    ax.set_xlabel("time (s)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    fig.suptitle(f"compared with {base.label}", fontsize=10)
    return fig
