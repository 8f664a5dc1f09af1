"""Test helpers: drive a pmexo slave class in-process, as a host would through FMI."""

from __future__ import annotations

import glob
import os
import re
import shutil
import subprocess
import sys


class InProcess:
    """A slave class instantiated in this process, driven by variable name.

    ``params`` are set before initialization, as a master would.
    """

    def __init__(self, cls, start_time: float = 0.0, **params):
        self.slave = cls(instance_name="under_test")
        self.by_name = {v.name: v for v in self.slave.vars.values()}
        self.set(**params)
        self.slave.setup_experiment(start_time)
        self.slave.enter_initialization_mode()
        self.slave.exit_initialization_mode()
        self.time = start_time

    def set(self, **values) -> None:
        for name, value in values.items():
            self.by_name[name].setter(value)

    def get(self, *names):
        vals = [self.by_name[n].getter() for n in names]
        return vals[0] if len(vals) == 1 else vals

    def step(self, h: float) -> bool:
        ok = self.slave.do_step(self.time, h)
        if ok:
            self.time += h
        return ok

    @property
    def messages(self) -> list[str]:
        return [m.msg for m in self.slave.log_queue]


def run_or_die(task, fmu_dir=None, fmu_bundle=None):
    """A batch runner for tests: a task named ``die*`` kills its worker process."""
    import os

    from pmexo_fmu.studies.sweep import run_task

    if task.name.startswith("die"):
        os._exit(13)
    return run_task(task, fmu_dir, fmu_bundle)


class MockModel:
    """A slave written in Python for testing the master's algorithms without FMUs.

    ``variables``: name -> (causality, type, start, dependencies or None). Subclasses
    set outputs in ``refresh`` (from the inputs of the instant: feedthrough) and
    advance in ``step``; ``self.v`` holds every value by name.
    """

    variables: dict = {}

    def __init__(self):
        self.v = {n: spec[2] for n, spec in self.variables.items()}
        self.time = 0.0

    def refresh(self) -> None: ...

    def step(self, t: float, h: float) -> None:
        self.time = t + h


class MockInstance:
    """What the master needs of an instance (as :class:`orchestration.fmi.FmuInstance`), over
    a :class:`MockModel`; every FMI call is appended to ``calls`` as (function, component, detail)."""

    def __init__(self, component, model: MockModel, calls: list):
        from types import SimpleNamespace

        self.name = component.name
        self.model = model
        self.calls = calls
        self.names = list(model.variables)
        self.variables = {n: SimpleNamespace(name=n, type=spec[1], start=spec[2], valueReference=i)
                          for i, (n, spec) in enumerate(model.variables.items())}
        self.log = []
        self._freed = False
        self.failed_with = None
        """The status the execution reported this instance failed with (mark_failed)."""
        self.slave = SimpleNamespace(component=self.name, fmi2DoStep=self._do_step)
        for typ in ("Real", "Integer", "Boolean"):
            setattr(self.slave, f"fmi2Set{typ}", self._setter)
            setattr(self.slave, f"fmi2Get{typ}", self._getter)

    def _setter(self, handle, vr, n, buf):
        for i in range(n):
            self.model.v[self.names[vr[i]]] = buf[i]
        self.calls.append(("set", self.name, tuple(self.names[vr[i]] for i in range(n))))

    def _getter(self, handle, vr, n, buf):
        self.model.refresh()
        for i in range(n):
            buf[i] = self.model.v[self.names[vr[i]]]
        self.calls.append(("get", self.name, tuple(self.names[vr[i]] for i in range(n))))

    def _do_step(self, handle, t, h, flag):
        self.model.step(t, h)
        self.calls.append(("step", self.name, (round(t, 12), round(h, 12))))

    def vrs(self, names):
        return [self.variables[n].valueReference for n in names]

    def set(self, values, time=None):
        self.model.v.update(values)

    def setup(self, start, stop=None):
        self.model.time = start

    def enter_initialization(self, time=None): ...

    def exit_initialization(self, time=None): ...

    def mark_failed(self, status):
        self.failed_with = status

    def free(self):
        self._freed = True


def mock_backend(models: dict, calls: list):
    """``(instantiate, describe)`` for :class:`orchestration.master.Execution` over mock
    models: a component's ``fmu`` names its model class in ``models``."""
    from orchestration.system import VariableInfo

    def describe(fmu):
        return {n: VariableInfo(n, spec[0], spec[1], None, "discrete" if spec[1] != "Real" else "continuous",
                                spec[3]) for n, spec in models[fmu].variables.items()}

    def instantiate(component):
        return MockInstance(component, models[component.fmu](), calls)

    return instantiate, describe


def python_version_of(exe: str) -> str | None:
    try:
        r = subprocess.run([exe, "-c", "import sys; print('%d.%d' % sys.version_info[:2])"], capture_output=True,
                           text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return r.stdout.strip() if r.returncode == 0 and re.fullmatch(r"\d+\.\d+", r.stdout.strip()) else None


def pythons_on_machine() -> dict[str, str]:
    """Python version -> interpreter, for every Python 3 on this machine: the running one's
    base interpreter, pyenv's versions and each python3.X on PATH."""
    found = {f"{sys.version_info.major}.{sys.version_info.minor}": getattr(sys, "_base_executable", None) or sys.executable}
    pyenv = os.environ.get("PYENV_ROOT") or os.path.expanduser("~/.pyenv")
    candidates = sorted(glob.glob(os.path.join(pyenv, "versions", "*", "bin", "python3")))
    candidates += [p for p in (shutil.which(f"python3.{m}") for m in range(30)) if p]
    for exe in candidates:
        v = python_version_of(exe)
        if v and v.startswith("3.") and v not in found:
            found[v] = exe
    return found


def rewritten_archive(src, dst, member: str, edit=None, extra=()):
    """A copy of the zip archive ``src`` (an FMU, an SSP) with its ``member`` passed through ``edit``
    (bytes -> bytes) and ``extra`` members (name, bytes) added."""
    import zipfile

    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == member and edit:
                data = edit(data)
            zout.writestr(info, data)
        for name, data in extra:
            zout.writestr(name, data)
    return dst


def rewritten_ssp(src, dst, edit=None, extra=()):
    """A copy of the SSP ``src`` with its SystemStructure.ssd passed through ``edit`` (text ->
    text) and ``extra`` members (name, bytes) added."""
    return rewritten_archive(src, dst, "SystemStructure.ssd", edit and (lambda b: edit(b.decode()).encode()), extra)
