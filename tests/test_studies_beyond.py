"""The two studies beyond the paper, run small on the monolithic engine: what their
reports say must follow from the runs (the clamp bounds the integral, the module's set
point respects its rate limit and bounds)."""

import json
import os

import pytest

from pmexo_fmu.studies.further import anti_windup_limit_deg_s, assist_study, integral_study
from pmexo_fmu.interfaces.cli import main


def test_integral_study_reports_windup_and_the_clamp_bounds_it(tmp_path):
    rep = integral_study(str(tmp_path), engine="monolithic", jobs=1, pressures=(180,), torques=(30,),
                         figure=False)
    rows = {r["surface"]: r for r in rep["obstructed"]}
    assert set(rows) == {"standard", "integral", "integral+anti-windup"}
    limit = anti_windup_limit_deg_s()
    assert rows["standard"]["integral_at_release_deg_s"] == 0.0
    assert abs(rows["integral+anti-windup"]["integral_at_release_deg_s"]) <= limit + 1e-9
    # a saturating push winds the unclamped integral up far beyond the clamp
    assert abs(rows["integral"]["integral_at_release_deg_s"]) > 5 * limit
    assert rep["verdict"]["paper_claim"] in ("holds", "holds in part", "does not hold")
    md = (tmp_path / "integral.md").read_text()
    assert "Integral sliding surface" in md and "| 180 | 30 | integral |" in md


def test_assist_study_moves_the_set_point_within_its_bounds_and_rate(tmp_path):
    rep = assist_study(str(tmp_path), engine="monolithic", jobs=1, tolerances=(1.0,),
                       overrides={"cycles": 8, "active_start_cycles": 2, "active_end_cycles": 5}, figure=False)
    fixed, module = rep["runs"]
    assert fixed["set_point_range_kpa"] == [360.0, 360.0]
    lo, hi = module["set_point_range_kpa"]
    assert 180.0 <= lo < hi <= 360.0  # it moved, within the bounds
    assert module["max_set_point_slope_kpa_s"] <= 10.0 + 1e-6
    assert module["active_mean_pressure_kpa"] < fixed["active_mean_pressure_kpa"]
    assert json.loads((tmp_path / "assist.json").read_text())["runs"][1]["run"] == module["run"]


def test_study_command_refuses_a_bad_job_count(capsys):
    assert main(["study", "assist", "--jobs", "0"]) == 2
    assert "--jobs 0 must be >= 1" in capsys.readouterr().err


def test_a_study_run_that_fails_is_named_and_stops_the_study(tmp_path, monkeypatch):
    from pmexo_fmu.studies.further import _run_all

    monkeypatch.chdir(tmp_path)
    with pytest.raises(Exception) as info:
        _run_all([("compliance", {"cycles": 1, "settle_cycles": 0}),
                  ("compliance", {"cycles": 1, "settle_cycles": 0, "p0_kpa": 700})], "monolithic", "fmus", 2)
    assert "1 of 2 study runs failed" in str(info.value) and "'p0_kpa': 700" in str(info.value)
    assert not os.path.exists(tmp_path / "fmus")  # the monolithic engine builds no FMU
