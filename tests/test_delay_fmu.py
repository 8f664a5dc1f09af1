"""The Delay FMU (C, ``pmexo_fmu/build/c_delay.py``) against its equations: a delay of k
communication steps shifts a recorded signal by exactly k samples, the jitter stays within its
bound and the seed reproduces it, the sample-and-hold sender and the losses do what their
parameters say; bad parameters and misuse are refused by name; it validates, and it runs in
fmpy and in a C host with an empty environment."""

from __future__ import annotations

import ctypes
import itertools
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from orchestration import fmi
from pmexo_fmu.build.c_delay import build_delay_fmu, model_description
from pmexo_fmu.errors import PmexoError

CC = shutil.which("cc") or shutil.which("gcc")
pytestmark = pytest.mark.skipif(CC is None or not sys.platform.startswith("linux"),
                                reason="needs a C compiler on Linux")
H = 1e-3


@pytest.fixture(scope="module")
def delay_fmu(tmp_path_factory):
    return build_delay_fmu(2, tmp_path_factory.mktemp("delay"))


def status(function, *args) -> int:
    """The status of an FMI call through fmpy (which raises on fmi2Error and above)."""
    try:
        return function(*args)
    except FMICallException as exc:
        return exc.status


class Line:
    """One instance of the Delay FMU through fmpy, stepped by hand, with the messages it logs."""

    def __init__(self, fmu: Path, **parameters):
        self.md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.name = _instance_name()
        self.f = FMU2Slave(guid=self.md.guid, unzipDirectory=extract(str(fmu)),
                           modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=self.name)
        self.f.instantiate(loggingOn=True, callbacks=fmi._callbacks())
        self.statuses = [self.set(name, value) for name, value in parameters.items()]
        self.f.setupExperiment(startTime=0.0)
        self.f.enterInitializationMode()
        self.f.exitInitializationMode()

    def set(self, name, value) -> int:
        vr = (ctypes.c_uint * 1)(self.vr[name])
        if isinstance(value, bool):
            return status(self.f.fmi2SetBoolean, self.f.component, vr, 1, (ctypes.c_int * 1)(int(value)))
        if isinstance(value, int):
            return status(self.f.fmi2SetInteger, self.f.component, vr, 1, (ctypes.c_int * 1)(value))
        return status(self.f.fmi2SetReal, self.f.component, vr, 1, (ctypes.c_double * 1)(value))

    def run(self, u: np.ndarray, h: float = H) -> tuple[np.ndarray, list[int]]:
        """y[n] read at t_n after u[n] is set there (direct feedthrough), and each step's status."""
        ys, statuses, t = [], [], 0.0
        for n, x in enumerate(u):
            self.f.setReal([self.vr["u1"], self.vr["u2"]], [float(x), -float(x)])
            ys.append(self.f.getReal([self.vr["y1"], self.vr["y2"]]))
            statuses.append(status(self.f.fmi2DoStep, self.f.component, t, h, True))
            t = (n + 1) * h
        return np.array(ys), statuses

    @property
    def messages(self) -> list[str]:
        return _messages(self.name)

    def counters(self) -> list[int]:
        return self.f.getInteger([self.vr["samples_lost"], self.vr["samples_dropped"]])

    def close(self):
        self.f.terminate()
        self.f.freeInstance()


_NAMES = itertools.count()


def _instance_name() -> str:
    return f"bus{next(_NAMES)}"


def _messages(name: str) -> list[str]:
    """What the instance ``name`` logged, through the master's process-wide callbacks (fmpy's logger
    proxy keeps one logger per process: a test's own would be freed while later FMUs log)."""
    return [r.message for r in fmi._ORPHANS if r.instance == name]


SIGNAL = np.random.default_rng(7).normal(size=60)


def test_it_validates_and_declares_each_output_depending_on_its_input(delay_fmu):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(delay_fmu)) == []
    md = read_model_description(str(delay_fmu))
    assert md.coSimulation.modelIdentifier == "Delay2"
    deps = {u.variable.name: [d.name for d in u.dependencies] for u in md.outputs}
    assert deps == {"y1": ["u1"], "y2": ["u2"], "samples_lost": [], "samples_dropped": []}
    units = {v.name: v.unit for v in md.modelVariables if v.causality == "parameter"}
    assert units["delay"] == units["jitter"] == units["hold_period"] == "s"


@pytest.mark.parametrize("k", [0, 1, 3, 10])
def test_a_delay_of_k_steps_shifts_the_signal_by_exactly_k_samples(delay_fmu, k):
    line = Line(delay_fmu, delay=k * H)
    y, statuses = line.run(SIGNAL)
    line.close()
    assert set(statuses) == {0}
    expected = np.concatenate([np.full(k, SIGNAL[0]), SIGNAL[:len(SIGNAL) - k]])  # the line starts full
    assert np.array_equal(y[:, 0], expected) and np.array_equal(y[:, 1], -expected)


def test_the_jitter_stays_within_its_bound_keeps_the_order_and_the_seed_reproduces_it(delay_fmu):
    u = np.arange(400.0)  # each sample's value is the step it was sent at
    runs = {}
    for seed in (1, 1, 2):
        line = Line(delay_fmu, delay=8 * H, jitter=3 * H, seed=seed)
        y, _ = line.run(u)
        runs.setdefault(seed, []).append(y[:, 0])
        line.close()
    y = runs[1][0]
    age = u - y  # steps since the sample on the outputs was sent
    assert np.array_equal(runs[1][0], runs[1][1]) and not np.array_equal(runs[1][0], runs[2][0])
    settled = age[12:]
    assert settled.min() >= 8 - 3 and settled.max() <= 8 + 3 and np.all(np.diff(y) >= 0)
    assert len(set(settled)) >= 5  # it does jitter: ages over the whole band, not one value


def test_drop_late_drops_a_sample_a_newer_one_overtook_and_counts_it(delay_fmu):
    u = np.arange(300.0)
    line = Line(delay_fmu, delay=5 * H, jitter=5 * H, seed=3, drop_late=True)
    y, _ = line.run(u)
    lost, dropped = line.counters()
    line.close()
    assert np.all(np.diff(y[:, 0]) >= 0) and lost == 0 and dropped > 0
    fifo = Line(delay_fmu, delay=5 * H, jitter=5 * H, seed=3)
    fifo.run(u)
    assert fifo.counters() == [0, 0]
    fifo.close()


def test_sample_and_hold_and_losses(delay_fmu):
    u = np.arange(30.0)
    line = Line(delay_fmu, delay=2 * H, hold_period=3 * H)
    y, _ = line.run(u)
    line.close()
    assert list(y[:12, 0]) == [0, 0, 0, 0, 0, 3, 3, 3, 6, 6, 6, 9]  # sent at 0, 3, 6 ms, 2 ms on the way
    line = Line(delay_fmu, delay=1 * H, loss_probability=0.5, seed=4)
    y, _ = line.run(np.arange(2000.0))
    lost, _ = line.counters()
    line.close()
    assert 850 < lost < 1150  # half of 2000 samples, within a few standard deviations
    assert set(np.diff(y[:, 0])) <= {0.0} | {float(n) for n in range(1, 40)}


@pytest.mark.parametrize("name, value, says", [
    ("delay", -0.001, "parameter delay = -0.001 is outside its range [0, inf) s"),
    ("jitter", float("nan"), "parameter jitter = nan is outside its range [0, inf) s"),
    ("loss_probability", 1.0, "parameter loss_probability = 1.0 is outside its range [0, 1)"),
])
def test_a_parameter_outside_its_range_is_refused_at_the_call_by_name(delay_fmu, name, value, says):
    line = Line(delay_fmu, **{name: value})
    assert line.statuses == [3]  # fmi2Error at the call
    line.close()
    assert any(says in m and f"Delay2 '{line.name}'" in m for m in line.messages), line.messages


@pytest.mark.parametrize("parameters, says", [
    ({"delay": 0.0025}, "parameter delay = 0.0025 s is not a whole multiple of the communication step 0.001 s"),
    ({"delay": 0.002, "hold_period": 0.0015}, "parameter hold_period = 0.0015 s is not a whole multiple"),
    ({"delay": 0.002, "jitter": 0.003}, "jitter = 0.003 s is larger than delay = 0.002 s"),
])
def test_a_delay_the_step_cannot_give_is_a_discarded_step_that_names_it(delay_fmu, parameters, says):
    line = Line(delay_fmu, **parameters)
    _, statuses = line.run(SIGNAL[:2])
    line.close()
    assert statuses[0] == 2  # fmi2Discard
    assert any(says in m for m in line.messages), line.messages


def test_misuse_is_an_error_at_the_call_and_a_second_free_a_message(delay_fmu):
    name = _instance_name()
    md = read_model_description(str(delay_fmu))
    f = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(delay_fmu)), modelIdentifier="Delay2", instanceName=name)
    f.instantiate(loggingOn=True, callbacks=fmi._callbacks())
    one = (ctypes.c_double * 1)(1.0)
    assert status(f.fmi2DoStep, f.component, 0.0, H, True) == 3  # before initialization
    assert status(f.fmi2SetReal, f.component, (ctypes.c_uint * 1)(99), 1, one) == 3
    assert status(f.fmi2SetupExperiment, f.component, 1, float("nan"), 0.0, 0, 0.0) == 3
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()
    assert status(f.fmi2SetReal, f.component, (ctypes.c_uint * 1)(2), 1, one) == 3  # y1: an output
    assert status(f.fmi2SetReal, f.component, (ctypes.c_uint * 1)(4), 1, one) == 3  # delay: fixed now
    assert status(f.fmi2DoStep, f.component, 0.5, H, True) == 3  # a jump in time
    component = f.component
    f.terminate()
    f.fmi2FreeInstance(component)
    f.fmi2FreeInstance(component)  # recognised, not a crash
    joined = "\n".join(_messages(name))
    for says in ("fmi2DoStep called before fmi2ExitInitializationMode", "value reference 99: no variable",
                 "'y1' is an output: it cannot be set", "parameter delay is fixed",
                 "tolerance nan is not a finite number >= 0",
                 "a co-simulation FMU cannot jump in time", "fmi2FreeInstance on an instance that fmi2FreeInstance "
                 "has freed"):
        assert says in joined, says


def test_channels_outside_the_range_are_refused_by_name(tmp_path):
    for bad in (0, 65, 2.0, True):
        with pytest.raises(PmexoError, match=r"Delay FMU: channels = .* must be a whole number from 1 to 64"):
            build_delay_fmu(bad, tmp_path)
    assert b'modelIdentifier="Delay5"' in model_description(5, "{g}")
    assert b'<Real unit="Pa"/>' in model_description(2, "{g}", ("rad", "Pa"))
    with pytest.raises(PmexoError, match="units .* must be one unit a channel"):
        model_description(2, "{g}", ("rad", "furlong"))


def test_it_runs_in_a_c_host_with_no_environment_and_shifts_a_recorded_signal(delay_fmu, fmu_dir, tmp_path):
    """GaitReference (a Python FMU through its loader) feeds the knee reference through the
    Delay FMU in the C master of tests/c_host, under ``env -i``: y1 is theta_ref 7 ticks late."""
    exe = tmp_path / "cosim_host"
    here = Path(__file__).parent
    subprocess.run([CC, "-O1", "-o", str(exe), str(here / "c_host" / "cosim_host.c"), "-ldl"], check=True)
    lines = []
    for name, fmu in (("reference", Path(fmu_dir) / "GaitReference.fmu"), ("bus", delay_fmu)):
        md = read_model_description(str(fmu))
        lines.append(f"fmu {name} {extract(str(fmu))} {md.coSimulation.modelIdentifier} {md.guid} 1")
    ref_md = {v.name: v for v in read_model_description(str(Path(fmu_dir) / "GaitReference.fmu")).modelVariables}
    bus_md = {v.name: v for v in read_model_description(str(delay_fmu)).modelVariables}
    lines += [f"start 1 R {bus_md['delay'].valueReference} 0.007", "slots 2",
              f"op get 0 R {ref_md['theta_ref'].valueReference} 0",
              f"op set 1 R {bus_md['u1'].valueReference} 0 1.0 0.0",
              f"op get 1 R {bus_md['y1'].valueReference} 1",
              "run 0.001 200 1 0 1"]
    plan = tmp_path / "plan.txt"
    plan.write_text("\n".join(lines) + "\n")
    r = subprocess.run([str(exe), str(plan)], capture_output=True, text=True, env={"PATH": "/usr/bin:/bin"},
                       timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    rows = np.array([[float(x) for x in line.split()] for line in r.stdout.splitlines() if line])
    theta, y = rows[:, 1], rows[:, 2]
    assert np.ptp(theta) > 0.01
    assert np.array_equal(y[7:], theta[:-7]) and np.all(y[:7] == theta[0])


def test_its_page_is_current_and_it_reproduces_its_reference_result(delay_fmu):
    from pmexo_fmu.docgen.delay_page import CSV, PAGE, ROOT, document, reference_result

    assert (ROOT / PAGE).read_text() == document(), "regenerate with: python -m pmexo_fmu.docgen.delay_page"
    ref = np.genfromtxt(ROOT / CSV, delimiter=",", names=True)
    res = reference_result(str(delay_fmu))
    assert ref.dtype.names == res.dtype.names and len(ref) == len(res) > 50
    for col in ref.dtype.names:
        np.testing.assert_array_equal(res[col], ref[col], err_msg=col)
    assert np.ptp(res["y1"]) > 1.0


@pytest.mark.parametrize("delay, jitter, seed", [(0, 0, 1), (4, 0, 1), (6, 3, 5), (5, 5, 9)])
def test_the_monolithic_engines_delay_line_is_the_fmus_law_sample_for_sample(delay_fmu, delay, jitter, seed):
    from pmexo_fmu.system.bus import DelayLine

    u = np.random.default_rng(seed).normal(size=300)
    line = Line(delay_fmu, delay=delay * H, jitter=jitter * H, seed=seed)
    y, _ = line.run(u)
    line.close()
    py = DelayLine(delay * H, jitter * H, seed)
    expected = np.array([py.at(n * H, (x, -x)) for n, x in enumerate(u)])
    assert np.array_equal(y, expected)
