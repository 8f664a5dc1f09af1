"""The Python API: run the scenarios and SSP systems from a script or a notebook.

>>> import pmexo_fmu as pm
>>> r = pm.run("gait", stop_time=5, set={"sensors": "realistic"})
>>> r.metrics["rms_error_deg"]                 # the summary's metrics, units in their names
>>> r["knee.theta"], r.units["knee.theta"]     # SI arrays and their units ("rad")
>>> r.get("knee.theta", "deg")                 # in a display unit
>>> fig = r.plot()                              # a matplotlib Figure (r.plot("gait.png") saves it)
>>> r.save("results/gait-5s")                  # the files the CLI writes

Nothing is written unless asked (``out=``, :meth:`Result.save`, a path to
:meth:`Result.plot` or ``compare(..., figure=PATH)``). The FMUs a
co-simulation needs are built once into :func:`default_fmu_dir` (the rule the command line
follows too: ``$PMEXO_FMU_DIR``, an ``fmus`` folder here, the checkout's ``fmus/`` inside it, else a
per-user cache) unless ``fmu_dir`` is given. See docs/api.md.
"""

from __future__ import annotations

import functools
import os
import re
import tempfile
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from pmexo_fmu.runs.compare import check_figure_path, compare, load_run
from pmexo_fmu.engines.cosim import StepSizes
from pmexo_fmu.errors import PmexoError
from pmexo_fmu.build.fmu_build import default_fmu_dir
from pmexo_fmu.runs.results import DISPLAY_UNITS, CsvRecorder, column_info, run_title, tracking_figure, write_columns
from pmexo_fmu.runs.folders import RunFolder
from pmexo_fmu.runs.runner import prepare_scenario, run_scenario, summarise
from pmexo_fmu.runs.runner import run_ssp as _run_ssp
from pmexo_fmu.system.scenarios import SCENARIOS, scenario_info

__all__ = ["Result", "run", "run_ssp", "scenarios", "default_fmu_dir", "load", "compare"]


_API_WORDS = ((re.compile(r"--out (\S+?)([),;]|$)"), r"out=\1\2"), (re.compile(r"\(--out\)"), "(out=)"),
              (re.compile(r"--out\b"), "out="), (re.compile(r"--overwrite\b"), "overwrite=True"),
              (re.compile(r"--engine (\w+)"), r"engine='\1'"),
              (re.compile(r"--step SECONDS on the command line"), "step=SECONDS"))
"""The command line's flags in a shared message, and the API's arguments that mean the same."""


def _api_words(text: str) -> str:
    for pattern, words in _API_WORDS:
        text = pattern.sub(words, text)
    return text


def _speaks_python(fn):
    """An API function whose refusals name its own arguments (``out=``, ``overwrite=True``,
    ``engine='cosim'``), not the command line's flags that the shared messages name."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except PmexoError as exc:
            text = _api_words(str(exc))
            if text == str(exc):
                raise
            try:
                new = type(exc)(text)  # the same class, that callers may catch
            except TypeError:  # one whose constructor takes more than a message
                new = PmexoError(text)
            raise new from None
    return wrapper


@dataclass
class Result:
    """A run's recorded signals (SI units, pressures gauge), their units and meaning,
    and its summary (settings and metrics)."""

    columns: tuple[str, ...]
    data: np.ndarray
    """One row per record: ``time`` then one column per signal."""
    summary: dict[str, Any] = field(default_factory=dict)
    units: dict[str, str | None] = field(default_factory=dict)
    """Column -> SI unit, as in ``columns.json``."""
    descriptions: dict[str, str | None] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.data[:, self.columns.index(name)]
        except ValueError:
            raise KeyError(f"{name!r} is not recorded; the columns are {', '.join(self.columns)}") from None

    def __contains__(self, name: str) -> bool:
        return name in self.columns

    @property
    def time(self) -> np.ndarray:
        return self["time"]

    @property
    def signals(self) -> tuple[str, ...]:
        return self.columns[1:]

    @property
    def metrics(self) -> dict[str, Any]:
        """The summary's metrics (``rms_error_deg``, ``segments``, ...): units in their names."""
        skip = {"scenario", "system", "engine", "algorithm", "version", "parameters", "files", "status",
                "step_sizes_s", "ssp", "warnings", "integrator", "step_s", "fmu_dir", "start_values", "signals"}
        return {k: v for k, v in self.summary.items() if k not in skip}

    def get(self, name: str, unit: str | None = None) -> np.ndarray:
        """A signal in its SI unit, or converted to ``unit`` (deg, deg/s, deg/s2, kPa, kPa/s)."""
        x = self[name]
        si = self.units.get(name)
        if unit is None or unit == si:
            return x
        display = DISPLAY_UNITS.get(si)
        if display is None or display[0] != unit:
            raise PmexoError(f"{name} is in {si}; it converts to {display[0] if display else 'no other unit'}, "
                             f"not {unit}")
        return x * display[1]

    def to_pandas(self):
        """A ``pandas.DataFrame`` indexed by time (pandas is not a dependency: install it to use this)."""
        try:
            import pandas as pd  # optional: not a dependency
        except ImportError:
            raise PmexoError("to_pandas needs pandas: pip install pandas") from None
        df = pd.DataFrame(self.data[:, 1:], index=pd.Index(self.time, name="time"), columns=list(self.signals))
        df.attrs["units"] = dict(self.units)
        return df

    def plot(self, path: str | None = None, title: str | None = None):
        """The tracking figure (knee angle, its error, average pressure) as a matplotlib
        ``Figure``; saved to ``path`` only if one is given."""
        need = ("knee.theta", "reference.theta_ref")
        if not all(n in self.columns or any(c.endswith("." + n.split(".")[1]) for c in self.columns) for n in need):
            raise PmexoError("this run has no knee angle and reference to plot; plot its arrays with matplotlib")
        if title is None:
            what = self.summary.get("scenario") or self.summary.get("system") or "run"
            title = run_title(f"{what} ({self.summary.get('engine', '')})", self.summary)
        if path is not None:
            check_figure_path(path)
        fig = tracking_figure(self.columns, self.data, title)
        if path is not None:
            try:
                fig.savefig(path, dpi=120)
            except OSError as exc:
                raise PmexoError(f"cannot write the figure {path!r}: {exc.strerror or exc}") from None
        return fig

    @_speaks_python
    def save(self, folder: str, figure: bool = True, overwrite: bool = False) -> str:
        """Write ``results.csv``, ``columns.json``, ``summary.json`` (and ``tracking.png``)
        into ``folder``, as ``pmexo run`` writes them (an earlier run's files removed first; a
        folder holding a run of another configuration refused unless ``overwrite``). Returns
        ``folder``."""
        with RunFolder(folder, dict(self.summary), overwrite) as out:
            with CsvRecorder(out.file("results.csv"), self.columns) as rec:
                for row in self.data:
                    rec(row)
            write_columns(out.file("columns.json"), self.columns, self.units)
            files = {"results": "results.csv", "columns": "columns.json"}
            if figure:
                try:
                    self.plot(out.file("tracking.png"))
                    files["figure"] = "tracking.png"
                except PmexoError:
                    pass
            out.write_summary(files=files, status=self.summary.get("status", "ok"))
        return folder

    def __repr__(self) -> str:
        what = self.summary.get("scenario") or self.summary.get("system") or "run"
        m = f", RMS knee error {self.summary['rms_error_deg']:.3f} deg" if "rms_error_deg" in self.summary else ""
        return (f"<Result {what} ({self.summary.get('engine', '?')}): {self.data.shape[0]} rows x "
                f"{len(self.signals)} signals, {self.time[-1] - self.time[0]:g} s{m}>")


def _result(columns, data, summary, units=None) -> Result:
    info = column_info(columns, units)
    return Result(tuple(columns), np.asarray(data), summary, {c["name"]: c["unit"] for c in info},
                  {c["name"]: c["description"] for c in info})


_NUMBER = "a number"
_TEXT = "a text"
_PATH = "a path (str or os.PathLike)"
_ARGUMENT_KINDS = {
    "scenario": _TEXT, "engine": _TEXT, "algorithm": _TEXT, "integrator": _TEXT, "path": _PATH,
    "stop_time": _NUMBER, "step": _NUMBER, "output_interval": _NUMBER, "fmu_dir": _PATH, "out": _PATH,
    "figure": "True or False", "overwrite": "True or False", "set": "a mapping (dict) of parameter names to values",
    "start_values": "a mapping (dict) of component.variable names to values",
    "steps": "a pmexo_fmu.engines.cosim.StepSizes(pneumatics=..., mechanics=...)",
    "signals": "a list of signal names",
}


def _is(kind: str, value) -> bool:
    if kind == _NUMBER:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind == _TEXT:
        return isinstance(value, str)
    if kind == _PATH:
        return isinstance(value, (str, os.PathLike))
    if kind == "True or False":
        return isinstance(value, bool)
    if kind.startswith("a mapping"):
        return isinstance(value, Mapping)
    if kind.startswith("a pmexo_fmu.engines.cosim.StepSizes"):
        return isinstance(value, StepSizes)
    return isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value)


def _check_types(**arguments) -> None:
    """Refuse an argument of the wrong type by name, as the CLI does: never coerced (a text
    iterated as a list, True taken as 1)."""
    for name, value in arguments.items():
        kind = _ARGUMENT_KINDS[name]
        if value is not None and not _is(kind, value):
            raise PmexoError(f"{name}= takes {kind}, not {value!r} ({type(value).__name__})")


@_speaks_python
def run(scenario: str, set: Mapping[str, Any] | None = None, *, stop_time: float | None = None,
        engine: str = "cosim", steps: StepSizes | None = None, algorithm: str | None = None,
        integrator: str | None = None, step: float | None = None, fmu_dir: str | None = None,
        out: str | None = None, figure: bool = True, overwrite: bool = False) -> Result:
    """Run a scenario (``pmexo scenarios`` lists them and their parameters).

    ``set``: scenario parameters, as ``--set`` takes them (``{"p0_kpa": 270}``);
    ``engine``: ``"cosim"`` (the FMUs, ``steps``, ``algorithm``) or ``"monolithic"``
    (``integrator``, ``step``). With ``out`` the run is also written to that folder,
    exactly as ``pmexo run`` writes it (and a failed run leaves what it recorded); a folder
    holding a run of another configuration is refused unless ``overwrite``.
    Raises :class:`pmexo_fmu.errors.PmexoError` for bad input, and for an argument the
    engine would not use (``algorithm`` with ``engine="monolithic"``, ``step`` with
    ``"cosim"``, ...): nothing given is silently ignored.
    """
    given = {"steps": steps, "algorithm": algorithm, "fmu_dir": fmu_dir, "integrator": integrator, "step": step}
    unused = [k for k in (("steps", "algorithm", "fmu_dir") if engine == "monolithic" else ("integrator", "step"))
              if given[k] is not None]
    if unused and engine in ("cosim", "monolithic"):
        takes = "integrator= and step=" if engine == "monolithic" else "steps= and algorithm="
        raise PmexoError(f"{', '.join(k + '=' for k in unused)} {'does' if len(unused) == 1 else 'do'} not apply to "
                         f"engine={engine!r}, which takes {takes}")
    _check_types(scenario=scenario, set=set, stop_time=stop_time, engine=engine, steps=steps,
                 algorithm=algorithm, integrator=integrator, step=step, fmu_dir=fmu_dir, out=out, figure=figure,
                 overwrite=overwrite)
    algorithm, integrator, step = algorithm or "gauss-seidel", integrator or "rk4", step or 1.0e-3
    fmu_dir = fmu_dir or default_fmu_dir()
    if out is not None:
        summary = run_scenario(scenario, out, dict(set or {}), stop_time, engine, integrator, step, figure=figure,
                               steps=steps, algorithm=algorithm, fmu_dir=fmu_dir, overwrite=overwrite)
        return load(out, summary)
    setup, summary, simulate = prepare_scenario(scenario, dict(set or {}), stop_time, engine, integrator, step,
                                                steps, algorithm, fmu_dir)
    result = simulate()
    summary.update(summarise(setup, result.columns, result.data, result.wall_time, result.warnings))
    return _result(result.columns, result.data, summary)


@_speaks_python
def run_ssp(path: str, *, stop_time: float | None = None, algorithm: str = "gauss-seidel",
            output_interval: float | None = None, step: float | None = None,
            start_values: Mapping[str, Any] | None = None, signals: Sequence[str] | None = None,
            out: str | None = None, overwrite: bool = False) -> Result:
    """Co-simulate any SSP system (``.ssp``, ``.ssd`` or folder), as ``pmexo run --ssp``.

    ``start_values`` override the SSP's parameter values (``{"knee.J": 0.7}``);
    ``output_interval`` defaults to the longest component step; ``signals`` records
    a subset of the outputs. Without ``out`` the files go to a temporary folder that
    is removed when the run is read back.
    """
    _check_types(path=path, stop_time=stop_time, algorithm=algorithm, output_interval=output_interval, step=step,
                 start_values=start_values, signals=signals, out=out, overwrite=overwrite)
    if out is not None:
        summary = _run_ssp(path, out, stop_time, algorithm, output_interval, figure=True, step=step,
                           start_values=dict(start_values or {}), signals=list(signals) if signals else None,
                           overwrite=overwrite)
        return load(out, summary)
    with tempfile.TemporaryDirectory(prefix="pmexo_api_") as tmp:
        summary = _run_ssp(path, tmp, stop_time, algorithm, output_interval, figure=False, step=step,
                           start_values=dict(start_values or {}), signals=list(signals) if signals else None)
        summary.pop("files", None)
        return load(tmp, summary)


@_speaks_python
def load(folder: str, summary: dict | None = None) -> Result:
    """Read a run folder written by ``pmexo run`` (or :meth:`Result.save`) back as a :class:`Result`."""
    r = load_run(folder)
    return _result(r.columns, r.data, summary if summary is not None else r.summary, r.units)


def scenarios(name: str | None = None) -> dict[str, dict[str, Any]]:
    """Every scenario (or only ``name``) as data: ``{name: {"description": ..., "parameters":
    {key: {"default", "unit", "type", "choices", "description"}}}}``."""
    return {n: scenario_info(n) for n in ([name] if name is not None else SCENARIOS)}
