"""Every option of every command, against each engine and input kind, acts or is refused.

``OUTCOMES`` says, for each command and kind of input, what each option does: ``"acts"``
(the command's result differs from the same command without it) or ``"refused"`` (exit
status 2 and a message that names the option and says what applies instead, before any
file is written). A parser option without an entry fails the completeness test, so a new
option needs its outcome decided here.

A run command runs (a short run, deterministic: an option that acts changes what it
writes); the other commands' work functions are replaced by recorders of their arguments
(an option that acts changes what the command passes on; what those functions do with
their arguments is tested where they are).
"""

from __future__ import annotations

import json
import os
import shutil

import pytest

from pmexo_fmu.interfaces import cli
from pmexo_fmu.errors import PmexoError

A, R = "acts", "refused"
COMMON = {"--debug": A, "-q": A, "--json": A}

# command -> kind -> (base arguments, {option: outcome})
RUN_SCENARIO = {"--ssp": R, "--out": A, "--set": A, "--stop-time": A, "--no-figure": A, "--overwrite": A,
                "--start-values": R, "--output-interval": R, "--output-variables": R}
OUTCOMES = {
    "run": {
        "scenario-cosim": (["run", "gait"], {**RUN_SCENARIO, "--engine": A, "--algorithm": A,
                                              "--pneumatics-step": A, "--mechanics-step": A, "--fmu-dir": A,
                                              "--max-ticks": A, "--integrator": R, "--step": R}),
        "scenario-monolithic": (["run", "gait", "--engine", "monolithic"], {
            **RUN_SCENARIO, "--engine": A, "--algorithm": R, "--pneumatics-step": R, "--mechanics-step": R,
            "--fmu-dir": R, "--max-ticks": R, "--integrator": A, "--step": A}),
        "ssp": (["run", "--ssp", "SSP"], {
            "--ssp": A, "--out": A, "--set": R, "--stop-time": A, "--no-figure": A, "--overwrite": A, "--engine": R,
            "--algorithm": A, "--pneumatics-step": R, "--mechanics-step": R, "--fmu-dir": R, "--max-ticks": A,
            "--integrator": R, "--step": A, "--start-values": A, "--output-interval": A,
            "--output-variables": A}),
    },
    "scenarios": {"-": (["scenarios"], {})},
    "build": {"-": (["build", "KneeLoad"], {"--out": A})},
    "validate": {"-": (["validate", "x.fmu"], {})},
    "export-ssp": {"-": (["export-ssp", "gait", "--out", "x.ssp"], {
        "--out": A, "--set": A, "--stop-time": A, "--algorithm": R, "--pneumatics-step": A,
        "--mechanics-step": A, "--fmu-dir": A})},
    "converge": {"-": (["converge", "gait"], {
        "--out": A, "--set": A, "--stop-time": A, "--tolerance": A, "--steps": A, "--window": A,
        "--algorithm": A, "--fmu-dir": A, "--overwrite": A})},
    "crosscheck": {"-": (["crosscheck", "gait"], {"--out": A, "--set": A, "--stop-time": A, "--fmu-dir": A,
                                                  "--overwrite": A})},
    "sweep": {
        "cosim": (["sweep", "gait", "--grid", "lam=10,20"], {
            "--grid": A, "--out": A, "--set": A, "--stop-time": A, "--jobs": A, "--scheduler": A, "--fmu-dir": A,
            "--engine": A, "--keep-series": A, "--overwrite": A, "--max-runs": A}),
        "monolithic": (["sweep", "gait", "--grid", "lam=10,20", "--engine", "monolithic"], {
            "--grid": A, "--out": A, "--set": A, "--stop-time": A, "--jobs": A, "--scheduler": A, "--fmu-dir": R,
            "--engine": A, "--keep-series": A, "--overwrite": A, "--max-runs": A}),
        "scheduler": (["sweep", "gait", "--grid", "lam=10,20", "--scheduler", "tcp://h:1"], {
            "--grid": A, "--out": A, "--set": A, "--stop-time": A, "--jobs": R, "--scheduler": A, "--fmu-dir": A,
            "--engine": A, "--keep-series": A, "--overwrite": A, "--max-runs": A}),
    },
    "reproduce": {
        "local": (["reproduce"], {"--out": A, "--only": A, "--stop-time": A, "--readings": A, "--jobs": A,
                                  "--scheduler": A, "--fmu-dir": A, "--overwrite": A}),
        "scheduler": (["reproduce", "--scheduler", "tcp://h:1"], {
            "--out": A, "--only": A, "--stop-time": A, "--readings": A, "--jobs": R, "--scheduler": A,
            "--fmu-dir": A, "--overwrite": A}),
    },
    "compare": {"-": (["compare", "a", "b"], {"--signals": A, "--labels": A, "--out": A})},
    "study": {
        "cosim": (["study", "integral"], {"--out": A, "--engine": A, "--fmu-dir": A, "--jobs": A,
                                          "--overwrite": A, "--readings": R}),
        "monolithic": (["study", "integral", "--engine", "monolithic"], {
            "--out": A, "--engine": A, "--fmu-dir": R, "--jobs": A, "--overwrite": A, "--readings": R}),
        "latency": (["study", "latency"], {"--out": A, "--engine": A, "--fmu-dir": A, "--jobs": A,
                                           "--overwrite": A, "--readings": A}),
    },
}

# what each option is given in a test (the run's --fmu-dir is a second copy of the FMUs)
VALUES = {
    "--ssp": ["SSP"], "--out": ["other"], "--set": ["lam=15"], "--stop-time": ["0.06"], "--no-figure": [],
    "--engine": ["ENGINE"], "--algorithm": ["jacobi"], "--pneumatics-step": ["0.0005"],
    "--mechanics-step": ["0.0005"], "--fmu-dir": ["FMUS2"], "--max-ticks": ["10"], "--integrator": ["solve_ivp"],
    "--step": ["0.0005"], "--start-values": ["knee.J", "0.7"], "--output-interval": ["0.02"],
    "--output-variables": ["knee.theta"], "--tolerance": ["0.5"], "--steps": ["0.001,0.002"],
    "--window": ["0:1"], "--grid": ["lam=30"], "--jobs": ["2"], "--scheduler": ["tcp://other:2"],
    "--keep-series": [], "--only": ["fig5"], "--readings": ["model"], "--signals": ["knee.theta"],
    "--labels": ["x,y"], "--max-runs": ["5"], "-q": [], "--json": [], "--debug": [], "--overwrite": [],
}


def _parser_options():
    """command -> every option string its parser takes (the hidden ones too), long form."""
    sub = cli.parser()._subparsers._group_actions[0].choices
    out = {}
    for name, p in sub.items():
        opts = set()
        for a in p._actions:
            if a.option_strings and "--help" not in a.option_strings:
                opts.add("-q" if "-q" in a.option_strings else max(a.option_strings, key=len))
        out[name] = opts
    return out


def test_every_option_of_every_command_has_an_outcome_for_each_kind():
    options = _parser_options()
    assert set(options) == set(OUTCOMES)
    for command, kinds in OUTCOMES.items():
        for kind, (_, table) in kinds.items():
            assert set(table) | set(COMMON) == options[command], (command, kind)


def _cases(outcome):
    return list(_iter_cases(outcome))


def _iter_cases(outcome):
    for command, kinds in OUTCOMES.items():
        for kind, (_, table) in kinds.items():
            for option, o in {**table, **COMMON}.items():
                if o == outcome:
                    yield pytest.param(command, kind, option, id=f"{command}[{kind}]{option}")


@pytest.fixture(scope="module")
def world(tmp_path_factory, fmu_dir):
    """A folder with ./fmus (the session's FMUs), a second copy of them, an exported SSP and two runs."""
    root = tmp_path_factory.mktemp("options")
    os.symlink(fmu_dir, root / "fmus")
    shutil.copytree(fmu_dir, root / "fmus2")
    cwd = os.getcwd()
    os.chdir(root)
    try:
        assert cli.main(["export-ssp", "gait", "--out", "gait.ssp", "-q"]) == 0
        assert cli.main(["export-ssp", "gait", "--set", "lam=15", "--out", "lam15.ssp", "-q"]) == 0
        for name in ("a", "b"):
            assert cli.main(["run", "gait", "--engine", "monolithic", "--stop-time", "0.2", "--no-figure",
                             "--out", name, "-q"] + (["--set", "lam=15"] if name == "b" else [])) == 0
    finally:
        os.chdir(cwd)
    (root / "x.fmu").write_bytes(b"")  # a file for validate (a missing one is refused before the options act)
    return root


def _argv(command, kind, option):
    base, _ = OUTCOMES[command][kind]
    values = VALUES[option]
    if option == "--engine":
        values = ["cosim" if "monolithic" in base else "monolithic"]
    if option == "--ssp" and kind == "ssp":  # another system than the base's
        values = ["lam15.ssp"]
    argv = [a.replace("SSP", "gait.ssp") for a in base]
    extra = [v.replace("SSP", "gait.ssp").replace("FMUS2", "fmus2") for v in values]
    return argv, argv + [option] + extra


def _quick(argv):
    """A short run (the runs' own --stop-time, --out and --no-figure unless under test)."""
    if argv[0] != "run":
        return argv
    extra = []
    if "--stop-time" not in argv:
        extra += ["--stop-time", "0.05"]
    if "--out" not in argv:
        extra += ["--out", "out"]
    return argv + extra


def _outcome(argv, capsys, recorded, holding=None):
    """What the command did: its exit status, a digest of its stdout, what it wrote or passed on
    (into ``out``, which holds a copy of the run folder ``holding`` first if given)."""
    recorded.clear()
    if holding is not None:
        shutil.copytree(holding, "out")
    code = cli.main(_quick(argv))
    out, err = capsys.readouterr()
    kind = "empty" if not out else "json" if out.lstrip().startswith(("{", "[")) else "text"
    files = {}
    for folder in ("out", "other"):
        if os.path.isdir(folder):
            for name in sorted(os.listdir(folder)):
                if name == "summary.json":
                    s = json.load(open(os.path.join(folder, name)))
                    for k in ("wall_time_s", "real_time_factor"):
                        s.pop(k, None)
                    files[f"{folder}/{name}"] = s
                elif name == "results.csv":
                    files[f"{folder}/{name}"] = open(os.path.join(folder, name)).read()
                else:
                    files[f"{folder}/{name}"] = True
            shutil.rmtree(folder)
    return code, kind, files, json.dumps(recorded, default=str, sort_keys=True), err


@pytest.fixture
def recorded(monkeypatch):
    """The work functions of the commands other than run, replaced by recorders of their arguments."""
    class Calls(list):
        fail = False

    calls = Calls()

    def recorder(result):
        def fn(*args, **kwargs):
            calls.append([args, kwargs])
            if calls.fail:
                raise PmexoError("a planned failure")
            return result
        return fn

    import orchestration.ssp
    import pmexo_fmu.studies.further
    import pmexo_fmu.runs.compare
    import pmexo_fmu.studies.converge
    import pmexo_fmu.studies.crosscheck
    import pmexo_fmu.build.fmu_set
    import pmexo_fmu.studies.reproduce
    import pmexo_fmu.studies.sweep
    import pmexo_fmu.build.validate

    def export(system, path):
        if calls.fail:
            raise PmexoError("a planned failure")
        calls.append([[(c.name, os.path.realpath(c.fmu), c.step, sorted(c.parameters.items()))
                       for c in system.components], repr(system.experiment), str(path)])
        return path

    monkeypatch.setattr(orchestration.ssp, "export_ssp", export)
    monkeypatch.setattr(pmexo_fmu.build.fmu_set, "build_fmus", recorder(["KneeLoad.fmu"]))
    monkeypatch.setattr(pmexo_fmu.build.validate, "validate", recorder([]))
    monkeypatch.setattr(pmexo_fmu.studies.converge, "run_study", recorder({}))
    monkeypatch.setattr(pmexo_fmu.studies.crosscheck, "crosscheck", recorder({}))
    monkeypatch.setattr(pmexo_fmu.studies.sweep, "sweep", recorder([]))
    monkeypatch.setattr(pmexo_fmu.studies.reproduce, "reproduce", recorder(
        {"runs": 0, "wall_time_s": 0.0, "jobs": 1, "trends": [], "failed": []}))
    import importlib

    compare_module = importlib.import_module("pmexo_fmu.runs.compare")  # pmexo_fmu.runs.compare is the API function
    monkeypatch.setattr(compare_module, "compare", recorder(
        {"baseline": "a", "runs": [], "differences": {}, "figure": None, "signals": []}))
    monkeypatch.setattr(pmexo_fmu.studies.further, "integral_study", recorder({"verdict": {"paper_claim": "-"}}))
    monkeypatch.setattr(pmexo_fmu.studies.further, "assist_study", recorder({}))
    import pmexo_fmu.studies.latency

    monkeypatch.setattr(pmexo_fmu.studies.latency, "latency_study", recorder({"margins_ms": {}}))
    return calls


@pytest.mark.parametrize("command, kind, option", _cases(R))
def test_an_option_that_would_not_act_is_refused_by_name(command, kind, option, world, monkeypatch, capsys,
                                                          recorded):
    monkeypatch.chdir(world)
    _, argv = _argv(command, kind, option)
    code, _, files, calls, err = _outcome(argv, capsys, recorded)
    assert code == 2, err
    assert option in err and "does not apply to" in err, err
    assert files == {} and calls == "[]"  # refused before anything is written or run


WITHOUT: dict = {}


@pytest.mark.parametrize("command, kind, option", _cases(A))
def test_an_option_that_acts_changes_what_the_command_does(command, kind, option, world, monkeypatch, capsys,
                                                           recorded):
    monkeypatch.chdir(world)
    base, argv = _argv(command, kind, option)
    if option == "--debug":  # shows the traceback of an error instead of the message
        if command == "run":
            bad = base + ["--set", "nope=1"]
        elif command == "scenarios":
            bad = ["scenarios", "nowhere"]
        else:
            bad = base
            recorded.fail = True  # the work function raises a PmexoError
        assert cli.main(_quick(bad)) == 2
        with pytest.raises(PmexoError):
            cli.main(_quick(bad + ["--debug"]))
        return
    if option == "--overwrite" and command == "run":  # replaces the run of another configuration there
        without = _outcome(base, capsys, recorded, holding="b")
        with_it = _outcome(argv, capsys, recorded, holding="b")
        assert without[0] == 2 and with_it[0] == 0, with_it[4]
        return
    if (command, kind) not in WITHOUT:  # each base once: the runs are deterministic
        WITHOUT[command, kind] = _outcome(base, capsys, recorded)
    without = WITHOUT[command, kind]
    with_it = _outcome(argv, capsys, recorded)
    assert without[0] in (0, 1) or option == "--max-ticks", without[4]
    assert with_it[:4] != without[:4], f"{' '.join(argv)} did the same as without {option}"
