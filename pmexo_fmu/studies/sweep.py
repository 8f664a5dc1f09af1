"""One runner for every batch of runs: parameter sweeps, the paper's experiments.

A batch is a list of :class:`Task` (a scenario, its parameter overrides, the
engine and its settings). :func:`run_batch` runs them

- on local worker processes (``jobs``, default all cores), one process per run, so
  that a run that fails, or a worker that dies, loses only that run; or
- on a Dask cluster (``scheduler="tcp://HOST:PORT"``, dask.distributed), the FMUs
  shipped to the workers with the tasks.

Each run returns its metrics and, if asked, a decimated trace for figures; results
come back in task order whatever the order they finish in.
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import math
import multiprocessing as mp
import os
import re
import threading
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Callable, Sequence

import numpy as np

from orchestration.fmi import private_tempdir, remove_private_tempdirs

from pmexo_fmu.engines.cosim import run_cosim
from pmexo_fmu.errors import PmexoError
from pmexo_fmu.build.fmu_set import ensure_fmus
from pmexo_fmu.runs.metrics import run_metrics, scenario_metrics
from pmexo_fmu.engines.monolithic import run_monolithic
from pmexo_fmu.runs.results import CsvRecorder, write_columns
from pmexo_fmu.runs.folders import StopRequest, StudyFolder, json_safe
from pmexo_fmu.system.scenarios import MIN_METRICS_WINDOW, build, resolve


@dataclass
class Task:
    """One run of a batch."""

    name: str
    scenario: str
    overrides: dict[str, Any] = field(default_factory=dict)
    stop_time: float | None = None
    engine: str = "cosim"
    trace: bool = False
    """Return the knee angle, reference, pressures and human torque at 100 Hz."""
    series: bool = False
    """Return every recorded signal (the run's results.csv)."""


@dataclass
class Outcome:
    name: str
    scenario: str
    overrides: dict[str, Any]
    status: str
    metrics: dict[str, Any] = field(default_factory=dict)
    error: str | None = None
    wall_time_s: float = 0.0
    trace: dict[str, list] | None = None
    series: tuple[tuple[str, ...], Any] | None = None
    """(columns, data) of the run when the task asked for its series."""


TRACE = ("time", "knee.theta", "reference.theta_ref", "muscle_pressure.P_F", "muscle_pressure.P_E",
         "reference.P0_ref", "human.tau_h")


def shortened(tasks: Sequence[Task], stop_time: float | None) -> list[Task]:
    """``tasks``, each cut to ``stop_time`` (None: as they are) with its settling left out of
    the metrics shortened to fit: at most half the run, and at least MIN_METRICS_WINDOW
    measured (a quick look at 5 s of a 0.2 Hz scenario would otherwise settle over all of it)."""
    if stop_time is None:
        return list(tasks)
    out = []
    for t in tasks:
        values = resolve(t.scenario, t.overrides)
        settle_s = min(values["settle_cycles"] / values["gait_frequency_hz"],
                       max(0.0, min(0.5 * stop_time, stop_time - MIN_METRICS_WINDOW)))
        out.append(replace(t, stop_time=stop_time, overrides={
            **t.overrides, "settle_cycles": round(settle_s * values["gait_frequency_hz"], 9)}))
    return out


MAX_RUNS = 10_000
"""The most runs a sweep starts unless told more (``max_runs``, ``--max-runs``): a grid of
more is refused before anything runs, with its count (a mistyped grid could otherwise start
days of runs)."""


def expand_grid(grid: dict[str, Sequence[Any]]) -> list[dict[str, Any]]:
    """The cartesian product of a grid: ``{"a": [1, 2], "b": ["x"]}`` -> [{a:1,b:x}, {a:2,b:x}]."""
    keys = list(grid)
    return [dict(zip(keys, values)) for values in itertools.product(*(grid[k] for k in keys))]


# -- one run (in a worker) ----------------------------------------------------------------

_MATERIALIZED: dict[str, str] = {}


def _materialize_fmus(bundle: dict[str, bytes]) -> str:
    """Write shipped FMUs once per worker process, into a private folder of its own."""
    h = hashlib.sha256()
    for name in sorted(bundle):
        h.update(len(name).to_bytes(8, "big") + name.encode() + len(bundle[name]).to_bytes(8, "big"))
        h.update(bundle[name])
    digest = h.hexdigest()
    folder = _MATERIALIZED.get(digest)
    if folder is None or not os.path.isdir(folder):
        folder = private_tempdir("shipped")  # mode 0700, a fresh name
        for name, data in bundle.items():
            if os.path.basename(name) != name or not name.endswith(".fmu"):
                raise PmexoError(f"shipped FMU name {name!r} is not a plain .fmu file name")
            with open(os.path.join(folder, name), "wb") as fh:
                fh.write(data)
        _MATERIALIZED[digest] = folder
    return folder


def run_task(task: Task, fmu_dir: str | None = None, fmu_bundle: dict[str, bytes] | None = None) -> Outcome:
    """Run one task and return its outcome; never raises for a failed run."""
    t0 = time.perf_counter()
    try:
        if fmu_bundle is not None:
            fmu_dir = _materialize_fmus(fmu_bundle)
        setup = build(task.scenario, task.overrides, task.stop_time)
        if task.engine == "monolithic":
            result = run_monolithic(setup)
        else:
            result = run_cosim(setup, fmu_dir or "fmus", build=fmu_bundle is None)
        metrics = scenario_metrics(setup, result.columns, result.data)  # what a single run's summary says
        metrics.update(run_metrics(setup, result))
        metrics["real_time_factor"] = setup.stop_time / result.wall_time if result.wall_time else None
        trace = None
        if task.trace:
            trace = {c: result[c].tolist() for c in TRACE}
        series = (tuple(result.columns), result.data) if task.series else None
        return Outcome(task.name, task.scenario, dict(task.overrides), "ok", metrics, None,
                       time.perf_counter() - t0, trace, series)
    except Exception as exc:  # a failed run is reported, not raised
        return Outcome(task.name, task.scenario, dict(task.overrides), "failed", {},
                       f"{type(exc).__name__}: {exc}", time.perf_counter() - t0)


def _child(task, fmu_dir, conn, runner):
    try:
        conn.send(runner(task, fmu_dir))
    finally:
        conn.close()


# -- batches ----------------------------------------------------------------------------------

def run_batch(tasks: Sequence[Task], jobs: int | None = None, scheduler: str | None = None,
              fmu_dir: str = "fmus", progress: Callable[[Outcome, int, int], None] | None = None,
              client=None, runner: Callable = run_task) -> list[Outcome]:
    """Run every task; return their outcomes in task order.

    ``scheduler`` (or an existing dask ``client``) runs them on a Dask cluster;
    otherwise on ``jobs`` local processes (default: all cores). ``runner(task,
    fmu_dir, fmu_bundle=None)`` runs one task (default :func:`run_task`).
    """
    names = [t.name for t in tasks]
    if len(set(names)) != len(names):
        raise PmexoError("task names must be unique")
    needs_fmus = any(t.engine != "monolithic" for t in tasks)
    if needs_fmus:  # the monolithic engine runs no FMU: nothing is built for it
        ensure_fmus(fmu_dir)
    if scheduler is not None or client is not None:
        return _run_dask(tasks, scheduler, fmu_dir, progress, client, runner)
    return _run_local(tasks, jobs or os.cpu_count() or 1, fmu_dir, progress, runner)


def _run_local(tasks, jobs, fmu_dir, progress, runner=run_task) -> list[Outcome]:
    ctx = mp.get_context("spawn")
    pending = list(enumerate(tasks))
    running: dict[int, tuple] = {}
    results: dict[int, Outcome] = {}
    try:
        while pending or running:
            while pending and len(running) < jobs:
                i, task = pending.pop(0)
                parent, child = ctx.Pipe(duplex=False)
                proc = ctx.Process(target=_child, args=(task, fmu_dir, child, runner), daemon=True)
                proc.start()
                child.close()
                running[i] = (proc, parent, task)
            done = mp.connection.wait([r[1] for r in running.values()] + [r[0].sentinel for r in running.values()],
                                      timeout=0.2)
            StopRequest.check()  # Ctrl-C or SIGTERM: the running workers are killed below
            for i, (proc, conn, task) in list(running.items()):
                if conn in done or proc.sentinel in done:
                    outcome = None
                    if conn.poll():
                        try:
                            outcome = conn.recv()
                        except EOFError:
                            outcome = None
                    proc.join(timeout=5)
                    if proc.is_alive():  # it sent its result but does not exit
                        proc.kill()
                        proc.join()
                    if proc.exitcode != 0:  # killed or died: its folders were never cleaned
                        remove_private_tempdirs(proc.pid)
                    if outcome is None:
                        outcome = Outcome(task.name, task.scenario, dict(task.overrides), "failed", {},
                                          f"the worker process died (exit code {proc.exitcode})")
                    conn.close()
                    del running[i]
                    results[i] = outcome
                    if progress:
                        progress(outcome, len(results), len(tasks))
    finally:
        for proc, conn, _ in running.values():
            proc.kill()
            proc.join()
            conn.close()
            remove_private_tempdirs(proc.pid)
    return [results[i] for i in range(len(tasks))]


CONNECT_TIMEOUT = 30.0
"""Longest wait for a Dask scheduler to answer, s."""


def _connect(Client, scheduler: str):
    """A client of ``scheduler``, made in a thread that is waited for at most :data:`CONNECT_TIMEOUT`
    while the stop signals are looked at every 0.2 s: a server that accepts the connection but
    does not speak Dask's protocol (an HTTP server) holds distributed's handshake far beyond its
    own timeout."""
    made: dict = {}

    def connect():
        try:
            made["client"] = Client(scheduler, timeout=CONNECT_TIMEOUT)
        except BaseException as exc:  # reported in the caller's thread
            made["error"] = exc

    worker = threading.Thread(target=connect, name="pmexo-dask-connect", daemon=True)
    worker.start()
    deadline = time.monotonic() + CONNECT_TIMEOUT
    while worker.is_alive() and time.monotonic() < deadline:
        worker.join(0.2)
        StopRequest.check()
    hint = "(give --scheduler tcp://HOST:PORT of a running Dask scheduler)"
    if worker.is_alive():
        raise PmexoError(f"the Dask scheduler {scheduler!r} did not answer within {CONNECT_TIMEOUT:g} s {hint}")
    exc = made.get("error")
    if isinstance(exc, (OSError, TimeoutError, ValueError, TypeError)):
        raise PmexoError(f"cannot reach the Dask scheduler {scheduler!r}: {type(exc).__name__}: {exc} {hint}") from None
    if isinstance(exc, Exception):  # something answered, but not in Dask's protocol: distributed read its bytes as
        # frame lengths (a MemoryError of exabytes) or as a message it cannot decode
        said = str(exc)[:200]
        raise PmexoError(f"the server at {scheduler!r} does not answer as a Dask scheduler "
                         f"({type(exc).__name__}: {said}) {hint}") from None
    if exc is not None:
        raise exc
    return made["client"]


WORKER_CHECK_S = 5.0
"""How often a Dask batch with nothing finished asks the scheduler whether it still has workers, s."""
NO_WORKER_S = 30.0
"""How long a Dask batch waits for a worker when the cluster has none before it fails what is pending, s."""


def _run_dask(tasks, scheduler, fmu_dir, progress, client=None, runner=run_task) -> list[Outcome]:
    try:  # dask.distributed is optional (the dask extra)
        from distributed import Client, wait
    except ImportError as exc:
        raise PmexoError("a Dask scheduler needs dask.distributed: pip install 'pmexo-fmu[dask]'") from exc
    own = client is None
    if own:
        client = _connect(Client, scheduler)
    try:
        bundle = {}
        for name in sorted(os.listdir(fmu_dir)) if os.path.isdir(fmu_dir) else ():
            if name.endswith(".fmu"):
                with open(os.path.join(fmu_dir, name), "rb") as fh:
                    bundle[name] = fh.read()
        # one future keyed by its content: batches with other FMUs never share it
        shipped = client.scatter([bundle], broadcast=True)[0]
        futures = {client.submit(runner, t, None, shipped, key=f"pmexo-{t.name}-{id(t)}", pure=False,
                                 retries=0): i for i, t in enumerate(tasks)}
        results: dict[int, Outcome] = {}
        pending = set(futures)

        def lost(why: str) -> None:  # the runs the cluster can no longer give back: failed, said why
            for fut in pending:
                t = tasks[futures[fut]]
                results[futures[fut]] = Outcome(t.name, t.scenario, dict(t.overrides), "failed", {}, why)
                if progress:
                    progress(results[futures[fut]], len(results), len(tasks))

        workers_seen = time.monotonic()
        try:
            while pending:
                try:  # a fifth of a second at most between two looks at the stop signals
                    done, pending = wait(pending, timeout=0.2, return_when="FIRST_COMPLETED")
                except TimeoutError:
                    done = set()
                except Exception as exc:  # the scheduler gone, or the runs forgotten with their workers
                    lost(f"lost on the Dask cluster: {type(exc).__name__}: {exc}")
                    break
                StopRequest.check()  # Ctrl-C or SIGTERM: what is still pending is cancelled below
                if not done and time.monotonic() - workers_seen > WORKER_CHECK_S:
                    try:
                        alive = bool(client.scheduler_info().get("workers"))
                    except Exception as exc:
                        lost(f"lost on the Dask cluster: {type(exc).__name__}: {exc}")
                        break
                    if alive:
                        workers_seen = time.monotonic()
                    elif time.monotonic() - workers_seen > NO_WORKER_S:
                        lost(f"the Dask cluster has had no worker for {NO_WORKER_S:g} s: run not done")
                        break
                for fut in sorted(done, key=futures.get):
                    i = futures[fut]
                    t = tasks[i]
                    try:
                        outcome = fut.result()
                    except Exception as exc:  # a worker that died, or a task lost with it
                        outcome = Outcome(t.name, t.scenario, dict(t.overrides), "failed", {},
                                          f"lost on the cluster: {type(exc).__name__}: {exc}")
                    results[i] = outcome
                    if progress:
                        progress(outcome, len(results), len(tasks))
        finally:
            if pending:  # interrupted, or lost: the cluster stops the runs nobody will collect
                try:
                    client.cancel(list(pending))
                except Exception:  # a scheduler that is gone has nothing left to cancel
                    pass
        return [results[i] for i in range(len(tasks))]
    finally:
        if own:
            try:
                client.close(timeout=CONNECT_TIMEOUT)
            except Exception:  # a scheduler that is gone: nothing to close on its side
                pass


# -- tables -------------------------------------------------------------------------------------

def _flat(outcome: Outcome) -> dict[str, Any]:
    row = {"name": outcome.name, "scenario": outcome.scenario, "status": outcome.status}
    row.update({f"param.{k}": v for k, v in outcome.overrides.items()})
    for k, v in outcome.metrics.items():
        if isinstance(v, (int, float, str, bool)) or v is None:
            row[k] = v
    row["error"] = outcome.error or ""
    row["wall_time_s"] = outcome.wall_time_s
    return row


def write_table(outcomes: Sequence[Outcome], out_dir: str, stem: str = "sweep") -> tuple[str, str]:
    """``stem.csv`` (one row per run, flat) and ``stem.json`` (everything but traces)."""
    os.makedirs(out_dir, exist_ok=True)
    rows = [_flat(o) for o in outcomes]
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    csv_path = os.path.join(out_dir, f"{stem}.csv")
    with open(csv_path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k, "")) for k in cols})
    json_path = os.path.join(out_dir, f"{stem}.json")
    with open(json_path, "w") as fh:
        json.dump([json_safe({k: v for k, v in asdict(o).items() if k not in ("trace", "series")}) for o in outcomes], fh,
                  indent=2, allow_nan=False)
    return csv_path, json_path


class _Rows:
    """``sweep.csv`` growing by one whole row as each run ends."""

    def __init__(self, path: str):
        self.path = path
        self.rows: list[dict] = []
        self.columns: list[str] = []

    def add(self, outcome: Outcome) -> None:
        row = {k: ("" if v is None else v) for k, v in _flat(outcome).items()}
        self.rows.append(row)
        new = [k for k in row if k not in self.columns]
        self.columns += new
        # a row with new columns (the first run failed, this one has metrics) rewrites the file
        mode = "w" if new or len(self.rows) == 1 else "a"
        tmp = self.path + ".tmp" if mode == "w" else self.path
        with open(tmp, mode, newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=self.columns, restval="")
            if mode == "w":
                w.writeheader()
                w.writerows(self.rows)
            else:
                w.writerow(row)
        if mode == "w":
            os.replace(tmp, self.path)



def series_folder(name: str) -> str:
    """A file-safe folder name for a run labelled ``name`` (``p0=270000,subject=S1``)."""
    return re.sub(r"[^A-Za-z0-9._=,+-]", "_", name)[:200] or "run"


def _write_series(folder: str, columns, data) -> None:
    os.makedirs(folder, exist_ok=True)
    with CsvRecorder(os.path.join(folder, "results.csv"), columns) as rec:
        for row in data:
            rec(row)
    write_columns(os.path.join(folder, "columns.json"), columns)


def sweep(scenario: str, grid: dict[str, Sequence[Any]], out_dir: str, base: dict[str, Any] | None = None,
          stop_time: float | None = None, engine: str = "cosim", jobs: int | None = None,
          scheduler: str | None = None, fmu_dir: str = "fmus", progress=None,
          keep_series: bool = False, overwrite: bool = False, max_runs: int = MAX_RUNS) -> list[Outcome]:
    """Run a scenario over the cartesian product of ``grid``; write ``sweep.csv`` and ``sweep.json``.

    With ``keep_series`` each run's time series is also written, as it ends, to
    ``runs/<name>/results.csv`` with its ``columns.json`` (``name`` made file-safe).

    ``sweep.csv`` grows by a row as each run ends; when the batch is interrupted, the
    runs that finished stay in both files and the interrupt is then re-raised.

    ``out_dir`` is a :class:`~pmexo_fmu.runs.folders.StudyFolder`: a folder holding a sweep of
    another configuration is replaced only with ``overwrite``.
    """
    if not grid:
        raise PmexoError("a sweep needs a grid: give at least one --grid KEY=V1,V2,... (pmexo run runs a "
                         "scenario once)")
    count = math.prod(len(v) for v in grid.values())
    if count > max_runs:
        raise PmexoError(f"the grid makes {count} runs ({' x '.join(f'{len(v)} {k}' for k, v in grid.items())}), "
                         f"more than the {max_runs} a sweep starts unless told: raise --max-runs to run them all")
    both = sorted(set(grid) & set(base or {}))
    if both:
        raise PmexoError(f"{both[0]} is given to both the grid (--grid) and the fixed values (--set): the grid "
                         "gives it its values; drop it from --set")
    points = expand_grid(grid)
    tasks = []
    for p in points:
        overrides = dict(base or {})
        overrides.update(p)
        resolve(scenario, overrides)  # a bad key or value fails before anything runs
        label = ",".join(f"{k}={v}" for k, v in p.items()) or scenario
        tasks.append(Task(label, scenario, overrides, stop_time, engine, series=keep_series))
    configuration = {"scenario": scenario, "grid": {k: list(v) for k, v in grid.items()}, "set": dict(base or {}),
                     "stop_time_s": stop_time, "engine": engine}
    with StudyFolder(out_dir, "pmexo sweep", configuration, overwrite) as folder:
        outcomes = _sweep_into(out_dir, tasks, jobs, scheduler, fmu_dir, progress)
        folder.batch_ended(len(outcomes), sum(o.status != "ok" for o in outcomes))
        return outcomes


def _sweep_into(out_dir, tasks, jobs, scheduler, fmu_dir, progress) -> list[Outcome]:
    rows = _Rows(os.path.join(out_dir, "sweep.csv"))
    finished: dict[str, Outcome] = {}

    def on_outcome(outcome, done, total):
        finished[outcome.name] = outcome
        rows.add(outcome)
        if outcome.series is not None:
            _write_series(os.path.join(out_dir, "runs", series_folder(outcome.name)), *outcome.series)
            outcome.series = None  # on disk now; not kept in memory or in sweep.json
        if progress:
            progress(outcome, done, total)

    try:
        outcomes = run_batch(tasks, jobs, scheduler, fmu_dir, on_outcome)
    except KeyboardInterrupt:
        write_table([finished[t.name] for t in tasks if t.name in finished], out_dir)
        raise
    write_table(outcomes, out_dir)
    return outcomes


def trace_array(outcome: Outcome, name: str) -> np.ndarray:
    return np.asarray(outcome.trace[name]) if outcome.trace else np.zeros(0)
