"""The three fast paths against their plain paths, and what they rest on.

- the slaves' generated value exchange (``pmexo_fmu/components/shared/exchange.py``) against
  pythonfmu's own ``get_real``/``set_real``;
- the loader's direct step calls (``pmexo_fmu/build/loader.c``) against pythonfmu's
  library;
- the master's bare C calls (``orchestration/bare_calls.py``) against fmpy's wrappers.

``PMEXO_FAST_PATHS`` switches each one (docs/using-fmus.md, docs/cosimulation.md). The
whole closed loop is run with each position as a real ``pmexo`` process and the recorded
results compared bit for bit; an exception in each function the loader forwards directly
must reach the host as fmi2Fatal with its message; fmpy must still have every private
attribute the master reads.
"""

import ctypes
import os
import subprocess
import sys
import tomllib
from pathlib import Path
from types import SimpleNamespace

import fmpy
import pytest
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave

from orchestration.bare_calls import FMPY_INTERNALS, fast_calls_enabled, fmi_function
from orchestration.errors import OrchestrationError
from orchestration.fmi import _LIVE, FmuInstance, _callbacks, unzipped
from pmexo_fmu.components.shared.exchange import fast_paths

from test_loader_direct import Opened, _slave_named

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the loader is the linux64 binary")

ROOT = Path(__file__).resolve().parents[1]
OK, FATAL = 0, 4


def _run(fmu_dir, out: Path, switch: str | None, *args) -> bytes:
    env = dict(os.environ)
    env.pop("PMEXO_FAST_PATHS", None)
    if switch is not None:
        env["PMEXO_FAST_PATHS"] = switch
    r = subprocess.run([sys.executable, "-m", "pmexo_fmu.interfaces.cli", "run", *args, "--fmu-dir", str(fmu_dir), "--out",
                        str(out), "-q", "--no-figure"], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return (out / "results.csv").read_bytes()


@pytest.mark.parametrize("args", [("gait", "--stop-time", "1.5"),
                                  ("compliance", "--set", "human=obstruct", "--set", "cycles=2",
                                   "--set", "sensors=realistic"),
                                  ("gait", "--stop-time", "1.0", "--set", "controller=c"),
                                  ("gait", "--stop-time", "1.0", "--algorithm", "jacobi"),
                                  ("gait", "--stop-time", "1.0", "--pneumatics-step", "0.0005", "--mechanics-step",
                                   "0.002"),
                                  ("gait", "--stop-time", "1.0", "--set", "sensing_delay_ms=5", "--set",
                                   "actuation_delay_ms=3", "--set", "jitter_ms=2")],
                         ids=["gait", "obstruct-realistic", "c-controller", "jacobi", "steps-0.5-2ms", "delayed"])
def test_the_closed_loop_records_the_same_bits_with_every_fast_path_off(args, fmu_dir, tmp_path):
    fast = _run(fmu_dir, tmp_path / "fast", None, *args)
    assert fast.count(b"\n") > 100  # a run, recorded
    assert _run(fmu_dir, tmp_path / "plain", "none", *args) == fast


@pytest.mark.parametrize("keep", ["loader,master", "exchange,master", "exchange,loader"],
                         ids=["exchange-off", "loader-off", "master-off"])
def test_each_fast_path_off_alone_records_the_same_bits(keep, fmu_dir, tmp_path):
    args = ("gait", "--stop-time", "1", "--set", "sensors=realistic")
    assert _run(fmu_dir, tmp_path / keep, keep, *args) == _run(fmu_dir, tmp_path / "fast", "all", *args)


# -- the switch takes effect, and refuses what it does not know -------------------------------------

@pytest.mark.parametrize("value, expected", [
    (None, {"exchange", "loader", "master"}), ("", {"exchange", "loader", "master"}),
    ("all", {"exchange", "loader", "master"}), ("1", {"exchange", "loader", "master"}),
    ("none", set()), ("0", set()), ("master", {"master"}), (" loader , exchange ", {"loader", "exchange"}),
])
def test_the_switch_reads_as_documented(value, expected, monkeypatch):
    if value is None:
        monkeypatch.delenv("PMEXO_FAST_PATHS", raising=False)
    else:
        monkeypatch.setenv("PMEXO_FAST_PATHS", value)
    assert fast_paths() == expected
    assert fast_calls_enabled() == ("master" in expected)


def _instance(fmu_dir, name):
    inst = FmuInstance(str(fmu_dir / "KneeLoad.fmu"), name)
    lib = ctypes.CDLL(inst.slave.dll._name, handle=inst.slave.dll._handle)
    slave = _slave_named(name)
    return inst, bool(lib.pmexo_fmi_direct(ctypes.c_void_p(inst.slave.component))), slave


@pytest.mark.parametrize("value", ["all", "none", "exchange", "loader", "master"])
def test_each_instance_takes_the_paths_the_switch_keeps(value, fmu_dir, monkeypatch):
    monkeypatch.setenv("PMEXO_FAST_PATHS", value)
    keep = fast_paths()
    inst, direct, slave = _instance(fmu_dir, f"knee-switch-{value}")
    try:
        inst.setup(0.0)
        inst.enter_initialization()
        inst.exit_initialization()
        for _ in range(2):
            inst.set({"tau": 1.0, "tau_h": 0.5})
            inst.get(["theta", "ddtheta"])
        assert direct == ("loader" in keep)
        assert slave.fast_exchange == ("exchange" in keep)
        assert bool(slave._get_plans) == bool(slave._set_plans) == ("exchange" in keep)  # plans made only when fast
        assert fmi_function(inst, "fmi2DoStep", fast_calls_enabled())[2] == ("master" in keep)
    finally:
        inst.free()


def test_a_word_that_names_no_fast_path_is_refused_by_each_part_by_name(fmu_dir, monkeypatch):
    monkeypatch.setenv("PMEXO_FAST_PATHS", "exchange,turbo")
    with pytest.raises(ValueError, match="'turbo' is not a fast path"):
        fast_paths()
    with pytest.raises(OrchestrationError, match="'turbo' is not a fast path"):
        fast_calls_enabled()
    # the loader refuses the instance (NULL) and logs why
    with pytest.raises(OrchestrationError, match="could not instantiate") as info:
        FmuInstance(str(fmu_dir / "KneeLoad.fmu"), "knee-turbo")
    assert info.value is not None
    # and the slave itself does, where pythonfmu's library runs it without the loader
    fmu = str(fmu_dir / "KneeLoad.fmu")
    md, folder = read_model_description(fmu), unzipped(fmu)
    log = []
    _LIVE["knee-turbo-plain"] = SimpleNamespace(log=log)
    try:
        slave = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName="knee-turbo-plain",
                          libraryPath=os.path.join(folder, "binaries", "linux64", "libpythonfmu-export.so"))
        with pytest.raises(Exception):
            slave.instantiate(callbacks=_callbacks(), loggingOn=True)
        assert any("'turbo' is not a fast path" in r.message for r in log), log
    finally:
        _LIVE.pop("knee-turbo-plain", None)


def test_the_loader_logs_why_it_refuses_a_bad_switch(fmu_dir, monkeypatch):
    monkeypatch.setenv("PMEXO_FAST_PATHS", "loader,warp")
    fmu = str(fmu_dir / "KneeLoad.fmu")
    md, folder = read_model_description(fmu), unzipped(fmu)
    log = []
    _LIVE["knee-warp"] = SimpleNamespace(log=log)
    try:
        slave = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName="knee-warp")
        with pytest.raises(Exception):
            slave.instantiate(callbacks=_callbacks(), loggingOn=True)
        assert [r.status for r in log if "'warp' is not a fast path" in r.message] == ["error"], log
    finally:
        _LIVE.pop("knee-warp", None)


# -- an exception in each function the loader forwards directly: fmi2Fatal with the message -------

class Boom(BaseException):
    """Escapes a slave's own error handling, as an interrupt would."""


class Raising(dict):
    def __getitem__(self, key):
        raise Boom("the exchange blew up")


def _raise_in(slave, function: str) -> None:
    if function == "fmi2SetReal":
        slave._set_plans = Raising()
    elif function == "fmi2GetReal":
        slave._get_plans = Raising()
    else:
        def advance(t, h):
            raise Boom("the model blew up")

        slave.advance = advance


@pytest.mark.parametrize("function", ["fmi2SetReal", "fmi2GetReal", "fmi2DoStep"])
@pytest.mark.parametrize("direct", [True, False], ids=["loader", "pythonfmu"])
def test_an_exception_in_a_directly_forwarded_function_is_fmi2fatal_with_its_message(function, direct, fmu_dir,
                                                                                     monkeypatch):
    monkeypatch.delenv("PMEXO_FAST_PATHS", raising=False)
    name = f"knee-raise-{function}-{direct}"
    inst = Opened(str(fmu_dir / "KneeLoad.fmu"), name, direct)
    try:
        assert inst.direct() == direct
        inst.slave.setupExperiment(startTime=0.0)
        inst.slave.enterInitializationMode()
        inst.slave.exitInitializationMode()
        assert inst.set(["tau"], [1.0]) == OK and inst.get(["theta"])[0] == OK and inst.step(0.0, 1e-3) == OK
        _raise_in(_slave_named(name), function)
        call = {"fmi2SetReal": lambda: inst.set(["tau"], [2.0]), "fmi2GetReal": lambda: inst.get(["theta"])[0],
                "fmi2DoStep": lambda: inst.step(1e-3, 1e-3)}[function]
        assert call() == FATAL
        fatal = [m for s, m in inst.messages() if s == "fatal"]
        tag = {"fmi2SetReal": "[setReal]", "fmi2GetReal": "[getReal]", "fmi2DoStep": "[doStep]"}[function]
        assert len(fatal) == 1 and tag in fatal[0] and "Boom(" in fatal[0] and "blew up" in fatal[0], fatal
    finally:
        _LIVE.pop(name, None)  # no call may follow fmi2Fatal, not even fmi2FreeInstance


# -- fmpy: the versions whose internals the master reads --------------------------------------------

def test_pyproject_pins_fmpy_to_the_versions_checked_and_this_one_is_among_them():
    from packaging.requirements import Requirement

    deps = [Requirement(d) for d in tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]]
    (pin,) = [d.specifier for d in deps if d.name == "fmpy"]
    # 0.3.26: the first with FMU2Slave._functions; 0.3.32: the newest whose internals were checked
    assert all(v in pin for v in ("0.3.26", "0.3.29", "0.3.32")) and not any(v in pin for v in ("0.3.25", "0.3.33"))
    assert fmpy.__version__ in pin


@pytest.mark.parametrize("name", sorted(FMPY_INTERNALS))
def test_fmpy_still_has_each_private_attribute_the_master_reads(name, fmu_dir):
    inst = FmuInstance(str(fmu_dir / "KneeLoad.fmu"), "knee-internals")
    try:
        module, _, attr = name.rpartition(".")
        if module == "fmpy.fmi2.FMU2Slave":
            assert hasattr(inst.slave, attr), f"fmpy {fmpy.__version__}: FMU2Slave has no {attr!r} any more"
            value = getattr(inst.slave, attr)
            checks = {"dll": lambda v: isinstance(v._name, str) and v._handle,
                      "_functions": lambda v: "fmi2DoStep" in v and "fmi2SetReal" in v,
                      "fmiCallLogger": lambda v: v is None,
                      "component": lambda v: isinstance(v, int) and v}
            assert checks[attr](value), f"fmpy {fmpy.__version__}: FMU2Slave.{attr} is {value!r}"
        else:
            mod = __import__(module, fromlist=["_"])
            assert hasattr(mod, attr), f"fmpy {fmpy.__version__}: {module} has no {attr!r} any more"
        assert fmi_function(inst, "fmi2DoStep", True)[2]  # the fast path is taken, not silently the wrappers
    finally:
        inst.free()
