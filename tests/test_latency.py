"""Transport delay and jitter on the loop's connections (D28): a scenario's delays put the Delay FMU
on the sensing and actuation connections of the co-simulation and the same law in the monolithic
engine; a delay of 0 is today's loop bit for bit; the two engines and libcosim agree on a delayed
loop; bad delays are refused by name."""

from __future__ import annotations

import numpy as np
import pytest

from orchestration.run import run_system
from pmexo_fmu.engines.cosim import run_cosim, scenario_system
from pmexo_fmu.engines.monolithic import run_monolithic
from pmexo_fmu.errors import ScenarioError
from pmexo_fmu.system.loop import stages_for
from pmexo_fmu.system.scenarios import build

DELAYED = {"sensing_delay_ms": 5, "actuation_delay_ms": 3, "jitter_ms": 2}


def _rms_deg(a, b) -> float:
    return float(np.degrees(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2))))


def test_a_delay_of_zero_is_todays_loop_bit_for_bit(fmu_dir):
    plain, zero = build("gait", {}, 1.0), build("gait", {"sensing_delay_ms": 0, "actuation_delay_ms": 0}, 1.0)
    a, b = scenario_system(plain, str(fmu_dir)), scenario_system(zero, str(fmu_dir))
    assert [c.name for c in b.components] == [c.name for c in a.components] == [s.instance for s in stages_for(plain)]
    assert b.connections == a.connections and not any("bus" in c.source + c.target for c in a.connections)
    assert np.array_equal(run_monolithic(plain).data, run_monolithic(zero).data)
    assert np.array_equal(run_cosim(plain, str(fmu_dir), build=False).data,
                          run_cosim(zero, str(fmu_dir), build=False).data)


def test_the_buses_delay_the_controllers_inputs_and_the_valves_commands_by_whole_samples(fmu_dir):
    setup = build("gait", {"sensing_delay_ms": 7, "actuation_delay_ms": 4}, 0.5)
    system = scenario_system(setup, str(fmu_dir))
    wired = {(c.source, c.target) for c in system.connections}
    assert ("sensors.theta_meas", "sensing_bus.u1") in wired and ("sensing_bus.y1", "controller.theta") in wired
    assert ("controller.A_F", "actuation_bus.u1") in wired and ("actuation_bus.y1", "valve.A_F") in wired
    assert not any(s.startswith("sensors.") and t.startswith("controller.") for s, t in wired)
    signals = ["sensors.theta_meas", "sensing_bus.y1", "sensors.ddtheta_meas", "sensing_bus.y5",
               "controller.A_F", "actuation_bus.y1"]
    r, _ = run_system(system, "gauss-seidel", signals, 1e-3)
    for src, out, k in (("sensors.theta_meas", "sensing_bus.y1", 7), ("sensors.ddtheta_meas", "sensing_bus.y5", 7),
                        ("controller.A_F", "actuation_bus.y1", 4)):
        assert np.array_equal(r[out][k:], r[src][:-k]) and np.all(r[out][:k] == r[src][0]), out
    assert np.ptp(r["controller.A_F"]) > 0
    # each bus carries its channels in the units of the inputs they drive, and validates clean
    from orchestration.system import describe_fmu
    from pmexo_fmu.build.validate import validate

    for bus, units in (("sensing_bus", ["rad", "rad/s", "Pa", "Pa", "rad/s2"]), ("actuation_bus", ["m2", "m2"])):
        fmu = system.component(bus).fmu
        info = describe_fmu(fmu)
        assert [info[f"y{k}"].unit for k in range(1, len(units) + 1)] == units, bus
        assert validate(fmu) == [], bus


def test_a_delayed_gait_run_is_the_same_in_both_engines_within_a_tenth_of_a_degree(fmu_dir):
    setup = build("gait", DELAYED)
    co, mono = run_cosim(setup, str(fmu_dir), build=False), run_monolithic(setup)
    assert len(co["time"]) == len(mono["time"]) == 3001
    assert _rms_deg(co["knee.theta"], mono["knee.theta"]) < 0.1
    # the delay changed the loop: it is not today's run
    plain = run_monolithic(build("gait"))
    assert _rms_deg(plain["knee.theta"], mono["knee.theta"]) > 0.05


def test_the_exported_ssp_with_delays_runs_in_libcosim_as_in_this_master(fmu_dir, tmp_path):
    pytest.importorskip("libcosimpy")
    from pmexo_fmu.studies.crosscheck import crosscheck

    r = crosscheck("gait", str(tmp_path), overrides=DELAYED, stop_time=1.0, fmu_dir=str(fmu_dir), figure=False)
    assert r["knee_angle"]["jacobi_vs_libcosim_max_rad"] <= 1e-9
    from orchestration.ssp import read_ssp

    assert {"sensing_bus", "actuation_bus"} <= {c.name for c in read_ssp(tmp_path / "gait.ssp").components}


@pytest.mark.parametrize("overrides, says", [
    ({"sensing_delay_ms": 2.5}, "parameter 'sensing_delay_ms' = 2.5 ms is not a whole number of sensing periods"),
    ({"actuation_delay_ms": -1}, "parameter 'actuation_delay_ms' = -1.0 must be >= 0"),
    ({"sensing_delay_ms": float("inf")}, "parameter 'sensing_delay_ms' = inf must be finite"),
    ({"jitter_ms": 1}, "parameter 'jitter_ms' = 1.0 applies to a delayed connection"),
    ({"sensing_delay_ms": 2, "jitter_ms": 3}, "'jitter_ms' = 3.0 is larger than sensing_delay_ms = 2.0"),
    ({"bus_seed": 1.5}, "parameter 'bus_seed' expects int"),
])
def test_a_bad_delay_is_refused_by_name(overrides, says):
    with pytest.raises(ScenarioError, match=None) as info:
        build("gait", overrides, 1.0)
    assert says in str(info.value)


def test_the_cli_refuses_a_bad_delay_before_running(capsys):
    from pmexo_fmu.interfaces.cli import main

    assert main(["run", "gait", "--set", "sensing_delay_ms=2.5", "--out", "never"]) == 2
    err = capsys.readouterr().err
    assert "sensing_delay_ms" in err and "whole number of sensing periods" in err


@pytest.mark.parametrize("engine", ["monolithic", "cosim"])
def test_the_valves_get_the_command_of_the_sample_before_under_an_actuation_delay(engine, fmu_dir):
    """At each 100 Hz record the valve's flow is eq 10-11 of the command the bus has delivered: with
    4 ms on the bus, the one held since the sample before (without, the sample's own)."""
    from pmexo_fmu.components.valve_flow.model import effective_area, valve_mass_flow

    rows = {}
    for ms in (0, 4):
        setup = build("gait", {"actuation_delay_ms": ms}, 1.0)
        r = run_monolithic(setup) if engine == "monolithic" else run_cosim(setup, str(fmu_dir), build=False)
        gas, valve = setup.plant.gas, setup.plant.valve
        A, P, mdot = r["controller.A_F"], r["muscle_pressure.P_F"], r["valve.mdot_F"]
        rows[ms] = {lag: np.array([valve_mass_flow(effective_area(A[k - lag], valve), P[k], gas, valve)
                                   for k in range(1, len(A))]) for lag in (0, 1)}, mdot[1:]
    (flows, mdot), (late, mdot_late) = rows[0], rows[4]
    assert np.allclose(flows[0], mdot, rtol=1e-12, atol=1e-15) and not np.allclose(flows[1], mdot, rtol=1e-6)
    assert np.allclose(late[1], mdot_late, rtol=1e-12, atol=1e-15) and not np.allclose(late[0], mdot_late, rtol=1e-6)


def test_a_margin_is_the_largest_delay_up_to_which_every_point_is_within_its_bar():
    from pmexo_fmu.studies.latency import margins

    def row(bus, d, rms, over=0.0, rev=1.0):
        other = "actuation" if bus == "sensing" else "sensing"
        return {f"{bus}_delay_ms": d, f"{other}_delay_ms": 0, "jitter_ms": 0, "rms_error_deg": rms,
                "release_overshoot_deg": over, "valve_reversals_per_s": rev}

    rows = [row("sensing", 0, 0.9), row("sensing", 20, 1.5), row("sensing", 40, 2.5, over=6.0),
            row("sensing", 60, 1.9), row("actuation", 20, None, None, None), row("actuation", 40, 1.0)]
    m = margins(rows)
    # 60 ms is within the RMS bar again, but 40 ms was not: the margin stops at the first point beyond
    assert m["sensing"] == {"rms_error_deg": 20, "release_overshoot_deg": 20, "valve_reversals_per_s": 60}
    # the point with no delay belongs to both sweeps; a lost loop (None) ends the margin
    assert m["actuation"]["rms_error_deg"] == 0
    # another reading's sweep is its own
    table = [dict(r, reading="table", rms_error_deg=0.5) for r in rows if r["rms_error_deg"] is not None]
    assert margins(rows + table, "table")["sensing"]["rms_error_deg"] == 60
    assert margins(rows + table)["sensing"]["rms_error_deg"] == 20


def test_the_latency_study_finds_where_the_loop_gives_way(fmu_dir, tmp_path):
    from pmexo_fmu.studies.latency import latency_study

    r = latency_study(str(tmp_path), engine="monolithic", fmu_dir=str(fmu_dir), jobs=2, delays=(0, 100),
                      jitters=(0, 5), jitter_delay=10)
    points = {p["point"]: p for p in r["points"]}
    assert set(points) == {"none", "sensing 100 ms", "actuation 100 ms", "sensing 10 ms, jitter 5 ms"}
    assert points["none"]["rms_error_deg"] < 2.0 < points["sensing 100 ms"]["rms_error_deg"]
    assert points["actuation 100 ms"]["rms_error_deg"] > 2.0
    m = r["margins_ms"]["default"]
    assert m["sensing"]["rms_error_deg"] == 0 and m["actuation"]["rms_error_deg"] == 0
    assert 50.0 < r["delay_estimate_ms"] < 150.0 and r["controller_period_ms"] == 10.0
    for f in ("latency.json", "latency.md", "latency.png", "study.json"):
        assert (tmp_path / f).stat().st_size > 100
    assert "| sensing 100 ms |" in (tmp_path / "latency.md").read_text()


def test_a_users_own_system_takes_a_delay_on_any_connection(fmu_dir, tmp_path):
    """delay_connections puts the Delay FMU on connections of any System (here an SSP read back),
    keeping a connection's factor and offset, and refuses what it cannot do by name."""
    from orchestration.ssp import export_ssp, read_ssp
    from pmexo_fmu.system.bus import delay_connections

    ssp = export_ssp(scenario_system(build("gait", {}, 0.5), str(fmu_dir)), tmp_path / "gait.ssp")
    system = read_ssp(ssp)
    delayed = delay_connections(system, ["knee.tau", "controller.theta"], 0.004, fmu_dir=str(tmp_path), step=1e-3)
    wired = {(c.source, c.target) for c in delayed.connections}
    assert {("muscle_force.tau", "bus.u1"), ("bus.y1", "knee.tau"), ("bus.y2", "controller.theta")} <= wired
    r, _ = run_system(delayed, "gauss-seidel", ["muscle_force.tau", "bus.y1"], 1e-3)
    assert np.array_equal(r["bus.y1"][4:], r["muscle_force.tau"][:-4])
    with pytest.raises(ScenarioError, match=r"\['knee.nothing'\] is driven by no connection"):
        delay_connections(system, ["knee.nothing"], 0.004, fmu_dir=str(tmp_path))
    with pytest.raises(ScenarioError, match="delay 0.0025 s is not a whole number"):
        delay_connections(system, ["knee.tau"], 0.0025, fmu_dir=str(tmp_path), step=1e-3)
    with pytest.raises(ScenarioError, match="already has a component 'knee'"):
        delay_connections(system, ["knee.tau"], 0.004, fmu_dir=str(tmp_path), name="knee")


def test_the_latency_studys_readings_are_checked_and_apply_to_it_alone(capsys):
    from pmexo_fmu.interfaces.cli import main

    assert main(["study", "integral", "--readings", "table", "--out", "never"]) == 2
    assert "--readings does not apply to 'pmexo study integral'" in capsys.readouterr().err
    assert main(["study", "latency", "--readings", "default,tabel", "--out", "never"]) == 2
    assert "unknown reading(s) ['tabel'] (did you mean 'table'?)" in capsys.readouterr().err
