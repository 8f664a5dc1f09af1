"""Run a system with the co-simulation master and record it."""

from __future__ import annotations

from array import array
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from .errors import OrchestrationError
from .master import MAX_TICKS, Execution, Observer, TimeEvent
from .system import System


@dataclass
class RunResult:
    """Recorded signals of one run: ``time`` then one column per signal, a row per record."""

    columns: tuple[str, ...]
    data: np.ndarray
    wall_time: float
    """Wall-clock time of the simulation loop, s."""
    warnings: tuple[str, ...] = ()
    """What the master and the FMUs warned of during the run (:func:`run_system` returns the same)."""

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name)]


class Recorder(Observer):
    """Records chosen signals every ``every`` ticks, streaming each row to ``on_row``
    (e.g. a CSV writer) as it is made and keeping a compact copy for the summary."""

    def __init__(self, signals: Sequence[str] | None = None, every: int = 1,
                 on_row: Callable[[list[float]], None] | None = None):
        self.signals = list(signals) if signals is not None else None
        self.every = max(1, int(every))
        self.on_row = on_row
        self._data = array("d")

    def start(self, execution: Execution) -> None:
        if self.signals is None:
            self.signals = list(execution.index)
        unknown = [s for s in self.signals if s not in execution.index]
        if unknown:
            raise OrchestrationError(f"cannot record {unknown}: not outputs of the system "
                             f"(outputs are {sorted(execution.index)})")
        self._idx = [execution.index[s] for s in self.signals]

    @property
    def columns(self) -> tuple[str, ...]:
        return ("time",) + tuple(self.signals or ())

    def observe(self, tick: int, t: float, values: list[float]) -> None:
        row = [t] + [values[i] for i in self._idx]
        self._data.extend(row)
        if self.on_row is not None:
            self.on_row(row)

    def data(self) -> np.ndarray:
        n = len(self.columns)
        return np.frombuffer(self._data, dtype=float).reshape(-1, n).copy() if n else np.zeros((0, 0))


MAX_RECORD_BYTES = 2 ** 30
"""The most memory the in-memory copy of a run's records may take (1 GiB): a run that would
need more is refused before it starts."""


def run_system(system: System, algorithm: str = "gauss-seidel", signals: Sequence[str] | None = None,
               record_step: float | None = None, on_row=None, progress=None,
               events: Sequence[TimeEvent] = (), max_ticks: int = MAX_TICKS) -> tuple[RunResult, list[str]]:
    """Co-simulate a system; return the recorded result and the validation warnings.

    ``record_step`` (s, a multiple of the base step; default the base step)
    decimates the recording. If the run fails, the rows recorded so far have
    already gone to ``on_row`` and every instance is freed before the error rises.
    """
    base = system.experiment.base_step
    every = 1 if record_step is None else int(round(record_step / base))
    if record_step is not None and (every < 1 or abs(every * base - record_step) > 1e-9 * record_step):
        raise OrchestrationError(f"record step {record_step!r} s is not a whole multiple of the base step {base!r} s")
    rec = Recorder(signals, every, on_row)
    ex = Execution(system, algorithm, observers=[rec], events=events, max_ticks=max_ticks)
    n_bytes = (ex.n_ticks // every + 1) * (1 + (len(signals) if signals is not None else len(ex.index))) * 8
    if n_bytes > MAX_RECORD_BYTES:
        raise OrchestrationError(
            f"recording {n_bytes / 2 ** 30:.3g} GiB in memory is more than the limit of "
            f"{MAX_RECORD_BYTES / 2 ** 30:g} GiB: record fewer signals, less often (a longer record step), "
            "or a shorter run")
    ex.run(progress)
    return RunResult(rec.columns, rec.data(), ex.wall_time), ex.warnings
