"""Study folders that never mix: sweep, converge, crosscheck, reproduce and study replace only
their own results of the same configuration (or any of their own, with --overwrite), never a
run's or another command's, leave only their own files, and record how they ended."""

import json
import os

import pytest

from pmexo_fmu.studies import sweep as sweep_module
from pmexo_fmu.interfaces.cli import main
from pmexo_fmu.errors import PmexoError

SWEEP = ["sweep", "gait", "--engine", "monolithic", "--stop-time", "0.3", "--jobs", "1", "-q"]


def _record(folder):
    return json.loads((folder / "study.json").read_text())


def test_a_sweep_of_another_configuration_is_not_replaced_without_overwrite(tmp_path, capsys):
    folder = tmp_path / "sw"
    assert main(SWEEP + ["--grid", "lam=8,10", "--out", str(folder)]) == 0
    assert _record(folder)["status"] == "ok"
    assert main(SWEEP + ["--grid", "lam=8,10", "--out", str(folder)]) == 0  # the same: again in place
    first = (folder / "sweep.csv").read_bytes()
    capsys.readouterr()
    assert main(SWEEP + ["--grid", "lam=8,12", "--out", str(folder)]) == 2
    err = capsys.readouterr().err
    assert f"{str(folder)!r} holds the results of pmexo sweep of another configuration" in err
    assert "grid.lam: ['8', '10'] there, ['8', '12'] here" in err
    assert f"--out {folder}-lam8_12" in err and "--overwrite" in err
    assert (folder / "sweep.csv").read_bytes() == first  # untouched
    assert main(SWEEP + ["--grid", "lam=8,12", "--out", str(folder), "--overwrite"]) == 0
    assert b"lam=12" in (folder / "sweep.csv").read_bytes() and b"lam=10" not in (folder / "sweep.csv").read_bytes()
    assert _record(folder)["configuration"]["grid"] == {"lam": ["8", "12"]}


def test_a_study_folder_holds_only_its_own_studys_files(tmp_path):
    folder = tmp_path / "sw"
    assert main(SWEEP + ["--grid", "lam=8", "--keep-series", "--out", str(folder)]) == 0
    assert os.listdir(folder / "runs") == ["lam=8"]
    assert main(SWEEP + ["--grid", "lam=10", "--out", str(folder), "--overwrite"]) == 0
    assert sorted(os.listdir(folder)) == ["study.json", "sweep.csv", "sweep.json"]  # no lock left once the study ends


def test_studies_and_runs_never_share_a_folder(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["run", "gait", "--engine", "monolithic", "--stop-time", "0.2", "--no-figure", "-q",
                 "--out", str(run)]) == 0
    before = sorted(os.listdir(run))
    assert main(SWEEP + ["--grid", "lam=8", "--out", str(run), "--overwrite"]) == 2
    assert "holds a run's results (pmexo run)" in capsys.readouterr().err
    assert sorted(os.listdir(run)) == before
    sw = tmp_path / "sw"
    assert main(SWEEP + ["--grid", "lam=8", "--out", str(sw)]) == 0
    listing = sorted(os.listdir(sw))
    for argv, name in ((["run", "gait", "--engine", "monolithic", "--stop-time", "0.2"], "a study command"),
                       (["reproduce", "--only", "fig5", "--stop-time", "1"], "pmexo sweep"),
                       (["study", "integral", "--engine", "monolithic"], "pmexo sweep")):
        assert main(argv + ["--out", str(sw), "--overwrite", "-q"]) == 2, argv
        assert f"holds the results of {name}" in capsys.readouterr().err, argv
        assert sorted(os.listdir(sw)) == listing
    (sw / "notes.txt").write_text("mine")
    assert main(SWEEP + ["--grid", "lam=8", "--out", str(sw), "--overwrite"]) == 2
    assert "holds files that pmexo sweep does not write (notes.txt)" in capsys.readouterr().err
    assert (sw / "notes.txt").read_text() == "mine"


def test_results_with_no_record_of_their_configuration_are_replaced_only_with_overwrite(tmp_path, capsys):
    folder = tmp_path / "sw"
    folder.mkdir()
    (folder / "sweep.json").write_text("[]")  # an earlier version's sweep, with no study.json
    assert main(SWEEP + ["--grid", "lam=8", "--out", str(folder)]) == 2
    assert "with no record of their configuration (study.json)" in capsys.readouterr().err
    assert (folder / "sweep.json").read_text() == "[]"
    assert main(SWEEP + ["--grid", "lam=8", "--out", str(folder), "--overwrite"]) == 0
    assert _record(folder)["status"] == "ok"


def test_the_record_says_how_the_study_ended(tmp_path, monkeypatch):
    def stop_after_first(outcome, done, total):
        raise KeyboardInterrupt

    folder = tmp_path / "stopped"
    with pytest.raises(KeyboardInterrupt):
        sweep_module.sweep("gait", {"lam": [8, 10]}, str(folder), stop_time=0.3, engine="monolithic", jobs=1,
                           progress=stop_after_first)
    assert _record(folder)["status"] == "interrupted"
    assert len(json.loads((folder / "sweep.json").read_text())) == 1  # the run that finished is kept

    def broken(*args, **kwargs):
        raise PmexoError("the scheduler went away")

    monkeypatch.setattr(sweep_module, "run_batch", broken)
    failed = tmp_path / "failed"
    with pytest.raises(PmexoError):
        sweep_module.sweep("gait", {"lam": [8]}, str(failed), stop_time=0.3, engine="monolithic")
    record = _record(failed)
    assert record["status"] == "failed" and record["error"] == "the scheduler went away"


def test_a_batch_whose_runs_failed_is_recorded_as_failed(tmp_path):
    """study.json's status is the batch's: a sweep in which a run fails says failed, with the count."""
    folder = tmp_path / "sweep"
    outcomes = sweep_module.sweep("gait", {"supply_kpa": [606, 300]}, str(folder), stop_time=0.3,
                                  engine="monolithic", jobs=1)
    assert [o.status for o in outcomes] == ["ok", "failed"]  # 300 kPa cannot give the start pressures
    record = _record(folder)
    assert record["status"] == "failed" and record["error"].startswith("1 of 2 runs failed")
    ok = tmp_path / "ok"
    sweep_module.sweep("gait", {"lam": [8]}, str(ok), stop_time=0.3, engine="monolithic", jobs=1)
    assert _record(ok)["status"] == "ok"
