"""The Python API (pmexo_fmu.run, run_ssp, load, compare, Result)."""

import json
import os
import subprocess
import sys

import numpy as np
import re

import pytest

import pmexo_fmu as pm
from pmexo_fmu.interfaces.cli import main
from pmexo_fmu.errors import PmexoError
from pmexo_fmu.runs.results import read_results


def test_run_in_memory_writes_nothing_and_matches_the_cli(tmp_path, fmu_dir, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = pm.run("gait", stop_time=0.5, fmu_dir=str(fmu_dir))
    assert os.listdir(tmp_path) == []  # no ./fmus, no ./results
    assert main(["run", "gait", "--stop-time", "0.5", "--fmu-dir", str(fmu_dir), "--out", "cli", "-q"]) == 0
    cols, data = read_results("cli/results.csv")
    assert r.columns == cols and np.array_equal(r.data, data)
    cli = json.loads(open("cli/summary.json").read())
    assert r.metrics["rms_error_deg"] == cli["rms_error_deg"] and r.summary["engine"] == "cosim"
    # units travel with the arrays
    assert r.units["knee.theta"] == "rad" and r.units["muscle_pressure.P_F"] == "Pa"
    np.testing.assert_allclose(r.get("knee.theta", "deg"), np.degrees(r["knee.theta"]))
    np.testing.assert_allclose(r.get("muscle_pressure.P_F", "kPa"), r["muscle_pressure.P_F"] / 1e3)
    with pytest.raises(PmexoError, match="converts to deg"):
        r.get("knee.theta", "kPa")
    with pytest.raises(KeyError, match="not recorded"):
        r["knee.nothing"]


def test_save_and_load_round_trip(tmp_path):
    r = pm.run("gait", stop_time=0.3, engine="monolithic")
    folder = r.save(str(tmp_path / "saved"))
    back = pm.load(folder)
    assert back.columns == r.columns and np.array_equal(back.data, r.data)
    assert back.units == r.units and back.summary["rms_error_deg"] == r.summary["rms_error_deg"]
    assert back.summary["status"] == r.summary["status"] == "ok"  # not the "running" of a folder being written
    assert (tmp_path / "saved" / "tracking.png").stat().st_size > 10_000
    out = pm.run("gait", stop_time=0.3, engine="monolithic", out=str(tmp_path / "cli"))
    assert np.array_equal(out.data, r.data)  # written as pmexo run writes it, read back


def test_bad_input_is_a_pmexo_error():
    with pytest.raises(PmexoError, match="has no parameter 'nope'"):
        pm.run("gait", set={"nope": 1}, engine="monolithic")
    with pytest.raises(PmexoError, match="unknown engine"):
        pm.run("gait", engine="fast")


def test_the_fmu_folder_is_a_cache_unless_given(monkeypatch, tmp_path):
    monkeypatch.setenv("PMEXO_FMU_DIR", str(tmp_path / "mine"))
    assert pm.default_fmu_dir() == str(tmp_path / "mine")
    monkeypatch.delenv("PMEXO_FMU_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)  # outside the checkout (inside it: its fmus/, tests/test_cli.py)
    d = pm.default_fmu_dir()
    assert d.startswith(str(tmp_path / "cache" / "pmexo-fmu" / "fmus-"))


def test_importing_the_package_imports_no_numpy():
    code = "import sys, pmexo_fmu; assert 'numpy' not in sys.modules; print(pmexo_fmu.run.__module__)"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "pmexo_fmu.interfaces.api"


def test_sweep_keeps_each_runs_series_on_request(tmp_path, capsys):
    out = tmp_path / "sw"
    assert main(["sweep", "gait", "--engine", "monolithic", "--grid", "subject=S1,S2", "--stop-time", "0.3",
                 "--jobs", "1", "--out", str(out), "--keep-series", "-q"]) == 0
    runs = sorted(os.listdir(out / "runs"))
    assert len(runs) == 2
    for name in runs:
        cols, data = read_results(str(out / "runs" / name / "results.csv"))
        assert cols[0] == "time" and data.shape[0] == 31
        assert json.loads((out / "runs" / name / "columns.json").read_text())["columns"][1]["name"] == cols[1]
    a, b = (read_results(str(out / "runs" / n / "results.csv"))[1] for n in runs)
    assert not np.array_equal(a, b)  # two different runs


def test_api_functions_are_not_shadowed_by_submodules_of_the_same_name():
    # pmexo_fmu.runs.compare and pmexo_fmu.system.scenarios are modules too: importing them (as any
    # other API call does) must leave pm.compare and pm.scenarios the functions.
    code = ("import types, pmexo_fmu as pm\n"
            "pm.run  # the API, which imports the compare and scenarios modules\n"
            "import pmexo_fmu.runs.compare, pmexo_fmu.system.scenarios\n"
            "from pmexo_fmu.system.scenarios import SCENARIOS\n"
            "print(callable(pm.compare), callable(pm.scenarios), isinstance(pm.scenarios, types.ModuleType),\n"
            "      sorted(pm.scenarios()) == sorted(SCENARIOS))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["True", "True", "False", "True"]


def test_scenarios_are_data():
    info = pm.scenarios()
    p0 = info["compliance"]["parameters"]["p0_kpa"]
    assert p0["default"] == 360.0 and p0["unit"] == "kPa" and p0["type"] == "float"
    assert info["compliance"]["parameters"]["subject"]["default"] == "S1"  # the scenario's own default
    assert "S5" in info["compliance"]["parameters"]["subject"]["choices"]
    assert info["gait"]["parameters"]["stop_time_s"]["unit"] == "s"
    assert info["gait"]["parameters"]["lam"]["unit"] == "1/s"
    assert list(pm.scenarios("gait")) == ["gait"]


@pytest.mark.parametrize("key, closest", [("p0", "p0_kpa"), ("lambda", "lam"), ("controller.lambda", "lam"),
                                          ("subjct", "subject")])
def test_an_unknown_name_is_answered_with_the_closest(key, closest):
    with pytest.raises(PmexoError) as info:
        pm.run("compliance", set={key: 1}, engine="monolithic")
    msg = str(info.value)
    assert f"did you mean {closest!r}?" in msg and "acceleration_cutoff_hz" not in msg  # not all 30
    with pytest.raises(PmexoError, match="did you mean 'gait'"):
        pm.scenarios("giat")


def test_plot_returns_a_figure_and_compare_writes_nothing_unless_asked(tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    monkeypatch.chdir(tmp_path)
    r = pm.run("gait", stop_time=0.3, engine="monolithic")
    fig = r.plot()
    assert isinstance(fig, Figure) and len(fig.axes) == 3
    assert os.listdir(tmp_path) == []
    assert isinstance(r.plot("t.png"), Figure) and (tmp_path / "t.png").stat().st_size > 10_000
    r.save("a", figure=False)
    pm.run("gait", stop_time=0.3, engine="monolithic", set={"lam": 15}).save("b", figure=False)
    before = sorted(str(p) for p in tmp_path.rglob("*"))
    rep = pm.compare(["a", "b"])
    assert sorted(str(p) for p in tmp_path.rglob("*")) == before and rep["figure"] is None
    assert rep["differences"]["b"]["knee.theta"]["rms"] > 0.0
    assert set(rep["differences"]["b"]) == set(r.signals)  # every common signal, not the plotted three
    rep = pm.compare(["a", "b"], figure="cmp.png")
    assert rep["figure"] == "cmp.png" and (tmp_path / "cmp.png").stat().st_size > 10_000


@pytest.mark.parametrize("engine, kw", [("monolithic", {"algorithm": "jacobi"}), ("monolithic", {"fmu_dir": "x"}),
                                        ("monolithic", {"steps": "any"}), ("cosim", {"integrator": "solve_ivp"}),
                                        ("cosim", {"step": 0.0005})])
def test_an_argument_the_engine_would_not_use_is_refused(engine, kw, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (name,) = kw
    with pytest.raises(PmexoError, match=f"{name}= does not apply to engine='{engine}'"):
        pm.run("gait", stop_time=0.05, engine=engine, out="r", **kw)
    assert os.listdir(tmp_path) == []


def test_the_arguments_the_engine_takes_act():
    a = pm.run("gait", stop_time=0.1, engine="monolithic")
    b = pm.run("gait", stop_time=0.1, engine="monolithic", step=0.0005)
    c = pm.run("gait", stop_time=0.1, engine="monolithic", integrator="solve_ivp")
    assert b.summary["step_s"] == 0.0005 and not np.array_equal(a.data, b.data)
    assert c.summary["integrator"] == "solve_ivp" and not np.array_equal(a.data, c.data)


def test_numpy_scalars_are_numbers_and_numpy_bools_are_not():
    import numpy as np

    from pmexo_fmu.errors import ScenarioError
    from pmexo_fmu.system.scenarios import build

    s = build("gait", {"lam": np.float32(8.0), "harmonics": np.int64(6), "p0_ramp_s": np.float64(0.0)})
    assert s.controller.lam == 8.0 and type(s.values["lam"]) is float and type(s.values["harmonics"]) is int
    for bad in ({"lam": np.bool_(True)}, {"harmonics": np.float64(6.5)}):
        with pytest.raises(ScenarioError, match="expects"):
            build("gait", bad)


def test_api_refusals_name_the_apis_arguments_not_the_command_lines_flags(tmp_path):
    from pmexo_fmu.errors import PmexoError, ScenarioError

    pm.run("gait", stop_time=0.2, engine="monolithic", out=str(tmp_path / "r"))
    with pytest.raises(PmexoError) as info:
        pm.run("gait", stop_time=0.3, engine="monolithic", out=str(tmp_path / "r"))
    assert "overwrite=True" in str(info.value) and "out=" in str(info.value) and "--" not in str(info.value)
    with pytest.raises(ScenarioError) as info:
        pm.run("gait", set={"controller": "c"}, stop_time=0.2, engine="monolithic")
    assert "engine='cosim'" in str(info.value) and "--engine" not in str(info.value)


@pytest.mark.parametrize("scenario, kw, words", [
    (None, {}, "a scenario is named by text"),
    ("gait", {"set": {b"lam": 8}}, "a parameter is named by text"),
    ("gait", {"set": {"gait_frequency_hz": 2.0}}, "parameter 'gait_frequency_hz'"),
    ("gait", {"steps": "nan"}, "steps="),
])
def test_odd_arguments_are_refused_by_name(scenario, kw, words):
    from pmexo_fmu.errors import PmexoError

    with pytest.raises(PmexoError, match=re.escape(words)):
        pm.run(scenario, stop_time=0.1, **kw)


def test_a_step_size_that_is_not_a_finite_positive_number_is_refused():
    import math

    from pmexo_fmu.engines.cosim import StepSizes
    from pmexo_fmu.errors import PmexoError

    for bad in (dict(pneumatics=math.nan), dict(mechanics=-1e-3), dict(base=0.0), dict(sensors=math.inf)):
        with pytest.raises(PmexoError, match=rf"StepSizes\({next(iter(bad))}="):
            StepSizes(**bad)
