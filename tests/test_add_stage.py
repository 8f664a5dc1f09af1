"""A new stage added to the loop the documented way (docs/architecture.md, "A stage FMU"):
a stateful FMU (a first-order lag on the muscle pressures, as a transducer's) between the
pressure stage and the sensors, in a copy of the package, run by both engines: the
co-simulation steps its FMU, the monolithic engine integrates its states with the rest of
the plant from its row. The edits are counted: the goal of the loop table is three places."""

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from pmexo_fmu.build.fmu_build import PACKAGE_DIR

SOURCE = os.path.join(os.path.dirname(__file__), "fmu_sources", "pmexo_test_lag.py")
ROW = '''    Stage(
        "pressure_lag", ("PressureLag",), "pneumatics",
        lambda s, st: {"T": 5e-3, "P_F_lag_start": s.initial_state.P_F, "P_E_lag_start": s.initial_state.P_E,
                       "max_step": min(st.pneumatics, 1e-3)},
        {"P_F_lag": "flexor pressure through the transducer's lag", "P_E_lag": "extensor pressure through it"},
        None, wiring={"sensors.P_F": "pressure_lag.P_F_lag", "sensors.P_E": "pressure_lag.P_E_lag"},
        dynamics=Dynamics(("P_F", "P_E"), ("dP_F_lag", "dP_E_lag"), lambda s: 5e-3,
                          lambda x, u, p, d: fmu_class("PressureLag").rates(u[0], u[1], x[0], x[1], p),
                          states=("P_F_lag", "P_E_lag"),
                          start=lambda s: (s.initial_state.P_F, s.initial_state.P_E),
                          derivative=("dP_F_lag", "dP_E_lag"))),
'''


def _add_stage(package):
    """The documented edits, each one place; returns their list."""
    places = []
    # 1. the FMU's folder: its slave class (its ports, states and physics)
    (package / "components" / "pressure_lag").mkdir()
    shutil.copy(SOURCE, package / "components" / "pressure_lag" / "slave.py")
    places.append("components/pressure_lag/slave.py: the PressureLag class, in its own folder")
    # 2. its registration by model name
    init = package / "components" / "__init__.py"
    text = init.read_text()
    anchor = '    "KneeLoad": "knee_load.slave",\n'
    assert text.count(anchor) == 1
    init.write_text(text.replace(anchor, anchor + '    "PressureLag": "pressure_lag.slave",\n'))
    places.append("components/__init__.py: FMU_CLASSES")
    # 3. its row in the loop table, after MusclePressure: where it sits, its parameters, its model
    table = package / "system" / "loop.py"
    text = table.read_text()
    anchor = '    Stage(\n        "muscle_force", ("MuscleForce",)'
    assert text.count(anchor) == 1
    table.write_text(text.replace(anchor, ROW + anchor))
    places.append("system/loop.py: its row of LOOP")
    return places


RUN = r'''
import json, sys
import numpy as np
from pmexo_fmu.engines.cosim import run_cosim, scenario_system
from pmexo_fmu.engines.monolithic import run_monolithic
from pmexo_fmu.system.scenarios import build
from pmexo_fmu.build.fmu_set import ensure_fmus
fmu_dir = sys.argv[1]
ensure_fmus(fmu_dir)
setup = build("gait", {"human": "obstruct"}, stop_time=2.0)
system = scenario_system(setup, fmu_dir)
out = {"components": [c.name for c in system.components],
       "wires": sorted(f"{c.source}->{c.target}" for c in system.connections)}
for name, r in (("cosim", run_cosim(setup, fmu_dir)), ("monolithic", run_monolithic(setup))):
    out[name] = {"columns": list(r.columns), "data": np.asarray(r.data).tolist()}
print(json.dumps(out))
'''


def _run(pythonpath, fmu_dir):
    env = dict(os.environ, PYTHONPATH=str(pythonpath))
    r = subprocess.run([sys.executable, "-c", RUN, str(fmu_dir)], capture_output=True, text=True, env=env,
                       cwd=str(pythonpath))
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("stage")
    plain, added = tmp / "plain", tmp / "added"
    for root in (plain, added):
        shutil.copytree(PACKAGE_DIR, root / "pmexo_fmu", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    places = _add_stage(added / "pmexo_fmu")
    return places, _run(plain, tmp / "fmus-plain"), _run(added, tmp / "fmus-added")


def test_adding_a_stage_takes_three_places(runs):
    places, _, _ = runs
    assert len(places) == 3, places


def test_the_stage_sits_between_the_pressures_and_the_sensors(runs):
    _, plain, added = runs
    comps = added["components"]
    assert comps.index("muscle_pressure") < comps.index("pressure_lag") < comps.index("muscle_force")
    for side in ("P_F", "P_E"):
        assert f"muscle_pressure.{side}->pressure_lag.{side}" in added["wires"]
        assert f"pressure_lag.{side}_lag->sensors.{side}" in added["wires"]
        assert f"muscle_pressure.{side}->sensors.{side}" in plain["wires"]
        assert f"muscle_pressure.{side}->sensors.{side}" not in added["wires"]
        # the plant's other stages still see the pressures themselves
        assert f"muscle_pressure.{side}->muscle_force.{side}" in added["wires"]


def _series(run, column):
    return np.asarray(run["data"])[:, run["columns"].index(column)]


@pytest.mark.parametrize("engine", ["cosim", "monolithic"])
def test_both_engines_integrate_its_states_in_the_loop(runs, engine):
    _, plain, added = runs
    p, a = plain[engine], added[engine]
    assert a["columns"] == p["columns"] + ["pressure_lag.P_F_lag", "pressure_lag.P_E_lag"]
    assert np.asarray(a["data"]).shape == (201, len(a["columns"]))
    for side in ("P_F", "P_E"):
        P, lag = _series(a, f"muscle_pressure.{side}"), _series(a, f"pressure_lag.{side}_lag")
        # the controller receives the lagged pressure (ideal sensors pass it on) ...
        assert np.array_equal(_series(a, f"sensors.{side}_meas"), lag)
        # ... which trails the pressure: a 5 ms lag of a pressure that moves by 10^5-10^6 Pa/s
        assert 200.0 < np.max(np.abs(P - lag)) < 5e3
    # and the loop closed through it moves differently from the plain loop's
    d = np.degrees(_series(a, "knee.theta") - _series(p, "knee.theta"))
    assert np.max(np.abs(d)) > 1e-3


def test_the_engines_agree_on_the_loop_with_it(runs):
    _, _, added = runs
    c, m = added["cosim"], added["monolithic"]
    rms = float(np.degrees(np.sqrt(np.mean((_series(c, "knee.theta") - _series(m, "knee.theta")) ** 2))))
    assert rms < 0.1, rms
    for side in ("P_F", "P_E"):
        col = f"pressure_lag.{side}_lag"
        assert np.max(np.abs(_series(c, col) - _series(m, col))) < 2e3
