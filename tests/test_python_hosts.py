"""The FMUs in Python hosts: each runs the code it carries, on any supported Python 3.

Every pythonfmu FMU of a process shares one interpreter and one ``sys.modules``. Here a
host is a virtual environment with only fmpy installed (made once per Python version, see
:func:`fmpy_host`) running ``tests/python_host_run.py``: the nine FMUs one after the other
through ``simulate_fmu`` (which removes each FMU's folder after its run) in two orders, all
nine at once, two builds that differ in one constant side by side, and a host with another
``pmexo_fmu`` on its ``sys.path``. Each FMU must give what it gives alone in a fresh host.
"""

import fcntl
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from pmexo_fmu.build.fmu_build import PACKAGE_DIR, PYTHON_RANGE, build_fmu, python_range_text
from pmexo_fmu.components import FMU_CLASSES

from helpers import python_version_of, pythons_on_machine

HERE = Path(__file__).parent
RUNNER = HERE / "python_host_run.py"
STOP, STEP = 0.05, 1e-3
NAMES = sorted(FMU_CLASSES)
BUILDER = f"{sys.version_info.major}.{sys.version_info.minor}"


PYTHONS = pythons_on_machine()


def _key(v: str) -> tuple[int, int]:
    return tuple(int(x) for x in v.split("."))


SUPPORTED = sorted((v for v in PYTHONS if PYTHON_RANGE[0] <= _key(v) <= PYTHON_RANGE[1]), key=_key)
OTHERS = [v for v in SUPPORTED if v != BUILDER]
BELOW = sorted((v for v in PYTHONS if _key(v) < PYTHON_RANGE[0]), key=_key)


def fmpy_host(version: str) -> str:
    """The interpreter of a virtual environment of Python ``version`` with only fmpy installed
    (made on first use, under ``$PMEXO_TEST_HOSTS`` or ``~/.cache/pmexo-fmu-hosts``), or a
    skip that says why there is none."""
    if version not in PYTHONS:
        pytest.skip(f"no Python {version} on this machine")
    root = Path(os.environ.get("PMEXO_TEST_HOSTS") or
                Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "pmexo-fmu-hosts")
    root.mkdir(parents=True, exist_ok=True)
    env_dir = root / f"fmpy-py{version}"
    python = env_dir / "bin" / "python"
    failed = root / f"fmpy-py{version}.failed"
    with open(root / f".lock-py{version}", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # one maker at a time, across test processes
        if python.exists() and subprocess.run([str(python), "-c", "import fmpy"], capture_output=True).returncode == 0:
            return str(python)
        if failed.exists():  # tried before: remove this file to try again
            pytest.skip(failed.read_text())
        shutil.rmtree(env_dir, ignore_errors=True)
        steps = [[PYTHONS[version], "-m", "venv", str(env_dir)], [str(python), "-m", "pip", "install", "-q", "fmpy"]]
        for cmd in steps:
            try:
                r = subprocess.run(cmd, capture_output=True, text=True, timeout=1200)
            except (OSError, subprocess.TimeoutExpired) as exc:
                pytest.skip(f"could not make a Python {version} host with fmpy ({' '.join(cmd[:3])}): {exc}")
            if r.returncode != 0:
                shutil.rmtree(env_dir, ignore_errors=True)
                why = (f"could not make a Python {version} host with fmpy ({' '.join(cmd[:3])} failed: "
                       f"{(r.stderr or r.stdout).strip().splitlines()[-1][-300:]}); remove {failed} to try again")
                failed.write_text(why)
                pytest.skip(why)
    return str(python)


def run_host(python: str, mode: str, fmus, pre: str = "", expect_ok: bool = True, logging: bool = False) -> dict:
    job = {"mode": mode, "fmus": [str(f) for f in fmus], "stop": STOP, "step": STEP, "pre": pre, "logging": logging}
    r = subprocess.run([python, str(RUNNER), json.dumps(job)], capture_output=True, text=True, timeout=600,
                       cwd="/", env={k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")})
    lines = [line for line in r.stdout.splitlines() if line.startswith("RESULT ")]
    assert r.returncode == 0 and lines, r.stdout[-3000:] + r.stderr[-3000:]
    out = json.loads(lines[-1][len("RESULT "):])
    out["log"] = r.stdout + r.stderr
    if expect_ok:
        errors = [f"{f}: {res['error']}" for f, res in zip(fmus, out["results"]) if "error" in res]
        assert not errors, "\n".join(errors) + "\n" + out["log"][-3000:]
        assert pre or out["host_pmexo_fmu"] is None is out["host_pythonfmu"]  # the FMUs left no names behind
        assert not out["host_path_has_fmu_folders"]  # nor their folders on sys.path
    return out


def alone(python: str, mode: str, fmus) -> list:
    """Each FMU's results in a fresh host of its own."""
    return [run_host(python, mode, [f])["results"][0]["rows"] for f in fmus]


def _rows(out) -> list:
    return [res["rows"] for res in out["results"]]


def _moved(rows_by_fmu) -> int:
    """How many FMUs have an output that is not 0 at the end of the run."""
    return sum(1 for rows in rows_by_fmu if any(x != 0.0 for x in rows[-1][1:]))


def _check_sequences(python: str, fmus: list[Path]) -> None:
    ref = alone(python, "simulate", fmus)
    assert _moved(ref) >= 7  # the runs compute something
    for order in (list(range(len(fmus))), [4, 8, 0, 6, 2, 7, 1, 5, 3]):
        got = _rows(run_host(python, "simulate", [fmus[i] for i in order]))
        for i, rows in zip(order, got):
            assert rows == ref[i], f"{fmus[i].name} after the others differs from {fmus[i].name} alone"


@pytest.fixture(scope="module")
def fmus(fmu_dir) -> list[Path]:
    return [Path(fmu_dir) / f"{n}.fmu" for n in NAMES]


def test_the_nine_fmus_one_after_the_other_in_a_host_with_only_fmpy(fmus):
    _check_sequences(fmpy_host(BUILDER), fmus)


def test_the_nine_fmus_at_once_in_a_host_with_only_fmpy(fmus):
    python = fmpy_host(BUILDER)
    ref = alone(python, "together", fmus)
    assert _moved(ref) >= 7
    assert _rows(run_host(python, "together", fmus)) == ref


@pytest.mark.parametrize("version", OTHERS or [pytest.param("none", marks=pytest.mark.skip(
    reason=f"no Python 3 other than {BUILDER} in {python_range_text()} on this machine"))])
def test_the_fmus_one_after_the_other_under_another_python(version, fmus):
    _check_sequences(fmpy_host(version), fmus)


@pytest.mark.parametrize("version", BELOW[-1:] or [pytest.param("none", marks=pytest.mark.skip(
    reason=f"no Python 3 older than {python_range_text()} on this machine"))])
def test_a_python_below_the_range_is_refused_with_a_message(version, fmus, tmp_path):
    python = fmpy_host(version)
    plain = build_fmu("KneeLoad", tmp_path, loader=None)  # pythonfmu's library alone: the entry module refuses
    out = run_host(python, "simulate", [fmus[NAMES.index("KneeLoad")], plain], expect_ok=False, logging=True)
    assert all("error" in res for res in out["results"])
    lowest, highest = (".".join(map(str, v)) for v in PYTHON_RANGE)
    # the loader's message, and the entry module's under pythonfmu's library alone
    assert re.search(rf"this process runs Python {re.escape(version)}\.\d+; this FMU runs on Python {lowest} to "
                     rf"{highest}", out["log"]), out["log"]
    assert re.search(rf"the KneeLoad FMU \(pmexo-fmu [^)]*\) runs on Python {lowest} to {highest}; this process runs "
                     rf"Python {re.escape(version)}\.\d+", out["log"]), out["log"]


@pytest.fixture(scope="module")
def other_build(tmp_path_factory) -> SimpleNamespace:
    """KneeLoad built from a copy of the package that differs in one constant (the leg's
    gravity torque G):
    ``src`` (the folder holding that copy) and ``knee`` (its FMU)."""
    src = tmp_path_factory.mktemp("other_src")
    shutil.copytree(PACKAGE_DIR, src / "pmexo_fmu", ignore=shutil.ignore_patterns("__pycache__"))
    load = src / "pmexo_fmu" / "components" / "knee_load" / "model.py"
    text = load.read_text()
    assert text.count("    G: float = 20.0\n") == 1
    load.write_text(text.replace("    G: float = 20.0\n", "    G: float = 12.0\n"))
    out = tmp_path_factory.mktemp("other_build")
    code = ("import sys; sys.meta_path[:] = [f for f in sys.meta_path if 'editable' not in repr(f).lower()]; "
            f"sys.path.insert(0, {str(src)!r}); import pmexo_fmu; from pmexo_fmu.build.fmu_build import build_fmu; "
            f"assert pmexo_fmu.__file__.startswith({str(src)!r}), pmexo_fmu.__file__; "
            f"build_fmu('KneeLoad', {str(out)!r})")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    return SimpleNamespace(src=src, knee=out / "KneeLoad.fmu")


def test_two_builds_that_differ_in_one_constant_run_side_by_side(fmus, other_build):
    python = fmpy_host(BUILDER)
    mine = fmus[NAMES.index("KneeLoad")]
    other = other_build.knee
    ref = alone(python, "together", [mine, other])
    assert ref[0][-1][1] != ref[1][-1][1]  # the constant shows: another angle at the end
    for pair in ([mine, other], [other, mine]):
        got = _rows(run_host(python, "together", pair))
        assert got == (ref if pair[0] == mine else ref[::-1])
    got = _rows(run_host(python, "simulate", [mine, other, mine]))
    sim = alone(python, "simulate", [mine, other])
    assert got == [sim[0], sim[1], sim[0]] and sim[0] != sim[1]


def test_a_host_with_another_pmexo_fmu_on_its_path(fmus, other_build):
    python = fmpy_host(BUILDER)
    knee = fmus[NAMES.index("KneeLoad")]
    ref = alone(python, "simulate", [knee])
    pre = (f"import sys; sys.path.insert(0, {str(other_build.src)!r}); import pmexo_fmu.components.knee_load.model as m; "
           "assert m.LoadParams().G == 12.0")
    out = run_host(python, "simulate", [knee], pre=pre)
    assert out["host_pmexo_fmu"].startswith(str(other_build.src))  # the host's own stays the host's
    assert _rows(out) == ref


def test_a_host_with_another_pythonfmu(fmus, tmp_path):
    """A host whose ``pythonfmu`` is not the one the FMU carries (here a stand-in that fails
    on use): the FMU runs on its own copy, and the host keeps its own."""
    python = fmpy_host(BUILDER)
    knee = fmus[NAMES.index("KneeLoad")]
    ref = alone(python, "simulate", [knee])
    fake = tmp_path / "site" / "pythonfmu"
    fake.mkdir(parents=True)
    (fake / "__init__.py").write_text('__version__ = "0.0.1"\n\n\ndef __getattr__(name):\n'
                                      '    raise AttributeError("the host\'s pythonfmu has no " + name)\n')
    pre = (f"import sys; sys.path.insert(0, {str(fake.parent)!r}); import pythonfmu; "
           "assert pythonfmu.__version__ == '0.0.1'")
    out = run_host(python, "simulate", [knee], pre=pre)
    assert out["host_pythonfmu"] == str(fake / "__init__.py")
    assert _rows(out) == ref
