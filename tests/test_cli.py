"""The pmexo command."""

import json
import os
import subprocess
import sys

import pytest

from pmexo_fmu.interfaces.cli import main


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
    (["run", "gait", "--step", "0.0005"], "--step does not apply to 'pmexo run': it sets the monolithic engine's"),
    (["run", "gait", "--pneumatics-step", "0.0015", "--stop-time", "1"], "is not a whole multiple of its step 0.0015 s"),
    (["run", "gait", "--pneumatics-step", "2"], "steps are in seconds: for 2 ms write 0.002"),
    (["run", "gait", "--start-values", "knee.J", "0.7"], "--start-values does not apply to 'pmexo run'"),
    (["run", "--ssp", "x.ssp", "--engine", "monolithic"], "an SSP system runs with the co-simulation engine"),
    (["run"], "give a scenario"),
    (["run", "compliance", "--set", "p0_kpa=700"], "not below the supply pressure"),
    (["scenarios", "nowhere"], "unknown scenario"),
])
def test_bad_input_exits_2_with_a_clear_message(tmp_path, capsys, args, message, fmu_dir):
    extra = ["--out", str(tmp_path)] if args[0] == "run" else []
    if args[0] == "run" and "monolithic" not in args and "--ssp" not in args:
        extra += ["--fmu-dir", str(fmu_dir)]
    try:
        code = main(args + extra)
    except SystemExit as exc:  # refused by the parser
        code = exc.code
    assert code == 2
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
    assert ep.value == "pmexo_fmu.interfaces.entry:main"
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

    from pmexo_fmu.runs.results import read_results

    ca, da = read_results(str(tmp_path / "cosim" / "results.csv"))
    cb, db = read_results(str(tmp_path / "ssp" / "results.csv"))
    # the SSP run records at its longest component step, the controller's 10 ms, as the scenario run does
    assert np.array_equal(da[:, 0], db[:, 0])
    for col in ("knee.theta", "muscle_pressure.P_F", "controller.A_F", "human.tau_h"):
        assert np.array_equal(da[:, ca.index(col)], db[:, cb.index(col)]), col
    s = json.loads((tmp_path / "ssp" / "summary.json").read_text())
    c = json.loads((tmp_path / "cosim" / "summary.json").read_text())
    assert s["step_sizes_s"]["controller"] == 0.01 and s["output_interval_s"] == 0.01
    assert s["rms_error_deg"] == c["rms_error_deg"] > 0  # same records, same metrics
    # fmpy's names: start values override the SSP's, a subset of outputs at another interval
    assert main(["run", "--ssp", str(ssp), "--out", str(tmp_path / "ssp2"), "--start-values", "knee.J", "1.0",
                 "--output-interval", "0.02", "--output-variables", "knee.theta", "reference.theta_ref",
                 "reference.P0_ref", "muscle_pressure.P_F", "muscle_pressure.P_E"]) == 0
    cc, dc = read_results(str(tmp_path / "ssp2" / "results.csv"))
    assert cc == ("time", "knee.theta", "reference.theta_ref", "reference.P0_ref", "muscle_pressure.P_F",
                  "muscle_pressure.P_E")
    np.testing.assert_allclose(dc[:, 0], da[::2, 0], atol=1e-12)
    assert not np.array_equal(dc[:, 1], da[::2, ca.index("knee.theta")])  # a heavier leg moves otherwise
    assert json.loads((tmp_path / "ssp2" / "summary.json").read_text())["rms_error_deg"] != s["rms_error_deg"]
    assert main(["run", "--ssp", str(ssp), "--out", str(tmp_path / "ssp3"), "--start-values", "knee.nope", "1"]) == 2
    assert "'nope' is not a parameter or input of knee" in capsys.readouterr().err


def test_results_say_their_units(tmp_path, fmu_dir):
    out = tmp_path / "run"
    assert main(["run", "gait", "--out", str(out), "--stop-time", "0.1", "--fmu-dir", str(fmu_dir), "-q"]) == 0
    cols = json.loads((out / "columns.json").read_text())["columns"]
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    assert [c["name"] for c in cols] == header
    by = {c["name"]: c for c in cols}
    assert by["time"]["unit"] == "s" and by["knee.theta"]["unit"] == "rad"
    assert by["knee.theta"]["display_unit"] == "deg" and by["muscle_pressure.P_F"]["unit"] == "Pa"
    assert by["controller.U_F"]["unit"] == "V" and "display_unit" not in by["controller.U_F"]


def test_cli_conventions(tmp_path, capsys, fmu_dir):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0 and capsys.readouterr().out.startswith("pmexo 0.")
    # --json: one JSON document on stdout, nothing else; -q: nothing at all
    args = ["run", "gait", "--stop-time", "0.2", "--fmu-dir", str(fmu_dir), "--no-figure"]
    assert main(args + ["--out", str(tmp_path / "a"), "--json"]) == 0
    out = capsys.readouterr().out
    assert json.loads(out)["scenario"] == "gait"
    assert main(["--quiet"] + args + ["--out", str(tmp_path / "b")]) == 0
    assert capsys.readouterr().out == ""
    # a run's default folder depends on its engine: runs never overwrite each other
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        assert main(args + ["-q"]) == 0
        assert main(args[:4] + ["--no-figure", "-q", "--engine", "monolithic"]) == 0  # no FMUs: no --fmu-dir
    finally:
        os.chdir(cwd)
    assert (tmp_path / "results" / "gait" / "summary.json").exists()
    assert json.loads((tmp_path / "results" / "gait-monolithic" / "summary.json").read_text())["engine"] == "monolithic"


def test_a_closed_pipe_ends_quietly(tmp_path):
    script = os.path.join(os.path.dirname(sys.executable), "pmexo")
    r = subprocess.run(f"{script} scenarios | true", shell=True, capture_output=True, text=True,
                       executable="/bin/bash")
    assert "Traceback" not in r.stderr and "Broken pipe" not in r.stderr, r.stderr


def test_compare_runs(tmp_path, capsys, fmu_dir):
    base = ["run", "gait", "--stop-time", "1", "--fmu-dir", str(fmu_dir), "-q", "--no-figure"]
    assert main(base + ["--out", str(tmp_path / "cosim")]) == 0
    mono = [a for a in base if a not in ("--fmu-dir", str(fmu_dir))]  # the monolithic engine needs no FMUs
    assert main(mono + ["--out", str(tmp_path / "mono"), "--engine", "monolithic"]) == 0
    assert main(base + ["--out", str(tmp_path / "same")]) == 0
    assert main(["compare", str(tmp_path / "cosim"), str(tmp_path / "mono"), str(tmp_path / "same"), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    import numpy as np

    from pmexo_fmu.runs.results import read_results

    c, a = read_results(str(tmp_path / "cosim" / "results.csv"))
    _, b = read_results(str(tmp_path / "mono" / "results.csv"))
    i = c.index("knee.theta")
    expected = float(np.degrees(np.sqrt(np.mean((b[:, i] - a[:, i]) ** 2))))
    assert rep["differences"]["mono"]["knee.theta"]["rms"] == pytest.approx(expected, rel=1e-9)
    assert rep["differences"]["mono"]["knee.theta"]["unit"] == "deg" and expected > 1e-4
    assert rep["differences"]["same"]["knee.theta"]["rms"] == 0.0  # a run is deterministic
    assert (tmp_path / "compare-cosim.png").stat().st_size > 10_000  # beside the run folder, not in it
    assert "compare.png" not in os.listdir(tmp_path / "cosim")
    assert main(["compare", str(tmp_path / "cosim")]) == 2
    assert "at least two runs" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["run", "nosuch"], ["run", "gait", "--set", "lam=abc"],
                                  ["run", "gait", "--set", "robust_gain=x"], ["converge", "gait", "--set", "lamm=1"],
                                  ["crosscheck", "compliance", "--set", "controller_leg=subject", "--set",
                                   "subject=none"],
                                  ["sweep", "gait", "--grid", "lamm=1"], ["sweep", "gait", "--grid", "lam=8,abc"],
                                  ["sweep", "nosuch", "--grid", "lam=8"]])
def test_a_bad_scenario_or_value_is_refused_before_the_engines_load(argv):
    """The refusal comes from the standard library alone: no numpy, scipy, matplotlib or fmpy is
    imported for it (they take a second or two; benchmarks/bench_startup.py measures it)."""
    code = ("import sys\nfrom pmexo_fmu.interfaces.cli import main\nrc = main(%r)\n"
            "print(rc, sorted(m for m in ('fmpy', 'scipy', 'matplotlib', 'numpy') if m in sys.modules))" % argv)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.stdout.split("\n")[-2] == "2 []", (r.stdout, r.stderr)
    assert "pmexo: error:" in r.stderr


def test_progress_off_a_terminal_is_a_line_every_few_seconds(capsys, monkeypatch):
    from pmexo_fmu.runs.runner import Progress

    monkeypatch.setattr(Progress, "LINE_EVERY_S", 0.0)
    p = Progress(30.0, True, "gait")
    p(12.5)
    p.close()
    assert capsys.readouterr().err == "pmexo: gait: 12.5 of 30 s simulated\n"
    q = Progress(30.0, False, "gait")  # -q, --json: nothing
    q(12.5)
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("argv, code, words", [
    (["--version", "extra"], 2, "--version takes no other argument"),
    (["validate", "nothere.fmu"], 2, "no such FMU file: nothere.fmu"),
    (["run", "gait", "--set", "controller=C"], 2, "did you mean 'c'?"),
    (["run", "gait", "--set", "robust_gain=eq4"], 2, "did you mean 'eq49'?"),
])
def test_bad_input_exits_2_and_says_what_was_meant(argv, code, words, capsys):
    assert main(argv) == code
    assert words in capsys.readouterr().err


def test_compares_default_figure_never_lands_inside_a_study_folder(tmp_path):
    from pmexo_fmu.runs.compare import default_figure_path

    sweep = tmp_path / "results" / "sweep-gait"
    (sweep / "runs" / "lam8").mkdir(parents=True)
    (sweep / "study.json").write_text("{}")
    assert default_figure_path(str(sweep / "runs" / "lam8")) == str(tmp_path / "results" / "compare-sweep-gait-lam8.png")
    (tmp_path / "results" / "gait").mkdir()
    assert default_figure_path(str(tmp_path / "results" / "gait")) == str(tmp_path / "results" / "compare-gait.png")


def test_one_fmu_location_rule_for_the_cli_and_the_api(tmp_path, monkeypatch):
    from pmexo_fmu.interfaces import api
    from pmexo_fmu.build import fmu_build

    monkeypatch.delenv("PMEXO_FMU_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)
    cache = fmu_build.default_fmu_dir()
    assert cache.startswith(str(tmp_path / "cache" / "pmexo-fmu" / "fmus-")) and api.default_fmu_dir is \
        fmu_build.default_fmu_dir  # outside the checkout: the user cache, never ./fmus made unasked
    (tmp_path / "fmus").mkdir()
    assert fmu_build.default_fmu_dir() == cache  # an fmus folder with no FMUs (docs/fmus holds the pages' index) is not one
    (tmp_path / "fmus" / "A.fmu").write_bytes(b"")
    assert fmu_build.default_fmu_dir() == "fmus"  # a folder of FMUs here is
    monkeypatch.setenv("PMEXO_FMU_DIR", str(tmp_path / "mine"))
    assert fmu_build.default_fmu_dir() == str(tmp_path / "mine")
    root = fmu_build.checkout_dir()
    if root is not None:  # an editable install: inside the checkout, its fmus/, from any of its folders
        monkeypatch.delenv("PMEXO_FMU_DIR")
        monkeypatch.chdir(root / "docs")
        assert fmu_build.default_fmu_dir() == str(root / "fmus")
