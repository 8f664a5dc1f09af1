"""The loader's direct step calls against pythonfmu's own path, call for call.

Every pmexo FMU's Linux binary is the loader (``pmexo_fmu/build/loader.c``). A pmexo
slave hands itself to it while it is constructed, and the loader then takes
fmi2SetReal, fmi2GetReal and fmi2DoStep straight to the slave's methods. Here one
instance goes through the loader and one through pythonfmu's library beside it (as a
host that loads that library itself would), in the same process, fed the same calls:
values, statuses, messages and step statuses must be the same, bit for bit.
"""

import ctypes
import math
import os
import sys
from types import SimpleNamespace

import pytest
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
from pythonfmu import Fmi2Slave

from orchestration.fmi import _LIVE, _callbacks, unzipped
from pmexo_fmu.components import FMU_CLASSES, fmu_class
from pmexo_fmu.components.shared.base import PmexoSlave

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the loader is the linux64 binary")

OK, DISCARD, FATAL = 0, 2, 4
LAST_SUCCESSFUL_TIME, TERMINATED = 2, 3


class Opened:
    """One instance through the loader (``direct``) or through pythonfmu's library."""

    def __init__(self, fmu: str, name: str, direct: bool):
        md = read_model_description(fmu)
        folder = unzipped(fmu)
        library = None if direct else os.path.join(folder, "binaries", "linux64", "libpythonfmu-export.so")
        self.name, self.md = name, md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.log = []
        _LIVE[name] = SimpleNamespace(log=self.log)
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                               instanceName=name, libraryPath=library)
        self.slave.instantiate(callbacks=_callbacks(), loggingOn=True)
        self.lib = ctypes.CDLL(self.slave.dll._name, handle=self.slave.dll._handle)
        self.c = ctypes.c_void_p(self.slave.component)

    def direct(self) -> bool:
        probe = getattr(self.lib, "pmexo_fmi_direct", None)  # the loader's; pythonfmu's library has none
        return probe is not None and bool(probe(self.c))

    def set(self, names, values) -> int:
        vr = (ctypes.c_uint * len(names))(*(self.vr[n] for n in names))
        return self.lib.fmi2SetReal(self.c, vr, ctypes.c_size_t(len(names)), (ctypes.c_double * len(names))(*values))

    def get(self, names):
        vr = (ctypes.c_uint * len(names))(*(self.vr[n] for n in names))
        out = (ctypes.c_double * len(names))()
        status = self.lib.fmi2GetReal(self.c, vr, ctypes.c_size_t(len(names)), out)
        return status, [x.hex() for x in out]  # bit for bit, nan included

    def step(self, t: float, h: float) -> int:
        return self.lib.fmi2DoStep(self.c, ctypes.c_double(t), ctypes.c_double(h), 1)

    def step_status(self):
        t, terminated = ctypes.c_double(), ctypes.c_int()
        s1 = self.lib.fmi2GetRealStatus(self.c, LAST_SUCCESSFUL_TIME, ctypes.byref(t))
        s2 = self.lib.fmi2GetBooleanStatus(self.c, TERMINATED, ctypes.byref(terminated))
        return s1, t.value.hex(), s2, terminated.value

    def messages(self):
        return [(r.status, r.message.replace(f"'{self.name}'", "'NAME'")) for r in self.log]

    def close(self, initialized: bool = True):
        if initialized:  # fmi2Terminate ends an initialized instance (FMI 2.0): one only instantiated is just freed
            self.slave.terminate()
        self.slave.freeInstance()
        _LIVE.pop(self.name, None)


def _input_value(port, k: int) -> float:
    lo = -1.0 if port.min is None else port.min
    hi = 1.0 if port.max is None else port.max
    if math.isinf(hi - lo):
        hi = lo + 1.0
    return lo + (hi - lo) * (0.45 + 0.1 * math.sin(0.3 * k))  # inside the range, moving


def _script(inst: Opened, cls, steps: int = 30, bad_at: int | None = 12):
    """Calls of a co-simulation, and everything they answer (values, statuses, the step
    status, how many messages have arrived): inputs in range, then (at ``bad_at``) one
    that is not finite, which the FMU refuses and the next step discards."""
    inputs = [p for p in cls.PORTS if p.causality == "input" and p.type == "Real"]
    outputs = [p.name for p in cls.PORTS if p.causality == "output" and p.type == "Real"]
    h = cls.DEFAULT_STEP
    seen = []
    inst.slave.setupExperiment(startTime=0.0)
    inst.slave.enterInitializationMode()
    inst.slave.exitInitializationMode()
    seen.append(("status before a step", inst.step_status()))
    for k in range(steps):
        t = k * h
        if inputs:
            values = [_input_value(p, k) for p in inputs]
            if k == bad_at:
                values[0] = math.nan
            seen.append(("set", inst.set([p.name for p in inputs], values), len(inst.log)))
        seen.append(("get", inst.get(outputs), len(inst.log)))
        seen.append(("step", inst.step(t, h), inst.step_status(), len(inst.log)))  # messages arrive with their call
        if seen[-1][1] == DISCARD:
            break  # a discarded step ends the script as it ends a co-simulation
    seen.append(("get after", inst.get(outputs)))
    return seen


@pytest.mark.parametrize("name", sorted(FMU_CLASSES))
def test_the_direct_calls_answer_as_pythonfmus_path_does(name, fmu_dir):
    fmu = str(fmu_dir / f"{name}.fmu")
    cls = fmu_class(name)
    direct, plain = Opened(fmu, f"{name}-direct", True), Opened(fmu, f"{name}-plain", False)
    try:
        assert direct.direct() and not plain.direct()
        a, b = _script(direct, cls), _script(plain, cls)
        assert a == b
        # the script ran: steps succeeded; where the FMU has inputs, the bad one was refused and discarded
        assert ("step", OK) in [s[:2] for s in a]
        if any(p.causality == "input" for p in cls.PORTS):
            assert a[-2][1] == DISCARD and a[-2][2][3] == 1  # discarded, and the FMU asks to terminate
            assert direct.messages() == plain.messages() and any("is not finite" in m for _, m in direct.messages())
        else:  # no input to make bad: every step succeeds
            assert all(s[1] == OK for s in a if s[0] == "step")
    finally:
        direct.close()
        plain.close()


def test_after_reset_the_direct_calls_reach_the_new_slave(fmu_dir):
    fmu = str(fmu_dir / "KneeLoad.fmu")
    cls = fmu_class("KneeLoad")
    used, fresh = Opened(fmu, "knee-reset", True), Opened(fmu, "knee-fresh", True)
    try:
        _script(used, cls, steps=20, bad_at=None)
        used.slave.reset()  # pythonfmu constructs a new slave; fmpy raises on a failed status
        assert used.direct()
        # the old slave, still at t = 0.02 s, would refuse a step from 0 (and keep its state)
        assert _script(used, cls, steps=20, bad_at=None) == _script(fresh, cls, steps=20, bad_at=None)
    finally:
        used.close()
        fresh.close()


class Boom(BaseException):
    """Escapes a slave's own error handling, as an interrupt would."""


def _slave_named(instance_name: str):
    """The slave of an instance. An FMU runs the copy of the package it carries, under a
    private name, so its slaves are instances of that copy's PmexoSlave, not of this process's."""
    import gc

    found = [o for o in gc.get_objects() if isinstance(o, Fmi2Slave) and getattr(o, "instance_name", None) == instance_name]
    assert len(found) == 1 and [c.__name__ for c in type(found[0]).__mro__ if c.__name__ == "PmexoSlave"]
    assert not isinstance(found[0], PmexoSlave)
    return found[0]


def test_a_method_that_raises_gives_fmi2fatal_with_the_exception_as_pythonfmu_does(fmu_dir):
    fmu = str(fmu_dir / "KneeLoad.fmu")
    direct, plain = Opened(fmu, "knee-boom-direct", True), Opened(fmu, "knee-boom-plain", False)
    try:
        got = []
        for inst in (direct, plain):
            inst.slave.setupExperiment(startTime=0.0)
            inst.slave.enterInitializationMode()
            inst.slave.exitInitializationMode()

            def advance(t, h):
                raise Boom("the model blew up")

            _slave_named(inst.name).advance = advance
            status = inst.step(0.0, 1e-3)
            s1, last, s2, terminated = inst.step_status()
            got.append((status, s1, math.isnan(float.fromhex(last)), s2, terminated))
        assert got[0] == got[1] == (FATAL, OK, True, OK, 0)  # no step ever succeeded: the last successful time is nan
        for inst in (direct, plain):
            fatal = [m for s, m in inst.messages() if s == "fatal"]
            assert len(fatal) == 1 and "[doStep]" in fatal[0] and "Boom('the model blew up')" in fatal[0]
    finally:
        # No call may follow fmi2Fatal, not even fmi2FreeInstance: the instances stay. (pythonfmu's
        # library has already released its references to the slave, and would release them
        # again on a free, which corrupts the heap of this process.)
        _LIVE.pop(direct.name, None)
        _LIVE.pop(plain.name, None)


def test_a_slave_that_is_not_the_only_one_constructed_is_not_taken(fmu_dir, monkeypatch):
    """Two registrations during one fmi2Instantiate (a slave that makes another) leave it
    unclear which one pythonfmu calls: the loader takes neither, and every call goes
    through pythonfmu's library, with the same answers."""
    fmu = str(fmu_dir / "MuscleForce.fmu")
    cls = fmu_class("MuscleForce")
    first = Opened(fmu, "force-first", True)  # imports the FMU's copy of the package
    try:
        assert first.direct()
        # the FMU's copy of components/shared/base.py, from its slave's module (<copy>.components.muscle_force.slave)
        base = sys.modules[type(_slave_named("force-first")).__module__.rsplit(".", 2)[0] + ".shared.base"]
    finally:
        first.close(initialized=False)
    once = base._hand_to_loader
    monkeypatch.setattr(base, "_hand_to_loader", lambda slave: (once(slave), once(slave)))
    twice, plain = Opened(fmu, "force-twice", True), Opened(fmu, "force-plain", False)
    try:
        assert not twice.direct()
        assert _script(twice, cls) == _script(plain, cls)
    finally:
        twice.close()
        plain.close()
