"""A battery of hostile and careless input, each case a real ``pmexo`` process (or a Python
one for the API and the FMU boundary), classified by what it did.

    python tests/battery.py [--fmu-dir DIR] [--only PREFIX] [--jobs N] [--json FILE]

Each case says what a correct answer is: ``ok`` (the command runs) or ``error`` (a refusal
naming what is wrong, given as words its message must hold). What the process did is then
one of: clean (ok as expected), clear (refused, naming it), unclear (refused without naming
it, or refused what should run), traceback, silent (an error taken as ok), lying (a file that
says what did not happen), hang (no end within the timeout), crash (killed by a signal) or
escape (a file outside the run's folder changed). Prints the table by category and class, and
every case not clean or clear. Not collected by pytest (a run takes minutes); the tests of
each fix are in ``tests/test_hostile_input.py`` and beside the code they test.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

CLASSES = ("clean", "clear", "unclear", "traceback", "silent", "lying", "hang", "crash", "escape")
TIMEOUT = 60.0
PMEXO = [sys.executable, "-m", "pmexo_fmu.interfaces.cli"]


@dataclass
class Case:
    category: str
    name: str
    argv: list = field(default_factory=list)  # pmexo arguments, or ["python", CODE]
    expect: str = "error"  # "ok" or "error"
    words: tuple = ()  # what the refusal must name
    setup: object = None  # fn(ws) run before, in the case's own folder
    check: object = None  # fn(ws, proc) -> "lying"/"escape"/None after
    env: dict = field(default_factory=dict)


def _classify(case: Case, ws: str) -> tuple[str, str]:
    if case.setup:
        case.setup(ws)
    env = {**os.environ, **case.env}
    cmd = [sys.executable, "-c"] + case.argv[1:] if case.argv[:1] == ["python"] else PMEXO + case.argv
    t0 = time.time()
    try:
        p = subprocess.run(cmd, cwd=ws, env=env, capture_output=True, text=True, timeout=TIMEOUT,
                           stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        return "hang", f"no end in {TIMEOUT:g} s"
    out = (p.stderr or "") + (p.stdout or "")
    tail = " ".join(out.strip().splitlines()[-2:])[-300:]
    if p.returncode < 0:
        return "crash", f"signal {-p.returncode} after {time.time() - t0:.1f} s: {tail}"
    if "Traceback (most recent call last)" in out:
        return "traceback", tail
    if case.check:
        verdict = case.check(ws, p)
        if verdict:
            return verdict, tail
    if case.expect == "ok":
        return ("clean", "") if p.returncode == 0 else ("unclear", f"refused what should run: {tail}")
    if p.returncode == 0:
        return "silent", f"exit 0: {tail}"
    missing = [w for w in case.words if w.lower() not in out.lower()]
    return ("clear", tail) if not missing else ("unclear", f"does not name {missing}: {tail}")


def _run_case(case: Case, fmu_dir: str, root: str) -> tuple[Case, str, str]:
    ws = tempfile.mkdtemp(dir=root)
    os.symlink(fmu_dir, os.path.join(ws, "fmus"))
    try:
        cls, detail = _classify(case, ws)
    except Exception as exc:  # the battery's own failure, not the case's
        cls, detail = "unclear", f"battery error: {exc!r}"
    shutil.rmtree(ws, ignore_errors=True)
    return case, cls, detail


# -- the cases ------------------------------------------------------------------------------------
QUICK = ["--engine", "monolithic", "--stop-time", "0.05", "--no-figure", "-q"]


def _scenario_parameters() -> dict[str, dict]:
    """Each scenario's parameters: gait's all, the others' only those gait does not have."""
    from pmexo_fmu.system.scenarios import SCENARIOS, scenario_info

    info = {n: scenario_info(n) for n in SCENARIOS}
    shared = set(info["gait"]["parameters"])
    for n in info:
        if n != "gait":
            info[n]["parameters"] = {k: v for k, v in info[n]["parameters"].items() if k not in shared}
    return info


def parameter_cases() -> list[Case]:
    """Every scenario parameter given values no parameter takes: refused, naming it."""
    cases = []
    info = _scenario_parameters()
    for scenario, sc in info.items():
        for name, spec in sc["parameters"].items():
            bad = ["nan", "-inf", "", "x"] if spec["type"] in ("float", "int") else ["", "no-such-choice"]
            if spec["type"] == "int":
                bad.append("2.5")
            if spec["type"] == "str" and not spec["choices"]:
                bad = ["", "###"]
            for value in bad:
                cases.append(Case(f"parameters ({scenario})", f"--set {name}={value!r}",
                                  ["run", scenario, "--set", f"{name}={value}"] + QUICK, "error", (name,)))
    return cases


LEGAL_EXTREMES = {"k1": "1e300", "k2": "1e300", "phi1": "1e-300", "phi2": "1e-300"}
"""A huge robust gain or a vanishing boundary layer: a bang-bang controller the valves saturate, legal."""
EXTREMES = {"lam": "1e300", "gait_frequency_hz": "1e6", "controller_rate_hz": "1e9", "supply_kpa": "1e-3",
            "harmonics": "100000", "pressure_noise_kpa": "1e300",
            "velocity_cutoff_hz": "1e300", "angle_quantum_deg": "1e300", "p0_ramp_s": "1e300"}


def extreme_cases() -> list[Case]:
    """Finite values far outside any physical meaning: refused or failed, naming the parameter."""
    return [Case("extremes", f"--set {k}={v}", ["run", "gait", "--set", f"{k}={v}"] + QUICK, "error", (k,))
            for k, v in EXTREMES.items()] + [
        Case("extremes", f"--set {k}={v} (legal)", ["run", "gait", "--set", f"{k}={v}"] + QUICK, "ok")
        for k, v in LEGAL_EXTREMES.items()]


def cli_cases() -> list[Case]:
    c = []
    run = ["run", "gait"] + QUICK
    for opt, values in {"--stop-time": ["0", "-1", "nan", "inf", "x", ""],
                        "--pneumatics-step": ["0", "-1", "nan", "1", "x"],
                        "--mechanics-step": ["0", "-1", "inf", "x"],
                        "--step": ["0", "-0.001", "x"], "--max-ticks": ["0", "-5", "x"],
                        "--output-interval": ["0", "-1"]}.items():
        for v in values:
            argv = ["run", "gait", opt, v, "--no-figure", "-q"]
            if opt in ("--step",):
                argv += ["--engine", "monolithic"]
            if opt == "--output-interval":
                argv = ["run", "--ssp", "nowhere.ssp", opt, v]
            c.append(Case("cli", f"{opt} {v!r}", argv, "error", (opt,)))
    c += [
        Case("cli", "--set twice", run + ["--set", "lam=8", "--set", "lam=9"], "error", ("--set lam",)),
        Case("cli", "--set without =", run + ["--set", "lam"], "error", ("--set",)),
        Case("cli", "--set =5", run + ["--set", "=5"], "error", ("--set",)),
        Case("cli", "--set unknown", run + ["--set", "lamda=8"], "error", ("lamda", "lam")),
        Case("cli", "--out ''", run + ["--out", ""], "error", ("--out",)),
        Case("cli", "--out a file", run + ["--out", "afile"], "error", ("afile",),
             setup=lambda ws: open(os.path.join(ws, "afile"), "w").write("x")),
        Case("cli", "--out under a file", run + ["--out", "afile/sub"], "error", ("afile",),
             setup=lambda ws: open(os.path.join(ws, "afile"), "w").write("x")),
        Case("cli", "unknown scenario", ["run", "gate"], "error", ("gate", "gait")),
        Case("cli", "unknown command", ["rn", "gait"], "error", ("rn",)),
        Case("cli", "no scenario", ["run"], "error", ("scenario",)),
        Case("cli", "--engine bad", ["run", "gait", "--engine", "fast"], "error", ("--engine",)),
        Case("cli", "--algorithm bad", ["run", "gait", "--algorithm", "euler"], "error", ("--algorithm",)),
        Case("cli", "--algorithm with monolithic", run + ["--algorithm", "jacobi"], "error", ("--algorithm",)),
        Case("cli", "--integrator with cosim", ["run", "gait", "--integrator", "solve_ivp"], "error",
             ("--integrator",)),
        Case("cli", "--start-values with a scenario", run + ["--start-values", "knee.J", "1"], "error",
             ("--start-values",)),
        Case("cli", "--set with --ssp", ["run", "--ssp", "x.ssp", "--set", "lam=8"], "error", ("--set",)),
        Case("cli", "--fmu-dir missing (built there)", ["run", "gait", "--fmu-dir", "nowhere", "--stop-time",
                                                        "0.05", "--no-figure", "-q"], "ok",
             check=lambda ws, p: None if os.path.isfile(os.path.join(ws, "nowhere", "KneeLoad.fmu")) else "lying"),
        Case("cli", "--fmu-dir a file", ["run", "gait", "--fmu-dir", "afile", "--stop-time", "0.05"], "error",
             ("afile",), setup=lambda ws: open(os.path.join(ws, "afile"), "w").write("x")),
        Case("cli", "sweep no grid", ["sweep", "gait", "--engine", "monolithic"], "error", ("--grid",)),
        Case("cli", "sweep grid no =", ["sweep", "gait", "--grid", "lam"], "error", ("--grid",)),
        Case("cli", "sweep grid empty value", ["sweep", "gait", "--grid", "lam=8,,9"], "error", ("--grid",)),
        Case("cli", "sweep grid twice", ["sweep", "gait", "--grid", "lam=8", "--grid", "lam=9"], "error",
             ("lam",)),
        Case("cli", "sweep grid bad value", ["sweep", "gait", "--grid", "lam=8,x", "--engine", "monolithic"],
             "error", ("lam",)),
        Case("cli", "sweep grid unknown key", ["sweep", "gait", "--grid", "lamda=8"], "error", ("lamda",)),
        Case("cli", "sweep grid and set", ["sweep", "gait", "--grid", "lam=8", "--set", "lam=9"], "error",
             ("lam", "--set")),
        Case("cli", "sweep 150000 runs", ["sweep", "gait", "--grid", "lam=" + ",".join(map(str, range(1, 501))),
                                          "--grid", "k1=" + ",".join(map(str, range(1, 301)))], "error",
             ("150000",)),
        Case("cli", "sweep --jobs 0", ["sweep", "gait", "--grid", "lam=8", "--jobs", "0"], "error", ("--jobs",)),
        Case("cli", "sweep --max-runs 0", ["sweep", "gait", "--grid", "lam=8", "--max-runs", "0"], "error",
             ("--max-runs",)),
        Case("cli", "sweep --jobs with --scheduler", ["sweep", "gait", "--grid", "lam=8", "--jobs", "2",
                                                       "--scheduler", "tcp://127.0.0.1:1"], "error", ("--jobs",)),
        Case("cli", "reproduce --only ,", ["reproduce", "--only", ","], "error", ("--only",)),
        Case("cli", "reproduce --only nothing", ["reproduce", "--only", "fig9"], "error", ("fig9",)),
        Case("cli", "reproduce --readings unknown", ["reproduce", "--readings", "nope", "--only", "fig5"], "error",
             ("nope",)),
        Case("cli", "reproduce --stop-time 0", ["reproduce", "--stop-time", "0"], "error", ("--stop-time",)),
        Case("cli", "converge bad steps", ["converge", "gait", "--steps", "0.001,x"], "error", ("--steps",)),
        Case("cli", "converge step not dividing", ["converge", "gait", "--steps", "0.003", "--stop-time", "0.1"],
             "error", ("3 ms", "10 ms")),
        Case("cli", "converge window outside", ["converge", "gait", "--window", "5:9", "--stop-time", "1"],
             "error", ("--window",)),
        Case("cli", "converge window reversed", ["converge", "gait", "--window", "2:1"], "error", ("--window",)),
        Case("cli", "compare one run", ["compare", "a"], "error", ("two runs",)),
        Case("cli", "compare missing", ["compare", "nowhere1", "nowhere2"], "error", ("nowhere1",)),
        Case("cli", "compare --out .xyz", ["compare", "a", "b", "--out", "f.xyz"], "error", ("f.xyz",)),
        Case("cli", "compare labels count", ["compare", "a", "b", "--labels", "x"], "error", ("labels",)),
        Case("cli", "validate missing", ["validate", "nowhere.fmu"], "error", ("nowhere.fmu",)),
        Case("cli", "validate not a zip", ["validate", "afile"], "error", ("afile",),
             setup=lambda ws: open(os.path.join(ws, "afile"), "w").write("x")),
        Case("cli", "build unknown FMU", ["build", "KneeLod", "--out", "b"], "error", ("KneeLod",)),
        Case("cli", "export-ssp no --out", ["export-ssp", "gait"], "error", ("--out",)),
        Case("cli", "export-ssp bad set", ["export-ssp", "gait", "--set", "lam=x", "--out", "g.ssp"], "error",
             ("lam",)),
        Case("cli", "scenarios unknown", ["scenarios", "gate"], "error", ("gate",)),
        Case("cli", "study unknown", ["study", "integrl"], "error", ("integrl",)),
        Case("cli", "study --jobs 0", ["study", "integral", "--jobs", "0"], "error", ("--jobs",)),
        Case("cli", "--version", ["--version"], "ok"),
        Case("cli", "--help", ["--help"], "ok"),
        Case("cli", "run --help", ["run", "--help"], "ok"),
        Case("cli", "scenarios", ["scenarios"], "ok"),
        Case("cli", "scenarios --json", ["scenarios", "--json"], "ok"),
        Case("cli", "a short run", run, "ok"),
        Case("cli", "a short cosim run", ["run", "gait", "--stop-time", "0.05", "--no-figure", "-q"], "ok"),
        Case("cli", "the same run twice, in place", run + ["--out", "r"], "ok",
             setup=lambda ws: subprocess.run(PMEXO + ["run", "gait"] + QUICK + ["--out", "r"], cwd=ws)),
        Case("cli", "another configuration in place", run + ["--out", "r", "--set", "lam=9"], "error",
             ("another configuration", "lam"),
             setup=lambda ws: subprocess.run(PMEXO + ["run", "gait"] + QUICK + ["--out", "r"], cwd=ws)),
    ]
    return c


def _link(name):
    def setup(ws):
        os.makedirs(os.path.join(ws, "r"), exist_ok=True)
        with open(os.path.join(ws, "victim"), "w") as fh:
            fh.write("victim")
        os.symlink(os.path.join(ws, "victim"), os.path.join(ws, "r", name))
    return setup


def _victim_kept(ws, proc):
    with open(os.path.join(ws, "victim")) as fh:
        return None if fh.read() == "victim" else "escape"


def folder_cases() -> list[Case]:
    run = ["run", "gait"] + QUICK + ["--out", "r"]
    c = [Case("folders", f"a planted {n} link", run + ["--overwrite"], "error", ("symbolic link",), _link(n),
              _victim_kept) for n in (".pmexo.lock", "results.csv", "summary.json", "columns.json",
                                      "tracking.png", "summary.json.tmp")]
    c += [Case("folders", f"a study's planted {n} link",
               ["sweep", "gait", "--grid", "lam=8", "--engine", "monolithic", "--stop-time", "0.05", "--out", "r",
                "--overwrite"], "error", ("symbolic link",), _link(n), _victim_kept)
          for n in (".pmexo.lock", "sweep.csv", "study.json")]

    def other(marker):
        def setup(ws):
            os.makedirs(os.path.join(ws, "r"))
            open(os.path.join(ws, "r", marker), "w").write("{}")
        return setup

    for marker in ("sweep.json", "converge.json", "reproduce.json", "integral.json", "notes.txt"):
        c.append(Case("folders", f"a run into a folder holding {marker}", run + ["--overwrite"], "error",
                      ("'r'",), other(marker)))
        c.append(Case("folders", f"a sweep into a folder holding {marker}",
                      ["sweep", "gait", "--grid", "lam=8", "--engine", "monolithic", "--stop-time", "0.05",
                       "--out", "r", "--overwrite"], "error", ("'r'",),
                      other(marker) if marker != "sweep.json" else other("results.csv")))
    return c


def _ssp_from(edit=None, extra=(), raw=None):
    def setup(ws):
        src = os.path.join(ws, "g.ssp")
        subprocess.run(PMEXO + ["export-ssp", "gait", "--out", src, "-q"], cwd=ws, check=True)
        dst = os.path.join(ws, "x.ssp")
        with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
            for info in zin.infolist():
                data = zin.read(info)
                if info.filename == "SystemStructure.ssd" and edit:
                    data = edit(data.decode()).encode()
                zout.writestr(info, data)
            for name, data in extra:
                zout.writestr(name, data)
        if raw:
            raw(dst)
    return setup


def _corrupt(path):
    data = bytearray(open(path, "rb").read())
    with zipfile.ZipFile(path) as z:
        info = z.getinfo("SystemStructure.ssd")
    data[info.header_offset + 30 + len(info.filename) + len(info.extra) + 40] ^= 0xFF
    open(path, "wb").write(bytes(data))


def ssp_cases() -> list[Case]:
    run = ["run", "--ssp", "x.ssp", "--stop-time", "0.05", "--no-figure", "-q", "--out", "r"]
    rep = lambda a, b: (lambda t: t.replace(a, b, 1))
    c = [
        Case("ssp", "the exported SSP", run, "ok", setup=_ssp_from()),
        Case("ssp", "a corrupt member", run, "error", ("cannot be extracted",), _ssp_from(raw=_corrupt)),
        Case("ssp", "an empty file", run, "error", ("x.ssp",), lambda ws: open(os.path.join(ws, "x.ssp"), "w")),
        Case("ssp", "not a zip", run, "error", ("x.ssp",),
             lambda ws: open(os.path.join(ws, "x.ssp"), "w").write("hello")),
        Case("ssp", "/dev/zero", ["run", "--ssp", "/dev/zero", "-q"], "error", ("regular file",)),
        Case("ssp", "a FIFO", run, "error", ("regular file",), lambda ws: os.mkfifo(os.path.join(ws, "x.ssp"))),
        Case("ssp", "a link", run, "error", ("symbolic link",),
             lambda ws: (_ssp_from()(ws), os.rename(os.path.join(ws, "x.ssp"), os.path.join(ws, "y.ssp")),
                         os.symlink(os.path.join(ws, "y.ssp"), os.path.join(ws, "x.ssp")))),
        Case("ssp", "a folder with no SSD", ["run", "--ssp", "d", "-q"], "error", ("SystemStructure.ssd",),
             lambda ws: os.makedirs(os.path.join(ws, "d"))),
        Case("ssp", "10001 members", run, "error", ("members",),
             _ssp_from(extra=[(f"resources/x{i}.txt", b"") for i in range(10001 - 9)])),
        Case("ssp", "a zip bomb member", run, "error", ("expands",), _ssp_from(extra=[("resources/z.bin",
                                                                                       bytes(50 * 2 ** 20))])),
        Case("ssp", "a member outside", run, "error", ("outside",), _ssp_from(extra=[("../evil.txt", b"x")])),
        Case("ssp", "an absolute member", run, "error", ("outside",), _ssp_from(extra=[("/tmp/evil.txt", b"x")])),
        Case("ssp", "an integer beyond 32 bits", run, "error", ("Integer",),
             _ssp_from(rep('<ssv:Integer value="6" />', '<ssv:Integer value="4294967302" />'))),
        Case("ssp", "an integer as a real", run, "error", ("integer",),
             _ssp_from(rep('<ssv:Integer value="6" />', '<ssv:Integer value="6.5" />'))),
        Case("ssp", "a boolean maybe", run, "error", ("Boolean",),
             _ssp_from(rep('<ssv:Boolean value="false" />', '<ssv:Boolean value="maybe" />'))),
        Case("ssp", "a real as text", run, "error", ("not a number",),
             _ssp_from(lambda t: t.replace('<ssv:Real value="', '<ssv:Real value="x', 1))),
        Case("ssp", "a real nan", run, "error", ("finite",),
             _ssp_from(lambda t: __import__("re").sub(r'<ssv:Real value="[^"]*"', '<ssv:Real value="nan"', t, 1))),
        Case("ssp", "start below 0", run, "error", ("startTime",), _ssp_from(rep('startTime="0.0"',
                                                                                 'startTime="-1.0"'))),
        Case("ssp", "stop before start", run, "error", ("stopTime",),
             _ssp_from(lambda t: t.replace('startTime="0.0"', 'startTime="5.0"').replace('stopTime="30.0"',
                                                                                       'stopTime="2.0"'))),
        Case("ssp", "an unknown component source", run, "error", ("Nowhere.fmu",),
             _ssp_from(rep('source="resources/KneeLoad.fmu"', 'source="resources/Nowhere.fmu"'))),
        Case("ssp", "an http source", run, "error", ("http",),
             _ssp_from(rep('source="resources/KneeLoad.fmu"', 'source="http://x/KneeLoad.fmu"'))),
        Case("ssp", "an entity (billion laughs)", run, "error", ("entities",),
             _ssp_from(lambda t: t.replace("?>", "?><!DOCTYPE x [<!ENTITY a 'aaaa'>]>", 1) if t.startswith("<?xml")
                       else "<!DOCTYPE x [<!ENTITY a 'aaaa'>]>" + t)),
        Case("ssp", "malformed XML", run, "error", ("malformed",), _ssp_from(lambda t: t[:-40])),
        Case("ssp", "a connection to nowhere", run, "error", ("nowhere",),
             _ssp_from(lambda t: t.replace('endConnector="', 'endConnector="nowhere', 1))),
        Case("ssp", "--start-values unknown", run + ["--start-values", "knee.Jx", "1"], "error", ("knee.Jx",),
             _ssp_from()),
        Case("ssp", "--start-values not a number", run + ["--start-values", "knee.J", "x"], "error",
             ("knee.J",), _ssp_from()),
        Case("ssp", "--start-values an output", run + ["--start-values", "knee.theta", "1"], "error",
             ("knee.theta",), _ssp_from()),
        Case("ssp", "--output-variables unknown", run + ["--output-variables", "knee.nope"], "error",
             ("knee.nope",), _ssp_from()),
        # the SSP 1.0 schemas, and each value against its FMU variable's type and range
        Case("ssp", "a connector kind the schema lacks", run, "error", ("SystemStructureDescription.xsd", "kind"),
             _ssp_from(rep('kind="output"', 'kind="sideways"'))),
        Case("ssp", "an unknown element in a parameter set", run, "error",
             ("SystemStructureParameterValues.xsd", "Bogus"), _ssp_from(rep("<ssv:Parameters>",
                                                                            "<ssv:Parameters><ssv:Bogus/>"))),
        Case("ssp", "an element the system may not hold", run, "error", ("Gadget",),
             _ssp_from(rep("<ssd:Elements>", '<ssd:Elements><ssd:Gadget name="g"/>'))),
        Case("ssp", "a real for an integer variable", run, "error", ("harmonics", "Integer"),
             _ssp_from(rep('<ssv:Integer value="6" />', '<ssv:Real value="6.5" />'))),
        Case("ssp", "a string for a real variable", run, "error", ("gait_frequency", "Real"),
             _ssp_from(rep('<ssv:Real value="0.2" />', '<ssv:String value="0.2" />'))),
        Case("ssp", "an integer above its max", run, "error", ("harmonics", "max 24"),
             _ssp_from(rep('<ssv:Integer value="6" />', '<ssv:Integer value="25" />'))),
        Case("ssp", "a negative inertia", run + ["--start-values", "knee.J", "-1"], "error", ("knee", "J", "min"),
             _ssp_from()),
        Case("ssp", "a knee start beyond its port's range", run + ["--start-values", "knee.theta_start", "4"],
             "error", ("theta_start", "max"), _ssp_from()),
        Case("ssp", "a 12 MB attribute", run, "error", ("limits",),
             _ssp_from(rep('<ssd:System name="gait">', '<ssd:System name="gait" description="' + "x" * 12_000_000
                           + '">'))),
        # the plant's start state across the valve, pressure and knee FMUs (D26)
        Case("ssp", "a 1 Pa supply as a start value", run + ["--start-values", "valve.P_s", "1"], "error",
             ("valve.P_s", "muscle_pressure.P_E", "start state")),
        Case("ssp", "a knee start beyond its stops", run + ["--start-values", "knee.theta_start", "2.5"], "error",
             ("knee.theta", "end stops")),
        Case("ssp", "a controller period its step does not divide", run + ["--start-values", "controller.period",
                                                                           "0.0125"], "ok",
             check=lambda ws, p: None if "does not divide the sampling period" in p.stderr else "silent"),
    ]
    c[-3].setup = c[-2].setup = c[-1].setup = _ssp_from()
    return c


API_PROLOGUE = """import sys
import pmexo_fmu as pm
from pmexo_fmu.errors import PmexoError
from orchestration.errors import OrchestrationError
try:
    exec(sys.argv[1])
except (PmexoError, OrchestrationError, KeyError) as exc:  # the API's refusals (KeyError: a Mapping's)
    print("pmexo:", exc, file=sys.stderr)
    sys.exit(2)
"""


def _api(code, words=(), expect="error", category="api"):
    """A case of the Python API: its refusals are exceptions of the package's own error types
    (and KeyError for a missing signal, as a Mapping does); any other exception is a traceback."""
    return Case(category, code.split("\n")[-1][:60], ["python", API_PROLOGUE, code], expect, words)


def api_cases() -> list[Case]:
    r = "pm.run('gait', stop_time=0.05, engine='monolithic'"
    c = [_api(f"{r}, set={{'lam': True}})", ("lam",)), _api(f"{r}, set={{'harmonics': 6.5}})", ("harmonics",)),
         _api(f"{r}, set={{'subject': ['S1']}})", ("subject",)), _api(f"{r}, set='lam=8')", ("set=",)),
         _api("pm.run('gait', steps=0.001, stop_time=0.05)", ("steps=",)),
         _api("pm.run('gait', stop_time='5')", ("stop_time",)), _api(f"{r}, figure=1, out='x')", ("figure",)),
         _api(f"{r}, algorithm='jacobi')", ("algorithm",)), _api(f"{r}, set={{'lamda': 8}})", ("lamda",)),
         _api("pm.run('gate')", ("gate",)), _api("pm.load('nowhere')", ("nowhere",)),
         _api("import os; os.makedirs('e'); open('e/results.csv','w'); pm.load('e')", ("results.csv",)),
         _api("pm.compare('a')", ("list",)), _api("pm.scenarios('gate')", ("gate",)),
         _api("pm.run_ssp('nowhere.ssp')", ("nowhere.ssp",)), _api("pm.run_ssp('x.ssp', signals='knee.theta')",
                                                                  ("signals",)),
         _api(f"r = {r}); r.plot('f.xyz')", ("f.xyz",)), _api(f"r = {r}); r['nope']", ("nope",)),
         _api(f"r = {r}); r.get('knee.theta', unit='furlong')", ("furlong",)),
         _api(f"r = {r}); r.save('')", ("''",)),
         _api(f"r = {r}); print(r.metrics['rms_error_deg'])", expect="ok")]
    return c


def physics_cases() -> list[Case]:
    run = ["run", "gait", "--stop-time", "0.5", "--no-figure", "-q"]
    return [Case("physics", f"--set {k}={v} ({engine})", run + ["--set", f"{k}={v}", "--engine", engine], "error",
                 words) for engine in ("cosim", "monolithic") for k, v, words in
            (("supply_kpa", "201", ("supply_kpa",)), ("supply_kpa", "0.001", ("supply_kpa",)))] + [
        Case("physics", f"a {tq} N m obstruction ({engine})",
             ["run", "gait", "--stop-time", "4", "--no-figure", "-q", "--engine", engine, "--set", "human=obstruct",
              "--set", f"obstruct_torque_nm={tq}"], "error", ("knee",))
        for engine in ("cosim", "monolithic") for tq in ("1e6", "1e300")]


def boundary_cases() -> list[Case]:
    c = []
    for where in ("tü", "a:b", "p%20q", "h#x", "q?y", "sp ace"):
        c.append(Case("fmu boundary", f"a run from a folder named {where!r}",
                      ["run", "gait", "--stop-time", "0.05", "--no-figure", "-q"], "ok",
                      setup=lambda ws, w=where: os.makedirs(os.path.join(ws, w)),
                      env={"TMPDIR": ""}))
    return c


FMI_PROLOGUE = """import math, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
fmu = 'fmus/KneeLoad.fmu'
md = read_model_description(fmu)
s = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu), modelIdentifier=md.coSimulation.modelIdentifier,
              instanceName='battery')
def ready():
    s.instantiate(); s.setupExperiment(startTime=0.0); s.enterInitializationMode(); s.exitInitializationMode()
try:
    exec(sys.argv[1])
except Exception as exc:  # fmpy raises on an fmi2Error or fmi2Fatal status, and on a NULL instance
    print('pmexo: refused:', exc, file=sys.stderr)
    sys.exit(2)
"""
FMI_MISUSE = {
    "set an output": "ready(); s.setReal([2], [0.1])",
    "set an unknown value reference": "ready(); s.setReal([99999], [0.1])",
    "get an unknown value reference": "ready(); s.getReal([99999])",
    "set a fixed parameter after initialization": "ready(); s.setReal([10], [0.5])",
    "getInteger on a Real": "ready(); s.getInteger([2])",
    "getBoolean on a Real": "ready(); s.getBoolean([2])",
    "setString on a Real": "ready(); s.setString([0], ['x'])",
    "terminate twice": "ready(); s.terminate(); s.terminate()",
    "enterInitializationMode twice": "s.instantiate(); s.setupExperiment(startTime=0.0); "
                                     "s.enterInitializationMode(); s.enterInitializationMode()",
    "exitInitializationMode without enter": "s.instantiate(); s.setupExperiment(startTime=0.0); "
                                            "s.exitInitializationMode()",
    "setupExperiment stop before start": "s.instantiate(); s.setupExperiment(startTime=1.0, stopTime=0.5)",
    "setupExperiment NaN tolerance": "s.instantiate(); s.setupExperiment(tolerance=math.nan, startTime=0.0)",
    "getFMUstate (not claimed)": "ready(); s.getFMUState()",
    "doStep before initialization": "s.instantiate(); s.doStep(0.0, 0.001)",
    "doStep of a negative step": "ready(); s.doStep(0.0, -0.001)",
    "an input NaN, then a step": "ready(); s.setReal([0], [math.nan]); s.doStep(0.0, 0.001)",
    "an input inf, then a step": "ready(); s.setReal([0], [math.inf]); s.doStep(0.0, 0.001)",
    "a wrong GUID": "s.guid = '{00000000-0000-0000-0000-000000000000}'; s.instantiate()",
    "a torque of 1e300 stepped": "ready(); s.setReal([0], [1e300]); [s.doStep(i * 1e-3, 1e-3) for i in range(100)]",
}


def fmi_cases() -> list[Case]:
    """The FMU boundary from a plain fmpy host: each misuse answered with an error status at the call."""
    return [Case("fmi calls", name, ["python", FMI_PROLOGUE, code], "error") for name, code in FMI_MISUSE.items()] + [
        Case("fmi calls", "a correct sequence", ["python", FMI_PROLOGUE,
                                                 "ready(); s.setReal([0], [1.0]); s.doStep(0.0, 0.001); "
                                                 "print(s.getReal([2])); s.terminate(); s.freeInstance()"], "ok")]


# -- the last edges: failures that must reach the user as one message, with what was recorded kept
PROBE = {"fmu": None}
"""The probe FMU (tests/fmu_sources/pmexo_test_probe.py: faults on request), built once by main()."""


def _probe_ssp(parameters, stop=10.0):
    def setup(ws):
        from orchestration import ssp as ossp
        from orchestration.system import Component, Experiment, System

        system = System("probe", [Component("probe", PROBE["fmu"], 0.01, parameters=parameters)], [],
                        Experiment(0.0, stop, 0.01))
        ossp.export_ssp(system, os.path.join(ws, "x.ssp"))
    return setup


SIGNALLED = r"""
import json, os, signal, subprocess, sys, time
argv, sig = json.loads(sys.argv[1]), getattr(signal, sys.argv[2])
p = subprocess.Popen([sys.executable, "-m", "pmexo_fmu.interfaces.cli", *argv, "--out", "r", "--no-figure", "-q"],
                     stderr=subprocess.PIPE, text=True)
deadline = time.monotonic() + 40
while time.monotonic() < deadline and not os.path.exists("r/results.csv") and p.poll() is None:
    time.sleep(0.1)
time.sleep(1.5)
p.send_signal(sig)
try:
    err = p.communicate(timeout=30)[1]
except subprocess.TimeoutExpired:
    p.kill()
    print("HANG: no end 30 s after", sys.argv[2])
    sys.exit(3)
print(err, file=sys.stderr)
sys.exit(p.returncode or 0)
"""


def _signalled(argv, sig):
    return ["python", SIGNALLED, json.dumps(argv), sig]


def _summary_true(ws, proc):
    """A run stopped by a signal: its summary says so (never "running"), beside the rows it kept."""
    if "HANG" in (proc.stdout or ""):
        return "hang"
    try:
        with open(os.path.join(ws, "r", "summary.json")) as fh:
            summary = json.load(fh)
    except (OSError, ValueError):
        return "lying"
    if summary.get("status") != "interrupted" or not summary.get("rows_recorded"):
        return "lying"
    return None


def _fmu_with_member(member):
    def setup(ws):
        src = os.path.join(ws, "fmus", "KneeLoad.fmu")
        with zipfile.ZipFile(src) as zin, zipfile.ZipFile(os.path.join(ws, "k.fmu"), "w") as zout:
            for info in zin.infolist():
                zout.writestr(info, zin.read(info))
            zout.writestr(member, b"x")
    return setup


def _guid_edited(name):
    def setup(ws):  # the model description of another build: its GUID differs from the binary's
        with zipfile.ZipFile(os.path.join(ws, "fmus", f"{name}.fmu")) as zin, \
                zipfile.ZipFile(os.path.join(ws, "k.fmu"), "w") as zout:
            for info in zin.infolist():
                data = zin.read(info)
                if info.filename == "modelDescription.xml":
                    data = data.replace(b'guid="', b'guid="0', 1)
                zout.writestr(info, data)
    return setup




def reliability_cases() -> list[Case]:
    """Each failure of a run, a batch or an FMU call reaches the user as one message naming what
    failed and where; what was recorded is kept; a stop signal is never a lie or a hang."""
    hint = lambda v: _ssp_from(lambda t: t.replace('StepSizeHint value="', f'StepSizeHint value="{v}" x="', 1))
    run_ssp = ["run", "--ssp", "x.ssp", "--no-figure", "-q", "--out", "r"]
    long_gait = ["run", "gait", "--stop-time", "60"]
    c = [
        Case("reliability", "an SSP StepSizeHint of -0.01 s", run_ssp + ["--stop-time", "0.05"], "error",
             ("StepSizeHint",), hint("-0.01")),
        Case("reliability", "an SSP StepSizeHint of 0 s", run_ssp + ["--stop-time", "0.05"], "error",
             ("StepSizeHint",), hint("0")),
        Case("reliability", "an SSP output interval NaN", ["run", "--ssp", "x.ssp", "--output-interval", "nan", "-q"],
             "error", ("--output-interval",), _ssp_from()),
        Case("reliability", "gait_frequency_hz=2", ["run", "gait", "--set", "gait_frequency_hz=2"] + QUICK, "error",
             ("gait_frequency_hz",)),
        Case("reliability", "gait_frequency_hz=5", ["run", "gait", "--set", "gait_frequency_hz=5"] + QUICK, "error",
             ("gait_frequency_hz",)),
        _api("pm.run('gait', steps=float('nan'), stop_time=0.05)", ("steps=",), category="reliability"),
        _api("pm.run(None)", ("scenario",), category="reliability"),
        _api("pm.run('gait', set={b'lam': 8}, stop_time=0.05, engine='monolithic')", ("b'lam'",),
             category="reliability"),
        _api("import resource; resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))\n"
             "pm.run('gait', stop_time=2.0, out='r', figure=False)", ("File too large", ".fmu"),
             category="reliability"),
        Case("reliability", "an FMU member with an absolute path", ["validate", "k.fmu"], "error", ("outside",),
             _fmu_with_member("/tmp/pmexo-battery-evil.txt")),
        Case("reliability", "an FMU member above its folder", ["validate", "k.fmu"], "error", ("outside",),
             _fmu_with_member("../evil.txt")),
        *(Case("reliability", f"{name} with its GUID edited",
               ["python", API_PROLOGUE, "from orchestration.fmi import FmuInstance\nFmuInstance('k.fmu', 'knee')"],
               "error", ("guid",), _guid_edited(name)) for name in ("KneeLoad", "SlidingModeControllerC")),
        Case("reliability", "a Dask scheduler that cannot be routed",
             ["sweep", "gait", "--grid", "lam=6,8", "--stop-time", "0.05", "--scheduler", "tcp://10.255.255.1:8786",
              "-q", "--out", "s"], "error", ("10.255.255.1",)),
        Case("reliability", "an FMU whose model exits the interpreter", run_ssp + ["--stop-time", "1"], "error",
             ("probe", "fmi2DoStep", "SystemExit"), _probe_ssp({"exit_at": 0.05}, 1.0)),
        Case("reliability", "SIGUSR1 during a run", _signalled(long_gait, "SIGUSR1"), "error", ("SIGUSR1",),
             check=_summary_true),
        Case("reliability", "SIGTERM during a run", _signalled(long_gait, "SIGTERM"), "error", ("SIGTERM",),
             check=_summary_true),
        Case("reliability", "SIGTERM while an FMU call holds the run",
             _signalled(["run", "--ssp", "x.ssp"], "SIGTERM"), "error", ("probe: fmi2DoStep",),
             _probe_ssp({"hang_at": 0.05}), _summary_true),
    ]
    return c


def all_cases() -> list[Case]:
    return (parameter_cases() + extreme_cases() + cli_cases() + folder_cases() + ssp_cases() + api_cases()
            + physics_cases() + boundary_cases() + fmi_cases() + reliability_cases())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu-dir", default="fmus")
    ap.add_argument("--only", help="run only the categories starting with this")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", help="write every case's outcome here")
    args = ap.parse_args(argv)
    fmu_dir = os.path.abspath(args.fmu_dir)
    cases = [c for c in all_cases() if not args.only or c.category.startswith(args.only)]
    root = tempfile.mkdtemp(prefix="battery-")
    if any(c.category == "reliability" for c in cases):
        from pythonfmu.builder import FmuBuilder

        src = os.path.join(os.path.dirname(os.path.abspath(__file__)), "fmu_sources", "pmexo_test_probe.py")
        PROBE["fmu"] = str(FmuBuilder.build_FMU(src, dest=os.path.join(root, "probe")))
    for c in cases:  # the TMPDIR cases run under a folder of that name
        if "TMPDIR" in c.env:
            name = c.name.split("'")[1]
            c.env["TMPDIR"] = os.path.join(root, "tmp-" + name)
            os.makedirs(c.env["TMPDIR"], exist_ok=True)
    t0 = time.time()
    with ThreadPoolExecutor(args.jobs) as pool:
        results = list(pool.map(lambda c: _run_case(c, fmu_dir, root), cases))
    shutil.rmtree(root, ignore_errors=True)
    table: dict[str, dict[str, int]] = {}
    for case, cls, _ in results:
        table.setdefault(case.category, dict.fromkeys(CLASSES, 0))[cls] += 1
    total = dict.fromkeys(CLASSES, 0)
    print(f"{len(results)} cases in {time.time() - t0:.0f} s\n")
    print("| category | " + " | ".join(CLASSES) + " |\n" + "|---" * (len(CLASSES) + 1) + "|")
    for cat, row in table.items():
        print(f"| {cat} | " + " | ".join(str(row[k]) for k in CLASSES) + " |")
        for k in CLASSES:
            total[k] += row[k]
    print("| **all** | " + " | ".join(f"**{total[k]}**" for k in CLASSES) + " |\n")
    for case, cls, detail in results:
        if cls not in ("clean", "clear"):
            print(f"{cls:9s} [{case.category}] {case.name}: {detail}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump([{"category": c.category, "case": c.name, "class": cls, "detail": d} for c, cls, d in results],
                      fh, indent=1)
    return 0 if all(total[k] == 0 for k in CLASSES[2:]) else 1


if __name__ == "__main__":
    sys.exit(main())
