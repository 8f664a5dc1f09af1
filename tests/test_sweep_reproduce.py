"""Batches of runs (local processes and Dask), the paper's experiments and their trends."""

import json
import math

import pytest
from helpers import run_or_die

from pmexo_fmu.studies.paper import (
    FIG4_SUBJECTS,
    FREQUENCIES,
    MAP_TORQUES,
    PRESSURES,
    READINGS,
    authority_table,
    experiments,
    obstruct_name,
    trends,
)
from pmexo_fmu.studies.reproduce import reproduce
from pmexo_fmu.system.scenarios import parse_grid
from pmexo_fmu.studies.sweep import Outcome, Task, expand_grid, run_batch, sweep
from pmexo_fmu.errors import PmexoError, ScenarioError
from pmexo_fmu.components.human_torque.model import SUBJECTS, leg_segment
from pmexo_fmu.system.scenarios import build


def test_grids():
    assert expand_grid({"a": [1, 2], "b": ["x", "y"]}) == [
        {"a": 1, "b": "x"}, {"a": 1, "b": "y"}, {"a": 2, "b": "x"}, {"a": 2, "b": "y"}]
    assert parse_grid(["p0_kpa=180,270", "subject=S1"]) == {"p0_kpa": ["180", "270"], "subject": ["S1"]}
    for bad in (["p0_kpa"], ["=1,2"], ["a=1", "a=2"], ["a="]):
        with pytest.raises(PmexoError):
            parse_grid(bad)


def test_the_experiments_are_the_papers():
    tasks = {t.name: t for t in experiments()}
    f3 = build(tasks["fig3"].scenario, tasks["fig3"].overrides)
    assert f3.schedule.levels == ((0.0, 200e3), (10.0, 320e3), (20.0, 360e3))
    assert f3.reference.frequency == 0.2 and f3.values["subject"] == "fig3"
    assert (SUBJECTS["fig3"].height, SUBJECTS["fig3"].mass) == (1.78, 75.0)
    fig4 = [t for t in tasks if t.startswith("fig4-")]
    assert len(fig4) == 5 * 3 * 2
    for s in FIG4_SUBJECTS:
        for p in PRESSURES:
            ob = build("compliance", tasks[f"fig4-{s}-{p}-obstruct"].overrides)
            rel = build("compliance", tasks[f"fig4-{s}-{p}-relaxed"].overrides)
            assert ob.schedule.levels == ((0.0, p * 1e3),) and ob.human.mode == "obstruct"
            assert (ob.human.start, ob.human.end) == (0.60, 0.72) and rel.human.mode == "relaxed"
            assert ob.plant.load.J == pytest.approx(0.2 + leg_segment(SUBJECTS[s]).inertia)
    # the compliance map: every torque at every pressure for every subject, 0 being the relaxed run
    for s in FIG4_SUBJECTS:
        for p in PRESSURES:
            for T in MAP_TORQUES:
                st = build("compliance", tasks[obstruct_name("", s, p, T)].overrides)
                assert st.human.magnitude == T or (T == 0 and st.human.mode == "relaxed")
                assert st.schedule.levels == ((0.0, p * 1e3),) and st.values["subject"] == s
    # every other reading runs the same experiments with its own parameters
    for reading, (ov, _) in READINGS.items():
        if reading == "default":
            continue
        for name in (f"{reading}:fig3", f"{reading}:fig4-S3-270-relaxed", f"{reading}:map-S1-180-30",
                     f"{reading}:fig5-0.7"):
            t = tasks[name]
            assert all(t.overrides[k] == v for k, v in ov.items())
            build(t.scenario, t.overrides)
    fig5 = sorted(build("bandwidth", tasks[f"fig5-{f:g}"].overrides).reference.frequency for f in FREQUENCIES)
    assert fig5 == [0.2, 0.3, 0.4, 0.5, 0.6, 0.7]
    assert all(build("bandwidth", tasks[f"fig5-{f:g}"].overrides).schedule.levels == ((0.0, 360e3),)
               for f in FREQUENCIES)


def _fake(name, **metrics):
    return Outcome(name, "compliance", {}, "ok", metrics)


def _fig4(rms, dev, relaxed_window=1.0, overshoot=lambda p, T: 0.5, speed=lambda p, T: 10.0, reversals=2.0):
    """Outcomes of the default reading's Fig 4 and compliance-map runs: mean RMS by kPa,
    the extra window RMS error ``dev(p, T)`` of each obstruction torque, and the safety metrics:
    ``overshoot(p, T)`` past the reference after the release beyond the relaxed run's (1 deg),
    ``speed(p, T)`` the excess speed there (the reference's peak: 72 deg/s), valve ``reversals``."""
    out = []
    for s in FIG4_SUBJECTS:
        for p in PRESSURES:
            for T in MAP_TORQUES:
                w = relaxed_window + (dev(p, T) if T else 0.0)
                safety = {"window_end_overshoot_deg": 1.0 + (overshoot(p, T) if T else 0.0),
                          "valve_reversals_per_s": reversals}
                if T:
                    safety.update(release_excess_speed_deg_s=speed(p, T), reference_peak_speed_deg_s=72.0)
                out.append(_fake(obstruct_name("", s, p, T), rms_error_deg=rms[p], window_rms_error_deg=w,
                                 **safety))
    return out


def _fig3(steps_overshoot, segment_rms):
    return Outcome("fig3", "gait", {}, "ok", {"segments": [
        {"p0_kpa": 200, "rms_error_deg": segment_rms[0], "rise_time_s": float("nan")},
        {"p0_kpa": 320, "rise_time_s": 1.9, "overshoot_kpa": steps_overshoot, "rms_error_deg": segment_rms[1]},
        {"p0_kpa": 360, "rise_time_s": 0.7, "overshoot_kpa": 0.0, "rms_error_deg": segment_rms[2]}]})


def test_trend_verdicts_are_computed_from_the_metrics():
    up = {180: 3.0, 270: 2.0, 360: 1.0}
    grows = lambda p, T: 0.1 * T * (1.0 + (360 - p) / 90)  # more deviation at lower pressure, any torque
    fig5 = [_fake(f"fig5-{f:g}", rms_error_deg=1 + f, phase_lag_pct=2 * f) for f in FREQUENCIES]
    t = trends(_fig4(up, grows) + fig5 + [_fig3(0.1, (1.8, 1.4, 1.2))])
    assert [x["verdict"] for x in t] == ["reproduced"] * 6
    assert t[1]["numbers"]["ordering_holds_at_nm"] == list(MAP_TORQUES[1:])

    # the ordering only beyond 30 N m: "in part", with the range said
    late = lambda p, T: 0.1 * T * (1.0 + (360 - p) / 90 * (1 if T >= 30 else -1))
    t = trends(_fig4(up, late) + fig5 + [_fig3(0.1, (1.8, 1.4, 1.2))])
    assert t[1]["verdict"] == "in part" and t[1]["numbers"]["ordering_holds_at_nm"] == [30.0, 40.0, 50.0]
    assert "30-50 N m" in t[1]["summary"]

    flat = {180: 1.0, 270: 2.0, 360: 3.0}
    same = lambda p, T: 0.1 * T
    fig5[-1] = _fake("fig5-0.7", rms_error_deg=0.1, phase_lag_pct=0.1)
    t = trends(_fig4(flat, same) + fig5 + [_fig3(9.0, (1.0, 1.4, 1.2))])
    assert [x["verdict"] for x in t][:5] == ["not reproduced"] * 5
    assert t[0]["numbers"]["mean_rms_error_deg_by_kpa"] == {180: 1.0, 270: 2.0, 360: 3.0}
    # error grows with frequency, lag does not: in part
    fig5 = [_fake(f"fig5-{f:g}", rms_error_deg=1 + f, phase_lag_pct=1.0 - f) for f in FREQUENCIES]
    assert trends(fig5)[2]["verdict"] == "in part"
    assert [x["verdict"] for x in trends([])] == ["not enough runs"] * 6


@pytest.mark.parametrize("fault, torque", [("overshoot", 30.0), ("speed", 50.0), ("reversals", None)])
def test_the_sudden_movement_trend_fails_on_each_of_its_bars(fault, torque):
    up = {180: 3.0, 270: 2.0, 360: 1.0}
    grows = lambda p, T: 0.1 * T * (1.0 + (360 - p) / 90)
    kw = {"overshoot": dict(overshoot=lambda p, T: 20.0 if (p, T) == (360, 30.0) else 0.5),
          "speed": dict(speed=lambda p, T: 150.0 if (p, T) == (270, 50.0) else 10.0),
          "reversals": dict(reversals=12.0)}[fault]
    t = trends(_fig4(up, grows, **kw))[5]
    assert t["claim"].startswith("no sudden movement")
    if torque is None:  # every run chatters: at no torque
        assert t["verdict"] == "not reproduced", t["summary"]
    else:  # one torque fails: in part, that torque left out of where it holds
        assert t["verdict"] == "in part", t["summary"]
        assert t["numbers"]["holds_at_nm"] == [T for T in MAP_TORQUES[1:] if T != torque]
    ok = trends(_fig4(up, grows))[5]
    assert ok["verdict"] == "reproduced"
    assert ok["numbers"]["release_overshoot_beyond_relaxed_deg_by_kpa_nm"][360][30.0] == pytest.approx(0.5)


def test_every_trend_has_its_mechanism_text_for_the_report():
    from pmexo_fmu.studies.paper import CLAIMS
    from pmexo_fmu.studies.paper_report import MECHANISM_TEXT, _mechanisms

    assert len(MECHANISM_TEXT) == len(CLAIMS)
    report = {"trends": [{"claim": c, "verdict": "not reproduced"} for c in CLAIMS], "trends_by_reading": {}}
    assert len([x for x in _mechanisms(report) if x.startswith("- *")]) == len(CLAIMS)


def test_a_reading_is_judged_on_its_own_runs():
    """Trends under another reading read that reading's runs, not the default's."""
    up = {180: 3.0, 270: 2.0, 360: 1.0}
    runs = [_fake("model:" + o.name, **o.metrics) for o in _fig4(up, lambda p, T: T)]
    assert trends(runs, "model")[0]["verdict"] == "reproduced"
    assert trends(runs, "default")[0]["verdict"] == "not enough runs"


def test_torque_authority_is_the_held_pressure_bound():
    """More held pressure leaves more flexion torque in the swing window here, and 180 kPa
    cannot even follow the reference there at a held pressure (the controller lets the
    average rise instead)."""
    a = authority_table(("S1", "S5"), points=5)
    assert a[180]["mean"] < 0 < a[270]["mean"] < a[360]["mean"]
    # the lighter subject's leg leaves more
    assert a[360]["by_subject"]["S5"] > a[360]["by_subject"]["S1"]


def test_a_small_reproduce_run(fmu_dir, tmp_path):
    rep = reproduce(str(tmp_path), jobs=2, fmu_dir=str(fmu_dir), only=["fig3", "fig5-0.5", "model:fig5-0.5"],
                    stop_time=14.0, readings=("default", "model"))
    assert rep["runs"] == 3 and rep["failed"] == []
    steps = rep["trends"][3]
    assert steps["verdict"] == "reproduced"  # 200 -> 320 kPa at 10 s: long rise, no overshoot
    assert steps["numbers"]["steps"][0]["rise_time_s"] > 1.0
    assert rep["trends"][0]["verdict"] == "not enough runs"
    for f in ("report.md", "reproduce.json", "runs.csv", "fig3.png", "fig3.svg", "fig5.png"):
        assert (tmp_path / f).stat().st_size > 200, f
    text = (tmp_path / "report.md").read_text()
    assert "![fig3](fig3.png)" in text and "| 0.5 Hz |" in text
    assert "## Every trend under every reading" in text and "model (acceleration=model)" in text
    json.loads((tmp_path / "reproduce.json").read_text())


def test_sweep_on_local_processes_and_on_dask_gives_the_same_table(fmu_dir, tmp_path):
    distributed = pytest.importorskip("distributed")
    grid = {"p0_kpa": [360, 180]}
    local = sweep("compliance", grid, str(tmp_path / "local"), {"cycles": 1, "settle_cycles": 0}, jobs=2,
                  fmu_dir=str(fmu_dir))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        remote = sweep("compliance", grid, str(tmp_path / "dask"), {"cycles": 1, "settle_cycles": 0},
                       scheduler=c.scheduler_address, fmu_dir=str(fmu_dir))
    assert [o.status for o in local] == [o.status for o in remote] == ["ok", "ok"]
    for a, b in zip(local, remote):
        assert a.name == b.name
        for k in ("rms_error_deg", "max_error_deg", "rms_pressure_error_kpa", "phase_lag_s"):
            assert a.metrics[k] == b.metrics[k], k
    assert local[1].metrics["rms_error_deg"] != local[0].metrics["rms_error_deg"]
    head = (tmp_path / "local" / "sweep.csv").read_text().splitlines()[0]
    assert "param.p0_kpa" in head and "rms_error_deg" in head


def test_a_failed_or_dead_worker_loses_only_its_run(fmu_dir):
    one = {"cycles": 1, "settle_cycles": 0}
    tasks = [Task("ok1", "compliance", one), Task("die", "compliance", one),
             Task("bad", "compliance", {"p0_kpa": 900}), Task("ok2", "compliance", dict(one, p0_kpa=270))]
    out = run_batch(tasks, jobs=2, fmu_dir=str(fmu_dir), runner=run_or_die)
    assert [o.status for o in out] == ["ok", "failed", "failed", "ok"]
    assert "worker process died (exit code 13)" in out[1].error
    assert "not below the supply pressure" in out[2].error
    assert math.isfinite(out[3].metrics["rms_error_deg"])


def test_a_sweep_checks_its_grid_before_running(fmu_dir, tmp_path):
    with pytest.raises(ScenarioError, match="has no parameter 'pressure'"):
        sweep("compliance", {"pressure": [1, 2]}, str(tmp_path), fmu_dir=str(fmu_dir))


def test_tables_are_strict_json(tmp_path):
    from pmexo_fmu.studies.sweep import write_table

    out = [Outcome("a", "gait", {"p0_kpa": 1}, "ok", {"rms_error_deg": float("nan"), "x": 1.5})]
    csv_path, json_path = write_table(out, str(tmp_path))
    data = json.loads(open(json_path).read(), parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    assert data[0]["metrics"] == {"rms_error_deg": None, "x": 1.5}


def test_reproduce_refuses_a_selection_of_nothing_and_an_unknown_reading(tmp_path):
    with pytest.raises(PmexoError, match="selects no run"):
        reproduce(str(tmp_path), only=["nosuch"])
    with pytest.raises(PmexoError, match="unknown reading"):
        reproduce(str(tmp_path), readings=("default", "magic"))
    assert not any(tmp_path.iterdir())  # refused before anything ran or was written


def test_fig4_is_judged_as_the_paper_judges_it_under_each_saturation_reading():
    """The map gives the window's RMS error itself (mean of the subjects), the extra over the
    relaxed run, the back-drive (mean of the largest deviations) and the average pressure's
    largest distance from its set point (largest of the subjects); the report's Fig 4 table has
    a row per reading and pressure with those numbers."""
    from pmexo_fmu.studies.paper import compliance_map, map_layout
    from pmexo_fmu.studies.paper_report import _fig4_section

    def runs(pre, scale):
        subjects, torques = map_layout(pre.rstrip(":") or "default")
        out = []
        for i, s in enumerate(subjects):
            for p in PRESSURES:
                for T in torques:
                    out.append(_fake(obstruct_name(pre, s, p, T), rms_error_deg=scale * (1 + (360 - p) / 180),
                                     window_rms_error_deg=scale * (1.0 + T / 10 * (1 + (360 - p) / 90)),
                                     window_max_error_deg=scale * (2.0 + T / 5) + i,
                                     window_max_pressure_deviation_kpa=(T / 3 if pre else 1.0) + i))
        return out

    default, clip = runs("", 1.0), runs("clip:", 2.0)
    cmap = compliance_map({o.name: o for o in clip}, "clip:", *map_layout("clip"))
    assert map_layout("clip") == (FIG4_SUBJECTS, (0.0, 10.0, 30.0, 50.0))
    assert cmap["window_rms"][180][30.0] == pytest.approx(2.0 * (1 + 3 * 3))
    assert cmap["mean"][180][30.0] == pytest.approx(2.0 * 3 * 3)
    assert cmap["backdrive"][180][30.0] == pytest.approx(2.0 * 8 + 2.0)  # mean over the subjects' + i
    assert cmap["p0_excursion"][180][30.0] == pytest.approx(10.0 + 4)  # the largest subject
    table = {"default": trends(default), "clip": trends(clip, "clip")}
    lines = _fig4_section({"trends_by_reading": table, "figures": {}})
    rows = [line for line in lines if line.startswith("| clip | 180 |") or line.startswith("| pressure (default) | 360 |")]
    assert rows == ["| pressure (default) | 360 | 1.00 | 1.00 | 4.00 | 3.00 | 10.00 | 5 | 5 |",
                    "| clip | 180 | 4.00 | 2.00 | 20.00 | 18.00 | 18.00 | 4 | 14 |"]
