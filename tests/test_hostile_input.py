"""Hostile or careless input meets a clear refusal: no link followed, nothing silently taken,
no traceback, every study's record ending as ok, failed or interrupted."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from pmexo_fmu.cli import main

RUN = ["run", "gait", "--engine", "monolithic", "--stop-time", "0.2", "--no-figure", "-q"]


@pytest.mark.parametrize("planted", [".pmexo.lock", "results.csv", "summary.json"])
def test_a_link_planted_in_a_run_folder_is_refused_by_name_and_never_followed(tmp_path, capsys, planted):
    victim = tmp_path / "victim.txt"
    victim.write_text("not the run's")
    folder = tmp_path / "run"
    folder.mkdir()
    os.symlink(victim, folder / planted)
    assert main(RUN + ["--out", str(folder), "--overwrite"]) == 2
    err = capsys.readouterr().err
    assert f"{str(folder / planted)!r} is a symbolic link" in err
    assert victim.read_text() == "not the run's" and os.path.islink(folder / planted)


def test_a_link_planted_in_a_study_folder_is_refused_by_name(tmp_path, capsys):
    victim = tmp_path / "victim.txt"
    victim.write_text("not the study's")
    folder = tmp_path / "sweep"
    folder.mkdir()
    os.symlink(victim, folder / ".pmexo.lock")
    assert main(["sweep", "gait", "--grid", "lam=8", "--engine", "monolithic", "--stop-time", "0.2", "-q",
                 "--out", str(folder)]) == 2
    assert "is a symbolic link" in capsys.readouterr().err
    assert victim.read_text() == "not the study's"
