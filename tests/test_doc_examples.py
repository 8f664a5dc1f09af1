"""Every shell and Python example of README.md and docs/*.md runs, and does what it says.

Each ``pmexo`` command of a ```bash block must have an entry in ``COMMANDS``: the flags that
shorten it (a run of 0.3 s instead of 30; the entry says so) and a check of what its comment
says it prints or writes. A command too long to run even shortened, or a template (a host of
yours, a cluster address), is only parsed, with the reason (``PARSED_ONLY``). Each ```python
block runs with ``pm.run`` and ``pm.run_ssp`` shortened the same way, statement by statement; an expression whose
comment is a Python literal (``# "rad"``) must have that value, and ``PYTHON`` checks the rest.
The examples of one file run in order in one folder (``./fmus`` holds the session's FMUs), the
files in the order of ``FILES`` (README's quick start first, as a reader goes).
"""

from __future__ import annotations

import ast
import json
import os
import re
import shlex

import pytest

from pmexo_fmu.interfaces.cli import main, parser
from pmexo_fmu.errors import PmexoError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FILES = ["README.md", "docs/cli.md", "docs/api.md"] + sorted(
    f"docs/{n}" for n in os.listdir(os.path.join(ROOT, "docs")) if n.endswith(".md")
    and f"docs/{n}" not in ("docs/cli.md", "docs/api.md"))
NOT_PMEXO = ("pip", "pytest")  # installs and the test suite: not examples of the package
SHORT_RUN = ["--stop-time", "0.3", "--set", "settle_cycles=0"]


def _files(ws, *names):
    return all((ws / n).is_file() for n in names)


def _json(ws, path):
    return json.loads((ws / path).read_text())


# command as the doc writes it (without its comment) -> (flags that shorten it, check(stdout, ws))
COMMANDS = {
    "pmexo run gait": (SHORT_RUN, lambda out, ws: _json(ws, "results/gait/summary.json")["status"] == "ok"
                       and _files(ws, "results/gait/results.csv", "results/gait/columns.json",
                                  "results/gait/tracking.png")),
    "pmexo --version": ([], lambda out, ws: all(w in out for w in ("pmexo 0.", "fmpy", "pythonfmu", "Python 3."))),
    "pmexo scenarios": ([], lambda out, ws: all(f"{n}:" in out for n in ("gait", "compliance", "bandwidth", "assist"))
                        and "p0_kpa = 360.0" in out),
    "pmexo run compliance --set subject=S3 --set p0_kpa=180 --set human=obstruct": (
        SHORT_RUN, lambda out, ws: _json(ws, "results/compliance/summary.json")["parameters"]["subject"] == "S3"),
    "pmexo run gait --engine monolithic": (
        SHORT_RUN, lambda out, ws: _json(ws, "results/gait-monolithic/summary.json")["engine"] == "monolithic"),
    "pmexo compare results/gait results/gait-monolithic": (
        [], lambda out, ws: "gait-monolithic - gait (RMS / max difference):" in out
        and "sensors.ddtheta_meas" in out and _files(ws, "results/compare-gait.png")),  # every signal
    "pmexo reproduce --jobs 2": (["--only", "fig5-0.2", "--readings", "default", "--stop-time", "0.3"],
                                 lambda out, ws: _files(ws, "results/reproduce-fig5-0.2-0.3s-default/report.md",
                                                        "results/reproduce-fig5-0.2-0.3s-default/reproduce.json")),
    "pmexo run bandwidth --set gait_frequency_hz=0.6": (
        SHORT_RUN, lambda out, ws: _json(ws, "results/bandwidth/summary.json")["parameters"]["gait_frequency_hz"]
        == 0.6),
    "pmexo run gait --pneumatics-step 0.0005 --mechanics-step 0.002": (
        SHORT_RUN, lambda out, ws: _json(ws, "results/gait-pneumatics0.5ms-mechanics2ms/summary.json")
        ["step_sizes_s"]["mechanics"] == 0.002),
    "pmexo run gait --algorithm jacobi": (
        SHORT_RUN, lambda out, ws: _json(ws, "results/gait-jacobi/summary.json")["algorithm"] == "jacobi"),
    "pmexo run gait --set controller=c --out results/gait-c": (
        SHORT_RUN, lambda out, ws: _json(ws, "results/gait-c/summary.json")["parameters"]["controller"] == "c"),
    "pmexo export-ssp gait --out gait.ssp": ([], lambda out, ws: _files(ws, "gait.ssp")),
    "pmexo run --ssp gait.ssp": (["--stop-time", "0.3"], lambda out, ws: _json(
        ws, "results/gait-ssp/summary.json")["status"] == "ok"),
    "pmexo run --ssp gait.ssp --start-values knee.J 0.7 --output-interval 0.02 --output-variables knee.theta": (
        ["--stop-time", "0.3", "--out", "results/gait-ssp-J"], lambda out, ws: (ws / "results/gait-ssp-J/results.csv")
        .read_text().splitlines()[0] == "time,knee.theta"
        and len((ws / "results/gait-ssp-J/results.csv").read_text().splitlines()) == 1 + 16),
    "pmexo converge gait": (["--stop-time", "0.3", "--steps", "0.001,0.002"],
                            lambda out, ws: _files(ws, "results/converge-gait/converge.json")),
    "pmexo crosscheck gait": (["--stop-time", "0.3"],
                              lambda out, ws: _files(ws, "results/crosscheck-gait/crosscheck.json")),
    "pmexo sweep compliance --grid p0_kpa=180,270,360 --grid subject=S1,S5 --jobs 2 --keep-series": (
        SHORT_RUN, lambda out, ws: out.startswith("6 of 6 runs ok") and len(os.listdir(ws / "results/sweep-compliance"
                                                                                        / "runs")) == 6),
    "pmexo reproduce --only fig3,fig5": (["--only", "fig3", "--readings", "default", "--stop-time", "0.3"],
                                         lambda out, ws: out.startswith("1 run in")),
    "pmexo build": (["--out", "built", "KneeLoad"], lambda out, ws: _files(ws, "built/KneeLoad.fmu")),
    "pmexo validate": ([], lambda out, ws: "fmus/SlidingModeController.fmu: ok" in out),
    "pmexo reproduce --out results/reproduce": (["--only", "fig5-0.2", "--readings", "default", "--stop-time", "0.3"],
                                                lambda out, ws: _files(ws, "results/reproduce/report.md")),
    "pmexo reproduce --only fig3,fig5 --jobs 2": (["--only", "fig5-0.2", "--readings", "default", "--stop-time",
                                                   "0.3"], lambda out, ws: out.startswith("1 run in")),
    "pmexo sweep compliance --grid p0_kpa=180,270,360 --grid subject=S1,S5 --jobs 2": (
        SHORT_RUN, lambda out, ws: out.startswith("6 of 6 runs ok")),
    "pmexo run assist --set assessment=off": (
        SHORT_RUN, lambda out, ws: _json(ws, "results/assist/summary.json")["parameters"]["assessment"] == "off"),
}
PARSED_ONLY = {
    "pmexo study integral": "about 75 s of runs on two cores, and no flag shortens a study",
    "pmexo study assist": "about 65 s of runs on two cores, and no flag shortens a study",
    "pmexo study latency": "80 runs, about 80 s on two cores, and no flag shortens a study",
    "pmexo sweep bandwidth --grid gait_frequency_hz=0.2,0.4,0.7 --scheduler tcp://HOST:8786": "a cluster's address",
}
TEMPLATES = ("./your_host",)  # a block that shows how to start a host of yours

def _short_run(scenario, set=None, **kw):
    """pm.run for the doc examples: every run 0.3 s, measured from its start."""
    import pmexo_fmu.interfaces.api as api

    return api.run(scenario, {**(set or {}), "settle_cycles": 0}, **{**kw, "stop_time": 0.3})


def _short_run_ssp(path, **kw):
    import pmexo_fmu.interfaces.api as api

    return api.run_ssp(path, **{**kw, "stop_time": 0.3})


# python block (file, index) -> (replacements, check run in the block's namespace)
PYTHON = {
    ("README.md", 0): ([], "assert isinstance(_values[-1][0], float) and _values[-1][1].shape == r.time.shape"),
    ("README.md", 1): ([], "assert r['theta'][0] == 0.5"),
    ("docs/api.md", 0): ([], "from matplotlib.figure import Figure\n"
                             "assert isinstance(fig, Figure) and os.path.getsize('gait.png') > 10_000\n"
                             "assert sorted(os.listdir('results/gait-10s')) == ['columns.json', "
                             "'results.csv', 'summary.json', 'tracking.png']\n"
                             "assert isinstance(_values[-1], dict) and _values[-1]['gait']['parameters']"
                             "['p0_ramp_s']['unit'] == 's'\n"
                             "assert c.summary['parameters']['controller'] == 'c' and "
                             "abs(c['knee.theta'] - r['knee.theta']).max() < 1e-9"),
    ("docs/using-fmus.md", 0): ([], "assert r['theta'][0] == 0.5 and r.dtype.names == ('time', 'theta', 'dtheta')"),
    ("docs/using-fmus.md", 1): ([("int(10e9)", "int(0.3e9)")], "assert ex.status().current_time == int(0.3e9)"),
}
ALLOWED = {"to_pandas": "needs pandas"}  # a statement the doc says needs an optional package


def _blocks(path):
    text = open(os.path.join(ROOT, path)).read()
    return [(m.group(1), m.group(2)) for m in re.finditer(r"```(\w*)\n(.*?)```", text, re.S)]


def _shell_commands(body):
    for line in body.replace("\\\n", " ").splitlines():
        line = re.split(r"\s#\s", " " + line, maxsplit=1)[0].strip()
        for cmd in re.split(r"\s*(?:&&|;)\s*", line):
            if cmd:
                yield " ".join(cmd.split())


def _examples():
    out = []
    for path in FILES:
        n_py = 0
        for lang, body in _blocks(path):
            if lang == "bash":
                if any(t in body for t in TEMPLATES):
                    continue
                for cmd in _shell_commands(body):
                    if cmd.split()[0] not in NOT_PMEXO:
                        out.append(pytest.param(path, "bash", cmd, id=f"{path}:{cmd[:60]}"))
            elif lang == "python":
                out.append(pytest.param(path, "python", (n_py, body), id=f"{path}:python{n_py}"))
                n_py += 1
    return out


EXAMPLES = _examples()


@pytest.fixture(scope="module")
def workspace(tmp_path_factory, fmu_dir):
    ws = tmp_path_factory.mktemp("docs")
    os.symlink(fmu_dir, ws / "fmus")
    return ws


def test_every_example_has_a_check():
    cmds = {p.values[2] for p in EXAMPLES if p.values[1] == "bash"}
    missing = cmds - set(COMMANDS) - set(PARSED_ONLY)
    assert not missing, f"doc examples without an entry in COMMANDS or PARSED_ONLY: {sorted(missing)}"
    assert not (set(COMMANDS) | set(PARSED_ONLY)) - cmds, "entries for examples no doc has any more"
    pys = {(p.values[0], p.values[2][0]) for p in EXAMPLES if p.values[1] == "python"}
    assert pys == set(PYTHON)


def _tree(root):
    """The files under ``root`` (not the session's FMUs, which ``fmus`` links to)."""
    return {p.relative_to(root).as_posix() for p in root.rglob("*")
            if p.is_file() and p.relative_to(root).parts[0] != "fmus"}


WRITTEN: dict[str, list[str]] = {}
"""Every example's new files, by example (what the docs' examples write, all under results/ or named)."""


@pytest.mark.parametrize("path, lang, example", EXAMPLES)
def test_the_example_runs_and_does_what_it_says(path, lang, example, workspace, monkeypatch, capsys, tmp_path):
    monkeypatch.chdir(workspace)
    cache = tmp_path / "cache"
    monkeypatch.setenv("XDG_CACHE_HOME", str(cache))  # nothing may go to a user's cache unasked
    before = _tree(workspace)
    try:
        _run_example(path, lang, example, workspace, monkeypatch, capsys)
    finally:
        new = sorted(_tree(workspace) - before)
        WRITTEN[f"{path}: {example if lang == 'bash' else 'python block %d' % example[0]}"] = new
    # the command with the flags this test adds (an --out of its own), or the Python block
    text = f"{example} {' '.join(COMMANDS.get(example, ([], None))[0])}" if lang == "bash" else example[1]
    # only where the user asked: the results folder, a file or folder the example names (gait.ssp, --out built)
    words = text.split()
    stray = [f for f in new if not (f.startswith("results/") or f in text or os.path.basename(f) in text
                                    or f.split("/")[0] in words)]
    assert not stray, f"{path}: the example wrote outside the folders it names: {stray}"
    # the user cache: matplotlib's own font list at most, nothing of pmexo's (./fmus holds the FMUs here)
    cached = sorted(p.name for p in cache.iterdir()) if cache.exists() else []
    assert set(cached) <= {"matplotlib"}, f"{path}: the example wrote into the user cache: {cached}"


def _run_example(path, lang, example, workspace, monkeypatch, capsys):
    if lang == "bash":
        argv = shlex.split(example)[1:]
        if example in PARSED_ONLY:
            parser().parse_args(argv)  # the options exist; not run: see PARSED_ONLY
            pytest.skip(f"parsed only: {PARSED_ONLY[example]}")
        flags, check = COMMANDS[example]
        try:
            code = main(argv + flags)
        except SystemExit as exc:  # --version
            code = exc.code
        out, err = capsys.readouterr()
        assert code == 0, f"{example} {' '.join(flags)}: exit {code}\n{err}"
        assert check(out, workspace), f"{example} {' '.join(flags)} did not do what the doc says:\n{out}"
        return
    index, body = example
    replacements, check = PYTHON[(path, index)]
    for a, b in replacements:
        assert a in body, f"{path} python block {index} no longer has {a!r}"
        body = body.replace(a, b)
    import pmexo_fmu

    monkeypatch.setattr(pmexo_fmu, "run", _short_run)  # restored after the test
    monkeypatch.setattr(pmexo_fmu, "run_ssp", _short_run_ssp)
    ns: dict = {"os": os, "_values": []}
    lines = body.splitlines()
    for stmt in ast.parse(body).body:
        src = "\n".join(lines[stmt.lineno - 1:stmt.end_lineno])
        comment = lines[stmt.end_lineno - 1].partition("#")[2].strip()
        try:
            if isinstance(stmt, ast.Expr):
                value = eval(compile(ast.Expression(stmt.value), path, "eval"), ns)
                ns["_values"].append(value)
                try:
                    expected = ast.literal_eval(comment)
                except (ValueError, SyntaxError):
                    continue
                assert value == expected, f"{src}: {value!r}, the doc says {expected!r}"
            else:
                exec(compile(ast.Module([stmt], []), path, "exec"), ns)
        except PmexoError as exc:
            if not any(k in src and v in str(exc) for k, v in ALLOWED.items()):
                raise
    exec(check, ns)
