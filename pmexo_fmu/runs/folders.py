"""A run's output folder that never lies, and interrupts that stop a run cleanly.

:class:`StudyFolder` is the same contract for the commands that write a study (sweep,
converge, crosscheck, reproduce, study): their ``study.json`` records the command, its
configuration and how it ended.

:class:`RunFolder` makes the folder this run's alone while it writes (an exclusive lock:
a second run into it is refused), refuses a folder that holds another command's results,
files that are not a run's, or a run of another configuration (unless ``overwrite``:
:func:`check_folder`), removes the files an earlier run left there before anything is written, and writes ``summary.json`` with ``"status": "running"`` first, so
that a summary never describes other data than the results beside it.

:class:`StopRequest` turns SIGINT, SIGTERM, SIGHUP and the other terminating signals (:data:`STOP_SIGNALS`)
into a flag that the run checks between
FMI calls (:meth:`StopRequest.check`), so that an interrupt is never raised inside an
FMU's own Python code (where pythonfmu would report it as ``fmi2Fatal``). Where no FMU is
loaded (:meth:`StopRequest.immediate`: imports, builds, SSP extraction and checks) and at a
second signal, it stops at once. A signal ignored when the command started stays ignored.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import fnmatch
import json
import math
import os
import shutil
import signal
import stat
import sys
import threading
import time
from typing import Any

from pmexo_fmu.errors import PmexoError

RUN_FILES = ("results.csv", "summary.json", "tracking.png", "columns.json")
"""What a run writes into its folder: removed from the folder before a run starts."""
LOCK = ".pmexo.lock"
DERIVED_FILES = ("compare.png", "summary.json.tmp")
"""Files made from a run's own files (an earlier version's compare figure): removed with them."""
CONFIGURATION = ("scenario", "system", "ssp", "engine", "algorithm", "integrator", "step_s", "stop_time_s",
                 "step_sizes_s", "base_step_s", "output_interval_s", "start_values", "signals", "parameters")
"""The summary fields that make a run's configuration: a folder holding a run whose
configuration differs in any of them is not replaced without ``overwrite``."""
OTHER_COMMANDS = {"sweep.json": "pmexo sweep", "converge.json": "pmexo converge",
                  "crosscheck.json": "pmexo crosscheck", "reproduce.json": "pmexo reproduce",
                  "integral.json": "pmexo study integral", "assist.json": "pmexo study assist",
                  "latency.json": "pmexo study latency",
                  "study.json": "a study command (pmexo sweep, converge, crosscheck, reproduce or study)"}
"""A file that marks a folder as another command's."""
STUDY_RECORD = "study.json"
STUDY_FILES = {
    "pmexo sweep": ("sweep.csv", "sweep.csv.tmp", "sweep.json", "runs"),
    "pmexo converge": ("converge.json", "converge.csv", "converge.png"),
    "pmexo crosscheck": ("crosscheck.json", "crosscheck.md", "crosscheck.png", "*.ssp"),
    "pmexo reproduce": ("report.md", "reproduce.json", "runs.csv", "runs.json", "*.png", "*.svg"),
    "pmexo study integral": ("integral.json", "integral.md", "integral.png", "integral.svg"),
    "pmexo study assist": ("assist.json", "assist.md", "assist.png", "assist.svg"),
    "pmexo study latency": ("latency.json", "latency.md", "latency.png", "latency.svg"),
}
"""What each study command writes into its folder (names or patterns): removed from the folder
before it runs again; anything else there is not its own."""


def _flat(value, prefix: str = "") -> dict[str, Any]:
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            out.update(_flat(v, f"{prefix}{k}."))
        return out
    return {prefix[:-1]: value}


def configuration(summary: dict[str, Any]) -> dict[str, Any]:
    """A run's configuration from its summary, flat (``parameters.lam``), as JSON reads it back."""
    picked = {k: summary[k] for k in CONFIGURATION if k in summary}
    flat = _flat(json.loads(json.dumps(json_safe(picked))))
    flat.pop("step_sizes_s.base", None)  # derived from the others
    flat.pop("parameters.stop_time_s", None)  # the same as stop_time_s
    return flat


def _token(key: str, value) -> str:
    """A short folder-name part for one difference: jacobi, lam15, pneumatics0.5ms, 2s."""
    name = key.rpartition(".")[2]
    if key.startswith("step_sizes_s.") and isinstance(value, (int, float)):
        return f"{name}{value * 1e3:g}ms"
    if key in ("algorithm", "engine", "integrator"):
        return str(value)
    if key == "stop_time_s" and isinstance(value, (int, float)):
        return f"{value:g}s"
    if isinstance(value, (list, tuple)):
        value = "_".join(f"{x:g}" if isinstance(x, float) else str(x) for x in value)
    text = f"{name}{value:g}" if isinstance(value, float) else f"{name}{value}"
    return "".join(c if c.isalnum() or c in ".-_" else "_" for c in text)


def check_folder(path: str, summary: dict[str, Any], overwrite: bool = False, configuration_too: bool = True) -> None:
    """Refuse ``path`` for a run of ``summary``'s configuration if it holds another
    command's results, files that are not a run's, or (unless ``overwrite``) a run of another
    configuration; the message names the folder and the difference."""
    if not os.path.isdir(path):
        return
    names = set(os.listdir(path))
    other = sorted(OTHER_COMMANDS[n] for n in names & set(OTHER_COMMANDS))
    if other:
        raise PmexoError(f"{path!r} holds the results of {other[0]}: a run's folder holds only its own run's "
                         "files; give this run another --out")
    foreign = sorted(names - set(RUN_FILES) - set(DERIVED_FILES) - {LOCK})
    if foreign:
        raise PmexoError(f"{path!r} holds files that are not a run's ({_shown(foreign)}): a run's folder holds only its "
                         "own run's files; give this run an empty folder or a run's (--out)")
    if overwrite or not configuration_too or "summary.json" not in names:
        return
    try:
        with open(os.path.join(path, "summary.json")) as fh:
            before = configuration(json.load(fh))
    except (OSError, ValueError) as exc:
        raise PmexoError(f"{path!r} holds a summary.json that cannot be read ({exc}); replace it with "
                         "--overwrite, or give this run another --out") from None
    _refuse_difference(path, before, configuration(summary))


def _refuse_difference(path: str, before: dict[str, Any], now: dict[str, Any], what: str = "a run") -> None:
    """Refuse ``path`` if the configuration ``before`` found there differs from ``now``; the
    message names the differences and a folder to use instead."""
    diff = [k for k in sorted(set(before) | set(now)) if before.get(k) != now.get(k)]
    if not diff:
        return  # the same configuration: run again in place
    shown = "; ".join(f"{k}: {before.get(k, '(none)')!r} there, {now.get(k, '(none)')!r} here" for k in diff[:4])
    more = f"; and {len(diff) - 4} more" if len(diff) > 4 else ""
    tokens = [_token(k, now[k]) for k in diff if now.get(k) is not None][:3]
    suggestion = f"{os.path.normpath(path)}-{'-'.join(tokens)}" if tokens else f"{os.path.normpath(path)}-2"
    raise PmexoError(f"{path!r} holds {what} of another configuration ({shown}{more}); this one would have "
                     f"replaced it: give it another folder (--out {suggestion}) or replace it with "
                     "--overwrite")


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


def _make_folder(path: str) -> None:
    if os.path.exists(path) and not os.path.isdir(path):
        raise PmexoError(f"the output folder {path!r} is a file: give --out a folder")
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as exc:
        raise PmexoError(f"cannot create the output folder {path!r}: {exc.strerror or exc}") from None
    if not os.path.isdir(path):
        raise PmexoError(f"the output folder {path!r} is a file: give --out a folder")


def _refuse_links(path: str, names=None) -> None:
    """Refuse ``path`` if any entry in it is a symbolic link: a run's or study's folder holds
    only the files it writes, and writing or removing through a link would reach a file elsewhere."""
    for name in sorted(os.listdir(path) if names is None else names):
        if os.path.islink(os.path.join(path, name)):
            raise PmexoError(f"{os.path.join(path, name)!r} is a symbolic link: a run's folder holds no links "
                             "(a run would write through it); remove it, or give this run another --out")


def _lock(path: str) -> int:
    """Hold ``path`` exclusively (its lock file, locked): the open descriptor. The lock file lives
    only while its run or study does (:func:`_unlock` removes it); a lock taken on a file that its
    holder removed meanwhile is dropped and taken again on the new one."""
    _refuse_links(path)
    lock = os.path.join(path, LOCK)
    for _ in range(100):
        try:  # never through a link: a lock planted as one would truncate the file it names
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                _refuse_links(path, [LOCK])
            raise PmexoError(f"cannot write into {path!r}: {exc.strerror or exc}") from None
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            raise PmexoError(f"{lock!r} is not a regular file: remove it, or give this run another --out")
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise PmexoError(f"{path!r} is being written by another run: give this one another --out") from None
            raise
        try:
            same = os.stat(lock, follow_symlinks=False).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
            return fd
        os.close(fd)  # its holder removed it as it finished: take the new one
    raise PmexoError(f"cannot lock {path!r}: its lock file keeps being replaced")


def _unlock(fd: int | None, path: str | None = None) -> None:
    """Release a lock :func:`_lock` took on ``path``: its file removed while still held, then its
    descriptor closed (no lock file is left in a finished folder); None, for the holder to keep."""
    if fd is not None:
        if path is not None:
            try:
                os.unlink(os.path.join(path, LOCK))
            except OSError:
                pass  # a folder that cannot be written any more keeps it: the next lock takes it over
        os.close(fd)
    return None


def _write_json(path: str, record: dict) -> None:
    """``record`` written whole as JSON: to ``path.tmp``, then renamed over ``path``."""
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(json_safe(record), fh, indent=2, allow_nan=False)
        fh.write("\n")
    os.replace(tmp, path)


def _shown(names: list[str]) -> str:
    """The first five of ``names``, and how many more."""
    return ", ".join(names[:5]) + (f" and {len(names) - 5} more" if len(names) > 5 else "")


class RunFolder:
    """The output folder of one run (a context manager); see the module docstring."""

    def __init__(self, path: str, summary: dict[str, Any], overwrite: bool = False):
        self.path = path
        self.summary = summary
        self.overwrite = overwrite
        self._fd: int | None = None

    def file(self, name: str) -> str:
        return os.path.join(self.path, name)

    def __enter__(self) -> "RunFolder":
        # what never changes while another run writes, before the lock file is made; the rest under the lock
        check_folder(self.path, self.summary, self.overwrite, configuration_too=False)
        _make_folder(self.path)
        self._fd = _lock(self.path)
        try:
            check_folder(self.path, self.summary, self.overwrite)
        except PmexoError:
            self._release()
            raise
        try:
            for name in RUN_FILES + DERIVED_FILES:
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
        _write_json(self.file("summary.json"), self.summary)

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
        self._fd = _unlock(self._fd, self.path)


class StudyFolder:
    """The output folder of one study command (a context manager): the contract of
    :class:`RunFolder` for ``command`` (a key of :data:`STUDY_FILES`).

    The folder is held exclusively while the study runs. It is refused if it holds a run's or
    another command's results, or files the command does not write; one that holds this
    command's results of another ``configuration`` (a JSON-able dict of the arguments that
    decide the results) is replaced only with ``overwrite``. The earlier results are removed
    before anything is written, and ``study.json`` records the command, the configuration and
    the status: ``running``, then ``ok``, ``failed`` (with the error) or ``interrupted``.
    """

    def __init__(self, path: str, command: str, configuration: dict[str, Any], overwrite: bool = False):
        if command not in STUDY_FILES:
            raise ValueError(f"unknown study command {command!r}")
        self.path = path
        self.command = command
        self.record = {"command": command, "configuration": json.loads(json.dumps(json_safe(configuration)))}
        self.overwrite = overwrite
        self._fd: int | None = None
        self._batch = (0, 0)  # (runs, failed) of the batch, set when it ends: study.json's status

    def _own(self, name: str) -> bool:
        return name in (STUDY_RECORD, STUDY_RECORD + ".tmp") or any(fnmatch.fnmatchcase(name, pat) for pat in STUDY_FILES[self.command])

    def _check(self) -> list[str]:
        """The names of this command's earlier files in the folder, after refusing what is not its own."""
        names = sorted(set(os.listdir(self.path)) - {LOCK})
        if "summary.json" in names or "results.csv" in names:
            raise PmexoError(f"{self.path!r} holds a run's results (pmexo run): a study's folder holds only its "
                             "own files; give this one another --out")
        markers = {n for n in OTHER_COMMANDS if n != STUDY_RECORD and OTHER_COMMANDS[n] != self.command}
        other = sorted(OTHER_COMMANDS[n] for n in set(names) & markers)
        before = self._read_record() if STUDY_RECORD in names else None
        if before is not None and before.get("command") != self.command:
            other.insert(0, str(before.get("command")))
        if other:
            raise PmexoError(f"{self.path!r} holds the results of {other[0]}: a study's folder holds only its own "
                             "files; give this one another --out")
        foreign = [n for n in names if not self._own(n)]
        if foreign:
            raise PmexoError(f"{self.path!r} holds files that {self.command} does not write ({_shown(foreign)}): "
                             "give it an "
                             "empty folder or one of its own (--out)")
        if names and not self.overwrite:
            if before is None:
                raise PmexoError(f"{self.path!r} holds results of {self.command} with no record of their "
                                 f"configuration ({STUDY_RECORD}); replace them with --overwrite, or give this "
                                 "one another --out")
            _refuse_difference(self.path, _flat(before.get("configuration") or {}),
                               _flat(self.record["configuration"]), f"the results of {self.command}")
        return names

    def _read_record(self) -> dict[str, Any]:
        try:
            with open(os.path.join(self.path, STUDY_RECORD)) as fh:
                record = json.load(fh)
            if not isinstance(record, dict):
                raise ValueError("not a JSON object")
            return record
        except (OSError, ValueError) as exc:
            raise PmexoError(f"{self.path!r} holds a {STUDY_RECORD} that cannot be read ({exc}); replace it "
                             "with --overwrite, or give this one another --out") from None

    def __enter__(self) -> "StudyFolder":
        _make_folder(self.path)
        self._fd = _lock(self.path)
        try:
            for name in self._check():
                target = os.path.join(self.path, name)
                if os.path.isdir(target) and not os.path.islink(target):
                    shutil.rmtree(target)
                else:
                    os.remove(target)
            self.write(status="running", started=time.strftime("%Y-%m-%dT%H:%M:%S%z"))
        except PmexoError:
            self._release()
            raise
        except OSError as exc:
            self._release()
            raise PmexoError(f"cannot prepare the output folder {self.path!r}: {exc.strerror or exc}"
                             f"{f' ({exc.filename})' if exc.filename else ''}") from None
        return self

    def write(self, **fields) -> None:
        """Update ``study.json`` and write it whole."""
        self.record.update(fields)
        _write_json(os.path.join(self.path, STUDY_RECORD), self.record)

    def batch_ended(self, runs: int, failed: int) -> None:
        """The batch's outcome, for ``study.json`` when the study ends: ``failed`` (with the count)
        if any of its ``runs`` failed, else ``ok``."""
        self._batch = (runs, failed)

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            runs, failed = self._batch
            if exc is None and failed:
                self.write(status="failed", error=f"{failed} of {runs} runs failed (the table names each)")
            elif exc is None:
                self.write(status="ok")
            elif isinstance(exc, KeyboardInterrupt):
                self.write(status="interrupted", signal=getattr(exc, "signal_name", "SIGINT"))
            else:
                self.write(status="failed", error=str(exc) or type(exc).__name__)
        except OSError:
            pass  # the original error goes on; the folder cannot be written any more
        finally:
            self._release()

    def _release(self) -> None:
        self._fd = _unlock(self._fd, self.path)


class Interrupted(KeyboardInterrupt):
    """A run stopped by one of the :data:`STOP_SIGNALS`; ``signal_name`` says which."""

    def __init__(self, signal_name: str):
        self.signal_name = signal_name
        super().__init__(f"interrupted by {signal_name}")

    @property
    def exit_code(self) -> int:
        return 128 + int(getattr(signal, self.signal_name, signal.SIGINT))


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGUSR1, signal.SIGUSR2, signal.SIGALRM,
                signal.SIGVTALRM, signal.SIGPROF, signal.SIGXCPU)
"""The signals that stop a run cleanly: Ctrl-C, a kill, the terminal going away, and every other
signal whose default is to end the process (a user signal, a timer, the CPU-time limit): each ends
the run as Ctrl-C does, with its summary saying so. Not handled: SIGKILL (it cannot be), SIGQUIT
(a core dump, asked for), SIGSEGV and the other faults (the process is already broken), SIGPIPE
(ignored by Python: a closed reader is a BrokenPipeError)."""


STUCK_AFTER_S = 5.0
"""How long a call that has not returned may hold a run after a stop signal: then the run's summary
says it was interrupted, naming the call, and the process ends (:class:`StopRequest`)."""


class StopRequest:
    """The :data:`STOP_SIGNALS` as a flag while installed (a context manager; main thread only).

    The flag is checked between FMI calls, so that a signal never lands inside an FMU. Where no
    FMU is instantiated (reading and extracting an SSP, checking a system), :meth:`immediate`
    makes a signal raise at once instead: the wait is never longer than a Python step.

    A watchdog hears every signal as it arrives (through the interpreter's wakeup file
    descriptor, so also while the main thread is inside a C call): when the run has not reached a
    check :data:`STUCK_AFTER_S` after a stop signal (an FMU call that does not return), it asks
    :attr:`where` which call holds it, lets :attr:`on_stuck` write what the run has, says so on
    stderr and ends the process with the signal's exit code."""

    requested: str | None = None
    _immediate: int = 0
    _heard: bool = False
    on_stuck = None
    """Set while a run can say how it ended: ``(signal name, the call that holds it or None) -> None``."""
    where = None
    """Set while a run steps FMUs: ``() -> str | None``, the FMI call in progress on the main thread."""

    def __enter__(self) -> "StopRequest":
        StopRequest.requested = None
        StopRequest._heard = False
        self._old = {}
        for sig in STOP_SIGNALS:
            if signal.getsignal(sig) is not signal.SIG_IGN:  # an ignored one stays ignored (nohup, a job started with &)
                self._old[sig] = signal.signal(sig, self._handler)
        self._start_watchdog()
        return self

    def _start_watchdog(self) -> None:
        self._pipe = None
        try:
            r, w = os.pipe()
            os.set_blocking(w, False)
            self._old_fd = signal.set_wakeup_fd(w, warn_on_full_buffer=False)
        except (OSError, ValueError):  # no pipe left, or not the main thread: the flag alone
            return
        self._pipe = (r, w)
        threading.Thread(target=self._watch, args=(r,), name="pmexo-stop-watchdog", daemon=True).start()

    @staticmethod
    def _watch(r: int) -> None:
        while True:
            try:
                data = os.read(r, 64)
            except OSError:
                data = b""
            if not data:  # the run ended: its end closed the pipe's write end
                os.close(r)
                return
            stops = [b for b in data if b in {int(s) for s in STOP_SIGNALS}]
            if not stops:
                continue
            deadline = time.monotonic() + STUCK_AFTER_S
            while time.monotonic() < deadline:
                time.sleep(0.05)
                if StopRequest._heard:
                    break
            else:
                StopRequest._stuck(signal.Signals(stops[0]).name)

    @staticmethod
    def _stuck(name: str) -> None:
        call = None
        try:
            call = StopRequest.where() if StopRequest.where else None
            if StopRequest.on_stuck:
                StopRequest.on_stuck(name, call)
        except BaseException:  # the process ends whatever the summary's writing met
            pass
        print(f"pmexo: interrupted by {name}: {call or 'a call'} had not returned {STUCK_AFTER_S:g} s after the "
              "signal; the process ends", file=sys.stderr, flush=True)
        os._exit(128 + int(getattr(signal, name, signal.SIGTERM)))

    @staticmethod
    def _handler(signum, frame) -> None:
        name = signal.Signals(signum).name
        if StopRequest.requested is not None or StopRequest._immediate:
            StopRequest.requested = name
            raise Interrupted(name)  # a second signal, or no FMU to protect: at once
        StopRequest.requested = name

    @staticmethod
    @contextlib.contextmanager
    def immediate():
        """While inside, a stop signal raises :class:`Interrupted` at once (for work that holds no
        FMU instance); a stop requested before raises on entry."""
        StopRequest.check()
        StopRequest._immediate += 1
        try:
            yield
        finally:
            StopRequest._immediate -= 1

    @staticmethod
    def check() -> None:
        """Raise :class:`Interrupted` if a stop was requested."""
        if StopRequest.requested is not None:
            StopRequest._heard = True  # the run reached a check: the watchdog stands down
            raise Interrupted(StopRequest.requested)

    @staticmethod
    def progress(t: float) -> None:
        """:meth:`check`, as an engine's ``progress(t)`` callback (called between FMI calls)."""
        StopRequest.check()

    def __exit__(self, exc_type, exc, tb) -> None:
        StopRequest._heard = True
        if self._pipe is not None:
            signal.set_wakeup_fd(self._old_fd)
            os.close(self._pipe[1])  # the watchdog reads the pipe's end, closes its read end and stops
        for sig, old in self._old.items():
            signal.signal(sig, old)
        requested, StopRequest.requested = StopRequest.requested, None
        if exc_type is None and requested is not None:
            raise Interrupted(requested)  # a command that never checked: it still ends as interrupted
