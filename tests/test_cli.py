"""The pmexo command."""

import json
import os
import subprocess
import sys

import pytest

from pmexo_fmu.cli import main


def test_run_writes_results_summary_and_figure(tmp_path, capsys):
    out = tmp_path / "gait"
    assert main(["run", "gait", "--engine", "monolithic", "--out", str(out), "--stop-time", "2",
                 "--set", "subject=none"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    for key in ("scenario", "engine", "stop_time_s", "wall_time_s", "real_time_factor",
                "rms_error_deg", "max_error_deg", "rms_pressure_error_kpa"):
        assert key in summary
    assert summary["scenario"] == "gait" and summary["engine"] == "monolithic"
    assert summary["stop_time_s"] == 2.0 and summary["parameters"]["subject"] == "none"
    assert summary["rms_error_deg"] < 1.0
    assert (out / "tracking.png").stat().st_size > 10_000
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "time" and any(c.endswith(".theta") for c in header)
    assert "wrote" in capsys.readouterr().out


@pytest.mark.parametrize("args, message", [
    (["run", "gait", "--set", "pressure=3"], "has no parameter 'pressure'"),
    (["run", "gait", "--set", "lam"], "--set expects KEY=VALUE"),
    (["run", "nowhere"], "unknown scenario 'nowhere'"),
    (["run", "gait", "--engine", "monolithic", "--step", "0.004", "--stop-time", "1"],
     "not a whole multiple of the integration step"),
    (["run", "gait", "--step", "0.0005"], "--integrator and --step apply to the monolithic engine"),
    (["run", "gait", "--pneumatics-step", "1.5", "--stop-time", "1"], "is not a whole multiple of its step 0.0015 s"),
    (["run"], "give a scenario"),
    (["run", "compliance", "--set", "p0_kpa=700"], "not below the supply pressure"),
    (["scenarios", "nowhere"], "unknown scenario"),
])
def test_bad_input_exits_2_with_a_clear_message(tmp_path, capsys, args, message, fmu_dir):
    extra = ["--out", str(tmp_path), "--fmu-dir", str(fmu_dir)] if args[0] == "run" else []
    assert main(args + extra) == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("flag", ["--step", "--stop-time"])
@pytest.mark.parametrize("value", ["0", "-1", "nan"])
def test_non_positive_steps_are_refused_by_the_parser(capsys, flag, value):
    with pytest.raises(SystemExit) as info:
        main(["run", "gait", flag, value])
    assert info.value.code == 2
    assert flag in capsys.readouterr().err


def test_scenarios_lists_parameters(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    assert "gait:" in out and "compliance:" in out and "bandwidth:" in out and "p0_schedule_kpa" in out


def test_console_script_is_installed():
    from importlib.metadata import entry_points

    (ep,) = [e for e in entry_points(group="console_scripts") if e.name == "pmexo"]
    assert ep.value == "pmexo_fmu.cli:main"
    script = os.path.join(os.path.dirname(sys.executable), "pmexo")
    assert os.path.exists(script), f"no pmexo script beside {sys.executable}: install the package (pip install -e .)"
    r = subprocess.run([script, "scenarios", "gait"], capture_output=True, text=True)
    assert r.returncode == 0 and "p0_schedule_kpa" in r.stdout


def test_run_cosim_export_ssp_and_run_it_back(tmp_path, capsys, fmu_dir):
    """The default engine, then the same system through an exported SSP: same numbers."""
    fd = ["--fmu-dir", str(fmu_dir)]
    assert main(["run", "gait", "--out", str(tmp_path / "cosim"), "--stop-time", "1"] + fd) == 0
    assert json.loads((tmp_path / "cosim" / "summary.json").read_text())["engine"] == "cosim"
    ssp = tmp_path / "gait.ssp"
    assert main(["export-ssp", "gait", "--out", str(ssp), "--stop-time", "1"] + fd) == 0
    assert main(["run", "--ssp", str(ssp), "--out", str(tmp_path / "ssp")]) == 0
    import numpy as np

    from pmexo_fmu.results import read_results

    ca, da = read_results(str(tmp_path / "cosim" / "results.csv"))
    cb, db = read_results(str(tmp_path / "ssp" / "results.csv"))
    # the SSP run records every output at every base tick; compare at the controller's samples
    for col in ("knee.theta", "muscle_pressure.P_F", "controller.A_F", "human.tau_h"):
        a = da[:, ca.index(col)]
        b = db[::10, cb.index(col)]
        assert np.array_equal(a, b), col
    s = json.loads((tmp_path / "ssp" / "summary.json").read_text())
    assert s["rms_error_deg"] > 0 and s["step_sizes_s"]["controller"] == 0.01
