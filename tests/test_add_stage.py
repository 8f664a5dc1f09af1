"""A new stage added to the loop the documented way (docs/architecture.md, "A stage FMU"):
a pass-through FMU between MuscleForce and KneeLoad, in a copy of the package, run by both
engines. The edits are counted: the goal of the loop table is three places."""

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from pmexo_fmu.fmu_build import PACKAGE_DIR

SOURCE = os.path.join(os.path.dirname(__file__), "fmu_sources", "pmexo_test_relay.py")
ROW = '''    Stage(
        "relay", ("TorqueRelay",), "mechanics", lambda s, st: {},
        {"tau_out": "the muscle torque passed on to the knee"},
        lambda q: {"tau_out": q.values["muscle_force.tau"]},
        wiring={"knee.tau": "relay.tau_out"},
        page=Page("- τ_out = τ", dict(inputs={"tau": lambda t: np.sin(t)}, outputs=["tau_out"], stop=1.0,
                                       step=1e-3, start={}))),
'''


def _add_stage(package):
    """The documented edits, each one place; returns their list."""
    places = []
    # 1. the slave class: a module of pmexo_fmu/slaves
    shutil.copy(SOURCE, package / "slaves" / "relay.py")
    places.append("slaves/relay.py: the TorqueRelay class")
    # 2. its registration by model name
    init = package / "slaves" / "__init__.py"
    text = init.read_text()
    assert text.count('    "KneeLoad": "stages",\n') == 1
    init.write_text(text.replace('    "KneeLoad": "stages",\n', '    "KneeLoad": "stages",\n    "TorqueRelay": "relay",\n'))
    places.append("slaves/__init__.py: FMU_CLASSES")
    # 3. its row in the loop table, between MuscleForce and KneeLoad
    table = package / "loop.py"
    text = table.read_text()
    anchor = '    Stage(\n        "knee", ("KneeLoad",)'
    assert text.count(anchor) == 1
    table.write_text(text.replace(anchor, ROW + anchor))
    places.append("loop.py: its row of LOOP")
    return places


RUN = r'''
import json, sys
import numpy as np
from pmexo_fmu.cosim import run_cosim, scenario_system
from pmexo_fmu.monolithic import run_monolithic
from pmexo_fmu.scenarios import build
from pmexo_fmu.fmu_build import ensure_fmus
fmu_dir = sys.argv[1]
ensure_fmus(fmu_dir)
setup = build("gait", {"sensors": "realistic", "human": "obstruct"}, stop_time=1.0)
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


def test_the_stage_sits_between_muscle_force_and_the_knee(runs):
    _, plain, added = runs
    comps = added["components"]
    assert comps.index("muscle_force") < comps.index("relay") < comps.index("knee")
    assert "muscle_force.tau->relay.tau" in added["wires"] and "relay.tau_out->knee.tau" in added["wires"]
    assert "muscle_force.tau->knee.tau" in plain["wires"] and "muscle_force.tau->knee.tau" not in added["wires"]


@pytest.mark.parametrize("engine", ["cosim", "monolithic"])
def test_both_engines_run_the_loop_with_it_and_record_it(runs, engine):
    _, plain, added = runs
    p, a = plain[engine], added[engine]
    assert a["columns"] == p["columns"] + ["relay.tau_out"]
    pd, ad = np.asarray(p["data"]), np.asarray(a["data"])
    assert ad.shape == (pd.shape[0], pd.shape[1] + 1) and pd.shape[0] == 101
    # a pass-through changes nothing of the loop, bit for bit, and passes the torque on
    assert np.array_equal(ad[:, :-1], pd)
    tau = a["columns"].index("muscle_force.tau")
    assert np.array_equal(ad[:, -1], ad[:, tau]) and np.max(np.abs(ad[:, tau])) > 1.0
