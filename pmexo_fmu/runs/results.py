"""Recording, metrics, summaries and figures of a run, shared by every engine.

A run directory holds ``results.csv`` (``time`` then one column per signal,
``component.variable``, SI units), ``columns.json`` (each column's unit, meaning
and display unit), ``summary.json`` and ``tracking.png``.
"""

from __future__ import annotations

import csv
import io
import json
import os
import warnings
from typing import Any, Sequence

import numpy as np
from matplotlib.figure import Figure

from pmexo_fmu.system import loop as sig
from pmexo_fmu.errors import PmexoError
from pmexo_fmu.runs.metrics import SAFE_OVERSHOOT_DEG, SAFETY_METRICS, release_windows
from pmexo_fmu.runs.metrics import column as _col
from pmexo_fmu.units import DISPLAY_UNITS


class CsvRecorder:
    """Streams rows to a CSV file as they are made, so that a run that fails
    leaves on disk everything recorded before the failure.

    Values are written with ``repr`` (shortest round-trip form): two runs with
    the same inputs give byte-identical files. Rows go to the file in whole lines,
    ``flush_every`` at a time, each batch in one write: a run that is killed leaves
    whole rows, and a write that fails (a full disk) is cut back to the last whole
    row and reported. Use as a context manager.
    """

    def __init__(self, path: str, columns: Sequence[str], flush_every: int = 200):
        self.path = path
        try:
            self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW, 0o644)
        except OSError as exc:
            raise PmexoError(f"cannot write {path}: {exc.strerror or exc}") from None
        self._size = 0
        self._lines: list[str] = []
        self._flush_every = flush_every
        self.rows = 0
        """Rows on disk."""
        self._pending_rows = 0
        self.last_time: float | None = None
        """Time (first column) of the last row on disk."""
        self._pending_time: float | None = None
        header = io.StringIO()  # names quoted where they hold a comma or a quote (an SSP's free-text names)
        csv.writer(header, lineterminator="\n").writerow(columns)
        self._lines.append(header.getvalue())
        try:
            self._write()
        except PmexoError:
            os.close(self._fd)
            self._fd = None
            raise

    def __call__(self, row: Sequence[float]) -> None:
        self._lines.append(",".join(repr(float(v)) for v in row) + "\n")
        self._pending_rows += 1
        self._pending_time = float(row[0])
        if self._pending_rows >= self._flush_every:
            self._write()

    def _write(self) -> None:
        data = "".join(self._lines).encode()
        self._lines.clear()
        view = memoryview(data)
        try:
            while view:
                n = os.write(self._fd, view)
                view = view[n:]
        except OSError as exc:
            try:
                os.ftruncate(self._fd, self._size)  # back to the last whole row
            except OSError:
                pass  # the file keeps a torn last line; the error below says where the whole rows end
            self._pending_rows = 0
            where = f"up to t = {self.last_time:.6g} s" if self.last_time is not None else "none"
            raise PmexoError(f"cannot write {self.path}: {exc.strerror or exc}; it keeps {self.rows} whole "
                             f"rows ({where})") from None
        self._size += len(data)
        self.rows += self._pending_rows
        if self._pending_time is not None:
            self.last_time = self._pending_time
        self._pending_rows = 0

    def close(self) -> None:
        if self._fd is None:
            return
        try:
            if self._lines:
                self._write()
        finally:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> "CsvRecorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def column_info(columns: Sequence[str], units: dict[str, str | None] | None = None) -> list[dict[str, Any]]:
    """``name``, ``unit`` (SI, as in results.csv), ``description`` and, where figures use
    another, ``display_unit`` with its ``display_factor`` for each column. Units come from
    ``units`` (e.g. the FMUs' model descriptions), else from the pmexo signals."""
    out = []
    for name in columns:
        unit, meaning = ("s", "simulation time") if name == "time" else sig.ALL_SIGNALS.get(name, (None, None))
        if units and units.get(name):
            unit = units[name]
        entry: dict[str, Any] = {"name": name, "unit": unit, "description": meaning}
        if unit in DISPLAY_UNITS:
            entry["display_unit"], entry["display_factor"] = DISPLAY_UNITS[unit]
        out.append(entry)
    return out


def write_columns(path: str, columns: Sequence[str], units: dict[str, str | None] | None = None) -> None:
    """Write ``columns.json``: what each column of ``results.csv`` is, in which unit."""
    doc = {"file": "results.csv", "units": "SI; pressures gauge", "columns": column_info(columns, units),
           "safety_metrics": [{"name": k, "unit": u, "description": d} for k, (u, d) in SAFETY_METRICS.items()]}
    with open(path, "w") as f:
        json.dump(doc, f, indent=1)
        f.write("\n")


def read_results(path: str) -> tuple[tuple[str, ...], np.ndarray]:
    """(columns, data) of a ``results.csv``; one that is empty, has no ``time`` column or
    rows that are not numbers of the header's count is refused, naming the file."""
    try:
        with open(path, newline="") as fh:
            header = tuple(next(csv.reader(fh), ()))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise PmexoError(f"{path}: cannot be read ({exc})") from None
    if not header or header[0] != "time":
        raise PmexoError(f"{path}: not a results.csv (its first line is not a header starting with 'time')")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # no rows: an empty table, said by its shape
        try:
            data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        except ValueError as exc:
            raise PmexoError(f"{path}: a row is not {len(header)} numbers ({exc})") from None
    if data.size == 0:
        data = np.zeros((0, len(header)))
    if data.shape[1] != len(header):
        raise PmexoError(f"{path}: rows of {data.shape[1]} values under a header of {len(header)} columns")
    return header, data


def save_figure(fig: Figure, out_dir: str, stem: str, dpi: int = 130) -> list[str]:
    """Write ``fig`` as ``<stem>.png`` and ``<stem>.svg`` into ``out_dir``; return the paths."""
    paths = []
    for ext in ("png", "svg"):
        path = os.path.join(out_dir, f"{stem}.{ext}")
        fig.savefig(path, dpi=dpi)
        paths.append(path)
    return paths


def plot_tracking(
    columns: Sequence[str], data: np.ndarray, path: str, title: str = "",
) -> str:
    """:func:`tracking_figure` saved to ``path``. Returns ``path``."""
    tracking_figure(columns, data, title).savefig(path, dpi=120)
    return path


def run_title(label: str, summary: dict[str, Any]) -> str:
    """A tracking figure's title: the run, its RMS knee error, its overshoot after a release and
    each safety bar it passes (D27), one a line."""
    title = label
    if "rms_error_deg" in summary:
        title += f": RMS knee error {summary['rms_error_deg']:.3f} deg"
    if summary.get("release_overshoot_deg") is not None:
        title += f", {summary['release_overshoot_deg']:.1f} deg past the reference after a release"
    return "\n".join([title] + [f"UNSAFE: {w}" for w in summary.get("safety_warnings", [])])


def _mark_releases(ax, t: np.ndarray, err_deg: np.ndarray, tau: np.ndarray) -> None:
    """On the error axis, the largest excursion past the reference after each release of the
    subject's torque (D27), red beyond the safety bar."""
    spans = release_windows(t, tau)  # the rows safety_metrics measures each release over
    if not spans:
        return
    for span, d in spans:
        k = np.flatnonzero(span)[int(np.argmax(d * err_deg[span]))]
        over = float(d * err_deg[k])
        color = "red" if over > SAFE_OVERSHOOT_DEG else "C2"
        ax.plot(t[k], err_deg[k], "v" if d < 0 else "^", color=color, ms=6)
        ax.annotate(f"{over:+.1f}° past", (t[k], err_deg[k]), textcoords="offset points", xytext=(4, 2),
                    fontsize=7, color=color)
    ax.plot([], [], "^", color="C2", label=f"after a release (red: over {SAFE_OVERSHOOT_DEG:g}°)")
    ax.legend(loc="lower right", fontsize=7)


def tracking_figure(columns: Sequence[str], data: np.ndarray, title: str = "") -> Figure:
    """Knee angle vs reference, its error, and average pressure vs set point.

    Intervals where the human torque is non-zero are shaded.
    """

    p0 = _col(columns, data, sig.p0_column(columns))
    dp = np.abs(np.diff(p0))
    if dp.size and dp[-1] > 0.0 and (dp.size == 1 or dp[-1] > np.max(dp[:-1])):
        data = data[:-1]  # a set-point step at the last sample starts a level the run did not record: not drawn
    t = _col(columns, data, "time")
    th = np.degrees(_col(columns, data, sig.THETA))
    th_ref = np.degrees(_col(columns, data, sig.THETA_REF))
    p_avg = 0.5 * (_col(columns, data, sig.P_F) + _col(columns, data, sig.P_E)) / 1e3
    p_ref = _col(columns, data, sig.p0_column(columns)) / 1e3
    fig = Figure(figsize=(9, 7.5), layout="tight")
    ax = fig.subplots(3, 1, sharex=True,
                           gridspec_kw={"height_ratios": [3, 1.3, 2]})
    ax[0].plot(t, th_ref, "k--", lw=1.2, label="reference")
    ax[0].plot(t, th, "C0", lw=1.4, label="knee angle")
    ax[0].set_ylabel("knee flexion (deg)")
    ax[1].plot(t, th - th_ref, "C3", lw=1.0)
    ax[1].axhline(0.0, color="k", lw=0.5)
    ax[1].set_ylabel("error (deg)")
    ax[2].plot(t, p_ref, "k--", lw=1.2, label="set point")
    ax[2].plot(t, p_avg, "C2", lw=1.4, label="average pressure")
    ax[2].set_ylabel("pressure (kPa gauge)")
    ax[2].set_xlabel("time (s)")
    if sig.TAU_H in columns:
        active = np.abs(_col(columns, data, sig.TAU_H)) > 1e-9
        if active.any():
            edges = np.flatnonzero(np.diff(np.r_[0, active.astype(int), 0]))
            for a, b in zip(edges[::2], edges[1::2]):
                for axis in ax:
                    axis.axvspan(t[a], t[min(b, len(t) - 1)], color="gold", alpha=0.3, lw=0)
            ax[0].plot([], [], color="gold", alpha=0.5, lw=6, label="human obstructs")
        _mark_releases(ax[1], t, th - th_ref, _col(columns, data, sig.TAU_H))
    for axis in (ax[0], ax[2]):
        axis.legend(loc="upper right", fontsize=8)
    for axis in ax:
        axis.grid(alpha=0.3)
    if title:
        ax[0].set_title(title, fontsize=10)
    return fig
