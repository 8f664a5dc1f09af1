"""The FMUs' boundary against hostile and careless hosts, as a plain fmpy low-level host sees it.

- ``fmuResourceLocation`` is parsed by the loader as a file URI: any folder name a file
  system allows works (non-ASCII, ':', '%', '#', '?', a space, bytes that are not UTF-8),
  and a malformed or NULL location is refused with NULL and a logged message, never a crash;
- every FMI misuse returns fmi2Error from the call itself, with its message; a wrong GUID
  and a model-exchange instantiation are refused;
- the loader checks at load every function it forwards to pythonfmu's library, and its
  instances run on several threads at once.
"""

import ctypes
import math
import os
import shutil
import subprocess
import sys
import textwrap
import threading
from pathlib import Path
from types import SimpleNamespace

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from orchestration.fmi import _LIVE, _callbacks

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the loader is the linux64 binary")

ROOT = Path(__file__).resolve().parents[1]
OK, ERROR = 0, 3
NASTY = "tü a:b%25c#d?e%20f file:"
"""A folder name with each character pythonfmu's own library mangles or crashes on."""


def _run_gait(fmu_dir, out: Path, tmpdir: bytes | None) -> bytes:
    env = dict(os.environb)
    if tmpdir is not None:
        env[b"TMPDIR"] = tmpdir
    r = subprocess.run([sys.executable, "-m", "pmexo_fmu.interfaces.cli", "run", "gait", "--stop-time", "0.3", "--fmu-dir",
                        str(fmu_dir), "--out", str(out), "-q", "--no-figure"], env=env, capture_output=True)
    assert r.returncode == 0, (r.returncode, r.stderr.decode(errors="replace"))  # -11 was the segfault
    return (out / "results.csv").read_bytes()


@pytest.mark.parametrize("name", [NASTY.encode(), b"not-utf8-\xff\xfe"], ids=["reserved-characters", "not-utf8"])
def test_a_run_under_a_temporary_folder_of_any_legal_name_gives_the_same_results(name, fmu_dir, tmp_path):
    folder = os.fsencode(tmp_path) + b"/" + name
    os.mkdir(folder)
    assert _run_gait(fmu_dir, tmp_path / "odd", folder) == _run_gait(fmu_dir, tmp_path / "plain", None)


class Host:
    """One FMU loaded by fmpy from a given folder, its FMI functions called bare (statuses as ints)."""

    def __init__(self, fmu, folder=None, name="boundary"):
        self.md = read_model_description(fmu)
        self.folder = folder or extract(fmu)
        self.name, self.log = name, []
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        _LIVE[name] = SimpleNamespace(log=self.log)
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=self.folder, instanceName=name,
                               modelIdentifier=self.md.coSimulation.modelIdentifier)
        self.lib = ctypes.CDLL(self.slave.dll._name, handle=self.slave.dll._handle)
        self.c = None

    def instantiate(self, resources=..., guid=..., kind=1):
        uri = Path(self.folder, "resources").as_uri().encode() if resources is ... else resources
        f = self.lib.fmi2Instantiate
        f.restype = ctypes.c_void_p
        c = f(self.name.encode(), kind, (self.md.guid if guid is ... else guid).encode() if guid is not None else None,
              uri, ctypes.byref(_callbacks()), 0, 1)
        self.c = ctypes.c_void_p(c) if c else None
        return c

    def errors(self):
        return [r.message for r in self.log if r.status in ("error", "fatal")]

    def call(self, function, *args):
        return getattr(self.lib, function)(self.c, *args)

    def reals(self, names, values=None):
        vrs = [self.vr[n] if isinstance(n, str) else n for n in names]
        vr = (ctypes.c_uint * len(vrs))(*vrs)
        if values is None:
            out = (ctypes.c_double * len(vrs))()
            return self.call("fmi2GetReal", vr, ctypes.c_size_t(len(vrs)), out)
        return self.call("fmi2SetReal", vr, ctypes.c_size_t(len(vrs)), (ctypes.c_double * len(vrs))(*values))

    def setup(self, start=0.0, stop=None, tolerance=None):
        return self.call("fmi2SetupExperiment", tolerance is not None, ctypes.c_double(tolerance or 0.0),
                         ctypes.c_double(start), stop is not None, ctypes.c_double(stop or 0.0))

    def initialized(self):
        assert self.setup() == OK and self.call("fmi2EnterInitializationMode") == OK
        assert self.call("fmi2ExitInitializationMode") == OK
        return self

    def close(self):
        _LIVE.pop(self.name, None)
        if self.c:
            self.lib.fmi2FreeInstance(self.c)


@pytest.fixture
def host(fmu_dir):
    made = []

    def make(fmu="KneeLoad", **kw):
        h = Host(str(fmu_dir / f"{fmu}.fmu"), **kw)
        made.append(h)
        return h

    yield make
    for h in made:
        h.close()


def test_an_fmu_unzipped_under_any_legal_name_instantiates_and_takes_the_direct_calls(host, tmp_path):
    for name in (NASTY.encode(), b"x-\xff"):
        folder = os.fsdecode(os.fsencode(tmp_path) + b"/" + name)
        shutil.copytree(host().folder, folder)
        h = host(folder=folder, name=f"odd-{len(name)}")
        assert h.instantiate(), h.log
        assert h.lib.pmexo_fmi_direct(h.c) == 1  # the slave found its loader, and the fast path stands
        h.initialized()
        assert h.reals(["tau"], [1.0]) == OK and h.call("fmi2DoStep", ctypes.c_double(0.0), ctypes.c_double(1e-3),
                                                       1) == OK


@pytest.mark.parametrize("uri, says", [
    (None, "fmuResourceLocation is NULL"),
    (b"", "is not a file URI"),
    (b"http://example.org/resources", "is not a file URI"),
    (b"file://elsewhere/tmp/resources", "names another host"),
    (b"file:relative/resources", "is not an absolute file URI"),
    (b"file://", "has no path"),
    (b"file:///tmp/%zz/resources", "is not followed by two hexadecimal digits"),
    (b"file:///tmp/%4", "is not followed by two hexadecimal digits"),
    (b"file:///tmp/a%00b", "encodes a NUL byte"),
    (b"file:///no/such/folder/resources", "is not a folder"),
    (b"file:///etc/hostname", "is not a folder"),
])
def test_a_malformed_or_null_resource_location_is_refused_with_null_and_a_message(uri, says, host):
    h = host()
    assert h.instantiate(resources=uri) is None
    assert any(says in m for m in h.errors()), h.log


def test_a_wrong_guid_and_a_model_exchange_instantiation_are_refused(host):
    h = host()
    assert h.instantiate(guid="{00000000-0000-0000-0000-000000000000}") is None
    assert any("is not this FMU's GUID" in m and h.md.guid in m for m in h.errors()), h.log
    assert h.instantiate(guid=None) is None
    assert h.instantiate(kind=0) is None
    assert any("fmuType 0 (model exchange): this FMU is for co-simulation only" in m for m in h.errors())
    assert h.instantiate()  # the same host, with what the model description says: instantiated


# -- misuse: fmi2Error from the call itself, with its message ----------------------------------------

def _misuses():
    out = {}

    def case(f):
        out[f.__name__] = f
        return f

    @case
    def set_an_output(h):
        return h.initialized().reals(["theta"], [0.1]), "'theta' is an output: it cannot be set"

    @case
    def get_an_unknown_reference(h):
        return h.initialized().reals([9999]), "value reference 9999: no variable"

    @case
    def set_an_unknown_reference(h):
        return h.initialized().reals([9999], [1.0]), "value reference 9999: no variable"

    @case
    def set_a_fixed_parameter_after_initialization(h):
        return h.initialized().reals(["J"], [0.5]), "parameter J is fixed"

    @case
    def get_an_integer_of_a_real(h):
        vr, out = (ctypes.c_uint * 1)(h.vr["theta"]), (ctypes.c_int * 1)()
        return h.initialized().call("fmi2GetInteger", vr, ctypes.c_size_t(1), out), "'theta' is not Integer"

    @case
    def terminate_twice(h):
        assert h.initialized().call("fmi2Terminate") == OK
        return h.call("fmi2Terminate"), "fmi2Terminate called twice"

    @case
    def enter_initialization_twice(h):
        assert h.setup() == OK and h.call("fmi2EnterInitializationMode") == OK
        return h.call("fmi2EnterInitializationMode"), "fmi2EnterInitializationMode called twice"

    @case
    def exit_without_enter(h):
        assert h.setup() == OK
        return h.call("fmi2ExitInitializationMode"), "fmi2ExitInitializationMode called without"

    @case
    def setup_stop_before_start(h):
        return h.setup(start=1.0, stop=0.5), "stop time 0.5 s is not a finite time at or after the start time 1.0"

    @case
    def setup_nan_tolerance(h):
        return h.setup(tolerance=math.nan), "tolerance nan is not a finite number"

    @case
    def step_before_initialization(h):
        assert h.setup() == OK
        return h.call("fmi2DoStep", ctypes.c_double(0.0), ctypes.c_double(1e-3), 1), \
            "fmi2DoStep called before fmi2ExitInitializationMode"

    @case
    def get_fmu_state(h):
        state = ctypes.c_void_p()
        return h.initialized().call("fmi2GetFMUstate", ctypes.byref(state)), \
            "fmi2GetFMUstate is not supported: the model description has canGetAndSetFMUstate false"

    @case
    def get_directional_derivative(h):
        vr, d = (ctypes.c_uint * 1)(h.vr["theta"]), (ctypes.c_double * 1)()
        return h.initialized().call("fmi2GetDirectionalDerivative", vr, ctypes.c_size_t(1), vr, ctypes.c_size_t(1),
                                    d, d), "providesDirectionalDerivative false"

    return out


MISUSES = _misuses()


@pytest.mark.parametrize("switch", ["all", "none"], ids=["direct-calls", "pythonfmu-calls"])
@pytest.mark.parametrize("misuse", sorted(MISUSES))
def test_each_fmi_misuse_returns_fmi2error_from_the_call_with_its_message(misuse, switch, host, monkeypatch):
    monkeypatch.setenv("PMEXO_FAST_PATHS", switch)
    h = host(name=f"misuse-{misuse}-{switch}")
    assert h.instantiate(), h.log
    assert h.lib.pmexo_fmi_direct(h.c) == (switch == "all")
    status, says = MISUSES[misuse](h)
    assert status == ERROR, (status, h.log)
    assert any(says in m for m in h.errors()), h.log


def test_a_correct_sequence_answers_ok_throughout(host):
    h = host(name="well-used")
    assert h.instantiate()
    assert h.setup(0.0, 1.0, 1e-6) == OK and h.call("fmi2EnterInitializationMode") == OK
    assert h.reals(["J"], [0.3]) == OK and h.call("fmi2ExitInitializationMode") == OK  # a parameter before the end
    assert h.reals(["tau", "tau_h"], [1.0, 0.5]) == OK and h.reals(["theta", "ddtheta"]) == OK
    assert h.call("fmi2DoStep", ctypes.c_double(0.0), ctypes.c_double(1e-3), 1) == OK
    assert h.call("fmi2Terminate") == OK and not h.errors()


# -- the loader's own loose ends -------------------------------------------------------------------

STUB = r"""
/* pythonfmu's library with one FMI function missing */
void *fmi2Instantiate(void) { return 0; }
void fmi2FreeInstance(void *c) {}
int fmi2DoStep(void) { return 0; }
"""


def test_the_loader_checks_every_function_it_forwards_when_it_loads(host, tmp_path):
    h = host()
    folder = tmp_path / "stubbed"
    shutil.copytree(h.folder, folder)
    (tmp_path / "stub.c").write_text(STUB)
    subprocess.run([os.environ.get("CC", "cc"), "-shared", "-fPIC", "-o",
                    str(folder / "binaries" / "linux64" / "libpythonfmu-export.so"), str(tmp_path / "stub.c")],
                   check=True)
    script = textwrap.dedent(f"""
        import ctypes
        from types import SimpleNamespace
        from fmpy import read_model_description
        from fmpy.fmi2 import FMU2Slave
        from orchestration.fmi import _LIVE, _callbacks
        folder = {str(folder)!r}
        md = read_model_description(folder + "/modelDescription.xml")
        log = []
        _LIVE["stubbed"] = SimpleNamespace(log=log)
        s = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="stubbed")
        try:
            s.instantiate(callbacks=_callbacks(), loggingOn=True)
            print("INSTANTIATED")
        except Exception:
            pass
        print("\\n".join(r.message for r in log))
    """)
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert "INSTANTIATED" not in r.stdout
    assert "does not export the FMI 2.0 functions this FMU forwards to it; missing:" in r.stdout, r.stdout
    assert " fmi2SetupExperiment" in r.stdout and " fmi2GetReal" in r.stdout and " fmi2DoStep" not in r.stdout


def test_instances_on_several_threads_at_once_step_as_they_do_alone(fmu_dir):
    fmu = str(fmu_dir / "KneeLoad.fmu")
    folder = extract(fmu)

    def run(name, seed, out, barrier=None):
        h = Host(fmu, folder=folder, name=name)
        if barrier is not None:
            barrier.wait()  # instantiate together: registration is per thread
        assert h.instantiate(), h.log
        h.initialized()
        vr_in, vr_out = (ctypes.c_uint * 2)(h.vr["tau"], h.vr["tau_h"]), (ctypes.c_uint * 2)(h.vr["theta"],
                                                                                            h.vr["dtheta"])
        got = (ctypes.c_double * 2)()
        for k in range(300):
            u = (ctypes.c_double * 2)(math.sin(0.01 * k) * (1 + seed), 0.5)
            assert h.call("fmi2SetReal", vr_in, ctypes.c_size_t(2), u) == OK
            assert h.call("fmi2GetReal", vr_out, ctypes.c_size_t(2), got) == OK
            assert h.call("fmi2DoStep", ctypes.c_double(k * 1e-3), ctypes.c_double(1e-3), 1) == OK
            out.append((got[0].hex(), got[1].hex()))
        out.append(h.lib.pmexo_fmi_direct(h.c))
        h.close()

    names = [f"thread-{i}" for i in range(6)]
    alone = {n: [] for n in names}
    for i, n in enumerate(names):
        run(n, i, alone[n])
    for round in range(3):  # a race shows now and then: three rounds
        together = {n: [] for n in names}
        barrier = threading.Barrier(len(names))
        threads = [threading.Thread(target=run, args=(f"{n}-t{round}", i, together[n], barrier))
                   for i, n in enumerate(names)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        for n in names:
            assert together[n] == alone[n] and together[n][-1] == 1  # same bits, and each took its own slave
