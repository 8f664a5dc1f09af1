"""Run folders that never mix: a run replaces only a run of its own configuration (or any,
with --overwrite), never another command's results, and leaves only its own files."""

import json
import os

import pytest

import pmexo_fmu as pm
from pmexo_fmu.interfaces.cli import main
from pmexo_fmu.errors import PmexoError

RUN = ["run", "gait", "--engine", "monolithic", "--stop-time", "0.3", "-q"]


def _csv(folder):
    return (folder / "results.csv").read_bytes()


def test_a_run_of_another_configuration_is_not_replaced_without_overwrite(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    folder = tmp_path / "results" / "gait-monolithic"
    assert main(RUN) == 0
    first = _csv(folder)
    assert main(RUN) == 0 and _csv(folder) == first  # the same configuration: run again in place
    capsys.readouterr()
    assert main(RUN + ["--set", "lam=15", "--stop-time", "0.2"]) == 2
    err = capsys.readouterr().err
    assert "'results/gait-monolithic' holds a run of another configuration" in err
    assert "parameters.lam: 8.0 there, 15.0 here" in err and "stop_time_s: 0.3 there, 0.2 here" in err
    assert "--out results/gait-monolithic-lam15-0.2s" in err and "--overwrite" in err
    assert _csv(folder) == first  # untouched
    assert main(RUN + ["--set", "lam=15", "--overwrite"]) == 0
    assert _csv(folder) != first and json.loads((folder / "summary.json").read_text())["parameters"]["lam"] == 15.0


def test_a_run_never_writes_into_another_commands_folder_or_beside_other_files(tmp_path, capsys):
    sweep = tmp_path / "sweep-gait"
    sweep.mkdir()
    (sweep / "sweep.json").write_text("{}")
    assert main(RUN + ["--out", str(sweep), "--overwrite"]) == 2
    assert "holds the results of pmexo sweep" in capsys.readouterr().err
    assert sorted(os.listdir(sweep)) == ["sweep.json"]
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "todo.txt").write_text("mine")
    assert main(RUN + ["--out", str(notes)]) == 2
    assert "holds files that are not a run's (todo.txt)" in capsys.readouterr().err
    assert sorted(os.listdir(notes)) == ["todo.txt"]


def test_a_run_folder_holds_only_its_own_runs_files(tmp_path):
    folder = tmp_path / "r"
    assert main(RUN + ["--out", str(folder)]) == 0
    assert (folder / "tracking.png").exists()
    (folder / "compare.png").write_bytes(b"an earlier version's figure of an earlier run")
    assert main(RUN + ["--out", str(folder), "--no-figure"]) == 0
    assert sorted(os.listdir(folder)) == ["columns.json", "results.csv", "summary.json"]  # no lock left once the run ends


def test_the_api_refuses_the_same_way(tmp_path):
    r = pm.run("gait", stop_time=0.3, engine="monolithic", out=str(tmp_path / "r"), figure=False)
    with pytest.raises(PmexoError, match="holds a run of another configuration"):
        pm.run("gait", stop_time=0.3, engine="monolithic", set={"lam": 15}, out=str(tmp_path / "r"))
    other = pm.run("gait", stop_time=0.2, engine="monolithic")
    with pytest.raises(PmexoError, match=r"stop_time_s: 0.3 there, 0.2 here"):
        other.save(str(tmp_path / "r"))
    other.save(str(tmp_path / "r"), overwrite=True, figure=False)
    assert pm.load(str(tmp_path / "r")).data.shape[0] == other.data.shape[0] != r.data.shape[0]


@pytest.mark.parametrize("args, name", [
    (["gait"], "gait"), (["gait", "--engine", "monolithic"], "gait-monolithic"),
    (["gait", "--algorithm", "jacobi"], "gait-jacobi"),
    (["gait", "--pneumatics-step", "0.0005", "--mechanics-step", "0.002"], "gait-pneumatics0.5ms-mechanics2ms"),
    (["gait", "--pneumatics-step", "0.001"], "gait"),  # the default, given
    (["gait", "--engine", "monolithic", "--integrator", "solve_ivp"], "gait-monolithic-solve_ivp"),
    (["compliance", "--engine", "monolithic", "--step", "0.0005"], "compliance-monolithic-step0.5ms"),
])
def test_default_folder_names_are_short_and_differ_by_engine_settings(args, name):
    from pmexo_fmu.interfaces.cli import _refuse_unused, default_run_name, parser

    parsed = parser().parse_args(["run"] + args)
    _refuse_unused(parsed)  # fills in the defaults of the options not given
    assert default_run_name(parsed) == name
