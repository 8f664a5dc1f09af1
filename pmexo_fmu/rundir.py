"""A run's output folder that never lies, and interrupts that stop a run cleanly.

:class:`RunFolder` makes the folder this run's alone while it writes (an exclusive lock:
a second run into it is refused), removes the files an earlier run left there before
anything is written, and writes ``summary.json`` with ``"status": "running"`` first, so
that a summary never describes other data than the results beside it.

:class:`StopRequest` turns SIGINT and SIGTERM into a flag that the run checks between
FMI calls (:meth:`StopRequest.check`), so that an interrupt is never raised inside an
FMU's own Python code (where pythonfmu would report it as ``fmi2Fatal``). A second
SIGINT stops at once.
"""

from __future__ import annotations

import errno
import math
import fcntl
import json
import os
import signal
from typing import Any

from .errors import PmexoError

RUN_FILES = ("results.csv", "summary.json", "tracking.png", "columns.json")
"""What a run writes into its folder: removed from the folder before a run starts."""
LOCK = ".pmexo.lock"


def json_safe(value):
    """A copy with non-finite floats as None (JSON has no NaN) and unknown objects as text."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if value is None or isinstance(value, (str, int, bool)):
        return value
    return str(value)


class RunFolder:
    """The output folder of one run (a context manager); see the module docstring."""

    def __init__(self, path: str, summary: dict[str, Any]):
        self.path = path
        self.summary = summary
        self._fd: int | None = None

    def file(self, name: str) -> str:
        return os.path.join(self.path, name)

    def __enter__(self) -> "RunFolder":
        if os.path.exists(self.path) and not os.path.isdir(self.path):
            raise PmexoError(f"the output folder {self.path!r} is a file: give --out a folder")
        try:
            os.makedirs(self.path, exist_ok=True)
        except OSError as exc:
            raise PmexoError(f"cannot create the output folder {self.path!r}: {exc.strerror or exc}") from None
        if not os.path.isdir(self.path):
            raise PmexoError(f"the output folder {self.path!r} is a file: give --out a folder")
        try:
            fd = os.open(self.file(LOCK), os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise PmexoError(f"cannot write into {self.path!r}: {exc.strerror or exc}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise PmexoError(f"{self.path!r} is being written by another run: give this one another --out") \
                    from None
            raise
        self._fd = fd
        try:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
            for name in RUN_FILES:
                try:
                    os.remove(self.file(name))
                except FileNotFoundError:
                    pass
            self.write_summary(status="running")
        except OSError as exc:
            self._release()
            raise PmexoError(f"cannot prepare the output folder {self.path!r}: {exc.strerror or exc}"
                             f"{f' ({exc.filename})' if exc.filename else ''}") from None
        return self

    def write_summary(self, **fields) -> None:
        """Update the summary and write it whole (a temporary file renamed over it)."""
        self.summary.update(fields)
        tmp = self.file("summary.json.tmp")
        with open(tmp, "w") as fh:
            json.dump(json_safe(self.summary), fh, indent=2, allow_nan=False)
            fh.write("\n")
        os.replace(tmp, self.file("summary.json"))

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if exc is not None and self.summary.get("status") == "running":
                # an error nobody reported (a figure that could not be drawn, ...): the summary says so
                self.write_summary(status="failed", error=str(exc) or type(exc).__name__)
        except OSError:
            pass  # the original error goes on; the folder cannot be written any more
        finally:
            self._release()

    def _release(self) -> None:
        # The lock file stays: unlinking it before the lock is released would let a run that
        # opened it and one that creates a new one hold the folder at the same time.
        if self._fd is not None:
            os.close(self._fd)  # releases the lock
            self._fd = None


class Interrupted(KeyboardInterrupt):
    """A run stopped by SIGINT or SIGTERM; ``signal_name`` says which."""

    def __init__(self, signal_name: str):
        self.signal_name = signal_name
        super().__init__(f"interrupted by {signal_name}")

    @property
    def exit_code(self) -> int:
        return 128 + (signal.SIGTERM if self.signal_name == "SIGTERM" else signal.SIGINT)


class StopRequest:
    """SIGINT and SIGTERM as a flag while installed (a context manager; main thread only)."""

    requested: str | None = None

    def __enter__(self) -> "StopRequest":
        StopRequest.requested = None
        self._old = {}
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handler)
        return self

    @staticmethod
    def _handler(signum, frame) -> None:
        name = signal.Signals(signum).name
        if StopRequest.requested is not None:
            raise Interrupted(name)  # a second signal: at once
        StopRequest.requested = name

    @staticmethod
    def check() -> None:
        """Raise :class:`Interrupted` if a stop was requested."""
        if StopRequest.requested is not None:
            raise Interrupted(StopRequest.requested)

    def __exit__(self, exc_type, exc, tb) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        requested, StopRequest.requested = StopRequest.requested, None
        if exc_type is None and requested is not None:
            raise Interrupted(requested)  # a command that never checked: it still ends as interrupted
