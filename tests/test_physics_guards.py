"""Impossible physics is never "ok": the plant's bounds (docs/model.md D26).

A start state outside the bounds is refused before the run, naming the parameters it
follows from; a bound crossed during a run fails it with the component, the variable,
the time and the value: in a real ``pmexo`` process, in a plain fmpy host on a built
FMU (``fmi2Discard`` with the message) and in the monolithic engine.
"""

import ctypes
import dataclasses
import math
import re
import subprocess
import sys

import pytest
from fmpy import read_model_description
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

from orchestration.errors import SimulationError
from orchestration.fmi import unzipped
from pmexo_fmu.components.shared import bounds

OK, DISCARD = 0, 2


def pmexo(*args, cwd):
    return subprocess.run([sys.executable, "-m", "pmexo_fmu.interfaces.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300)


# -- refused before the run -------------------------------------------------------------------------

@pytest.mark.parametrize("engine", ["cosim", "monolithic"])
def test_a_start_above_the_supply_is_refused_naming_the_parameters(tmp_path, engine):
    """--set supply_kpa=201 at a 200 kPa set point starts the extensor at 334 kPa (the torque balance of
    the reference's start): refused before the run, naming the state, its value and the parameters."""
    r = pmexo("run", "gait", "--engine", engine, "--set", "supply_kpa=201", "--set", "p0_schedule_kpa=0:200",
              "--stop-time", "0.1", "--out", str(tmp_path / "out"), "--no-figure", cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    err = r.stderr
    assert "muscle_pressure.P_E = 333960." in err
    assert "at t = 0 s" in err
    assert "256.782 kPa, the supply's 201 kPa compressed adiabatically" in err  # 302 (4.368 / 4.040)^1.4 - 101
    assert "supply_kpa" in err and "p0_schedule_kpa" in err
    assert not (tmp_path / "out" / "results.csv").exists()


def test_the_bounds_themselves():
    from pmexo_fmu.components.shared.plant import PlantParams
    from pmexo_fmu.components.muscle_pressure.model import contractions, muscle_volume

    p = PlantParams()
    assert bounds.pressure_floor(p.gas) == -100.0e3  # 1 kPa absolute
    lo, hi = bounds.angle_range(p.load)
    assert math.degrees(lo) == pytest.approx(-25.0) and math.degrees(hi) == pytest.approx(130.0)
    V_F, V_E = bounds.largest_volumes(p.geometry, p.load)
    assert V_F == muscle_volume(contractions(hi, p.geometry)[0], p.geometry)  # the flexors, stretched most at 130 deg
    assert V_E == muscle_volume(contractions(lo, p.geometry)[1], p.geometry)
    # at its largest volume a side holds at most the supply; compressed, more
    assert bounds.compression_ceiling(V_E, V_E, p.gas, p.valve) == pytest.approx(606.0e3)
    assert bounds.compression_ceiling(V_E / 1.2, V_E, p.gas, p.valve) == pytest.approx(707.0e3 * 1.2 ** 1.4 - 101.0e3)
    assert bounds.compression_ceiling(V_E / 2.0, V_E, p.gas, p.valve) == 1.0e6  # the models' range
    for x in ((0.1, 0.0, 200e3, 300e3), (hi, -100.0, -100e3, 1.0e6), (0.36, 0.0, 708e3, 0.0)):
        bounds.check_plant_state(x, p)
    for x, what in (((hi * 1.0001, 0, 0, 0), "knee.theta"), ((0, 100.001, 0, 0), "knee.dtheta"),
                    ((0, 0, -100.001e3, 0), "muscle_pressure.P_F"), ((lo, 0, 0, 606.01e3), "muscle_pressure.P_E"),
                    ((0, 0, math.nan, 0), "muscle_pressure.P_F")):
        with pytest.raises(ValueError, match=re.escape(what)):
            bounds.check_plant_state(x, p)


def test_a_push_that_compresses_a_closed_flexor_above_the_supply_runs(tmp_path):
    """An 80 N m push into extension squeezes the flexors, their valve shut, to 933 kPa on the 606 kPa
    supply (within 3.5 s): a state the physics allows (D26), which the bound must not refuse (a fixed margin
    of 0.25 of the supply's absolute pressure, 783 kPa, did). With TABLE I's robust gain: the eq 43-49 gain
    (D27) fills the flexors harder against the push, beyond the models' 1 MPa range, and the run stops there."""
    import csv

    out = tmp_path / "out"
    r = pmexo("run", "compliance", "--engine", "monolithic", "--set", "human=obstruct", "--set",
              "obstruct_torque_nm=80", "--set", "p0_kpa=360", "--set", "saturation=clip", "--set", "settle_cycles=0",
              "--set", "robust_gain=table",
              "--stop-time", "3.5", "--out", str(out), "--no-figure", "-q", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    with open(out / "results.csv") as f:
        P_F = max(float(row["muscle_pressure.P_F"]) for row in csv.DictReader(f))
    assert P_F > 900.0e3


# -- crossed during a run: the FMUs through a plain fmpy host ------------------------------------------

@pytest.fixture(scope="module")
def plant_fmus(tmp_path_factory):
    from pmexo_fmu.build.fmu_set import build_fmus

    out = tmp_path_factory.mktemp("plant_fmus")
    build_fmus(out, ["KneeLoad", "MusclePressure"])
    return out


class Host:
    """A plain fmpy host: one instance, its log messages kept."""

    def __init__(self, fmu, name):
        md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.log = []

        def logger(env, instance, status, category, message):
            self.log.append((status, message.decode()))

        from fmpy import calloc, free

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._cb = cb
        self.s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped(str(fmu)),
                           modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.s.instantiate(callbacks=cb, loggingOn=True)
        self.lib = ctypes.CDLL(self.s.dll._name, handle=self.s.dll._handle)
        self.c = ctypes.c_void_p(self.s.component)

    def start(self, **parameters):
        self.s.setupExperiment(startTime=0.0)
        self.s.enterInitializationMode()
        self.set(**parameters)
        self.s.exitInitializationMode()

    def set(self, **values):
        self.s.setReal([self.vr[k] for k in values], list(values.values()))

    def get(self, name):
        return self.s.getReal([self.vr[name]])[0]

    def step(self, t, h):  # the raw status (fmpy raises on anything but OK)
        return self.lib.fmi2DoStep(self.c, ctypes.c_double(t), ctypes.c_double(h), 1)

    def messages(self):
        return "\n".join(m for _, m in self.log)

    def close(self):
        self.s.terminate()
        self.s.freeInstance()


def test_kneeload_driven_beyond_its_stops_discards_with_the_value(plant_fmus):
    """tau = 1e300 gave theta ~ 2e294 rad with status OK: now fmi2Discard naming the instance, theta,
    the time and the value, and every later step discards too."""
    h = Host(plant_fmus / "KneeLoad.fmu", "knee")
    try:
        h.start()
        h.set(tau=1e300, tau_h=0.0)
        assert h.step(0.0, 1e-3) == DISCARD
        msg = h.messages()
        assert re.search(r"KneeLoad 'knee': step at t = 0 s failed: knee\.theta = 2\.4364583\d*e\+294 is outside", msg), msg
        assert "end stops [-5, 110] deg" in msg and "(at t = 0.001 s)" in msg
        assert h.step(0.0, 1e-3) == DISCARD  # the fault stays
    finally:
        h.close()


def test_kneeload_inside_its_stops_steps_ok(plant_fmus):
    h = Host(plant_fmus / "KneeLoad.fmu", "knee")
    try:
        h.start()
        h.set(tau=5.0, tau_h=0.0)
        assert h.step(0.0, 1e-3) == OK
        assert 0.0 < h.get("theta") < 1e-4
    finally:
        h.close()


def test_kneeload_start_beyond_its_stops_is_refused(plant_fmus):
    """theta_start = 2.5 rad (143 deg) is inside the port's range but 13 deg beyond D26's margin."""
    h = Host(plant_fmus / "KneeLoad.fmu", "knee")
    try:
        h.start(theta_start=2.5)
        assert h.step(0.0, 1e-3) == DISCARD
        msg = h.messages()
        assert "invalid parameters: knee.theta_start = 2.5 is invalid: the knee must stay within its end stops" in msg
    finally:
        h.close()


def test_musclepressure_beyond_the_models_range_discards_with_the_value(plant_fmus):
    """10 kg/s into the flexors for 1 ms gives 6 MPa, finite but far beyond the models' 1 MPa."""
    h = Host(plant_fmus / "MusclePressure.fmu", "muscle_pressure")
    try:
        h.start()
        h.set(mdot_F=10.0, mdot_E=0.0, theta=0.1, dtheta=0.0)
        assert h.step(0.0, 1e-3) == DISCARD
        msg = h.messages()
        assert re.search(r"MusclePressure 'muscle_pressure': step at t = 0 s failed: muscle_pressure\.P_F = "
                         r"6065714\.17\d* is outside the model's range: a muscle pressure must lie between -100 kPa "
                         r"gauge \(1 kPa above vacuum\) and the models' range 1000 kPa \(D26\) \(at t = 0\.001 s\)",
                         msg), msg
    finally:
        h.close()


# -- crossed during a run: a real pmexo process on an SSP, and the monolithic engine ---------------------

@pytest.fixture(scope="module")
def gait_ssp(tmp_path_factory):
    out = tmp_path_factory.mktemp("ssp")
    r = pmexo("export-ssp", "gait", "--out", str(out / "gait.ssp"), "--fmu-dir", str(out / "fmus"), "-q", cwd=out)
    assert r.returncode == 0, r.stderr
    return out / "gait.ssp"


@pytest.mark.parametrize("values, named", [
    # a 1 Pa supply: the extensor's 334 kPa start is far above what it can give
    (("valve.P_s", "1"), "muscle_pressure.P_E = 333960."),
    # a knee start beyond the flexion stop's margin
    (("knee.theta_start", "2.5"), "knee.theta = 2.5"),
])
def test_an_ssp_plant_start_outside_the_bounds_is_refused_naming_its_component_variables(gait_ssp, tmp_path,
                                                                                        values, named):
    """An SSP's start values are spread over the valve (the supply), the pressures and the knee, and
    no single FMU can judge them: the run is refused before it starts, naming each of them."""
    r = pmexo("run", "--ssp", str(gait_ssp), "--start-values", *values, "--stop-time", "0.1",
              "--out", str(tmp_path / "out"), "--no-figure", cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert "the plant's start state is outside its bounds" in r.stderr and named in r.stderr
    assert f"{values[0]} = {float(values[1])!r}" in r.stderr
    assert all(v in r.stderr for v in ("valve.P_s", "muscle_pressure.P_F_start", "muscle_pressure.P_E_start",
                                       "knee.theta_start", "knee.dtheta_start"))
    assert not (tmp_path / "out").exists()


def test_a_huge_inertia_through_the_flexion_stop_fails_the_run(gait_ssp, tmp_path):
    """knee.J = 1e6 coasts through the 110 deg stop (1000 N m/rad cannot stop it) and on to 146 deg,
    where eq 9's extensor volume reaches zero (D26). Started at 126 deg, it crosses 130 deg in ~0.2 s."""
    r = pmexo("run", "--ssp", str(gait_ssp), "--start-values", "knee.J", "1e6", "knee.theta_start", "2.2",
              "--stop-time", "0.5", "--out", str(tmp_path / "out"), "--no-figure", cwd=tmp_path)
    assert r.returncode == 1, r.stderr
    m = re.search(r"knee: fmi2DoStep at t = (\S+) s returned discard: KneeLoad 'knee': step at t = \S+ s failed: "
                  r"knee\.theta = (\S+) is outside", r.stderr)
    assert m, r.stderr
    assert 0.1 < float(m.group(1)) < 0.3
    assert 2.2689 < float(m.group(2)) < 2.272


def test_the_monolithic_engine_fails_a_run_that_leaves_the_stops():
    import importlib

    sc = importlib.import_module("pmexo_fmu.system.scenarios")
    from pmexo_fmu.engines.monolithic import run_monolithic

    s = sc.build("gait", stop_time=0.5)
    x = s.initial_state
    s = dataclasses.replace(s, plant=s.plant.with_changes(load={"J": 1e6}),
                            initial_state=type(x)(2.2, x.dtheta, x.P_F, x.P_E))
    with pytest.raises(SimulationError) as info:
        run_monolithic(s)
    e = info.value
    assert (e.component, e.variable) == ("knee", "theta")
    assert 0.1 < e.time < 0.3 and 2.26893 < e.value < 2.272
    assert "end stops [-5, 110] deg with a 20 deg margin" in str(e)
