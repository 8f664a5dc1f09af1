"""The FMUs in a host that is not Python, with no environment set.

A small C master (``tests/c_host/cosim_host.c``) dlopens each FMU's linux64 library
and co-simulates from a plan file; it runs under ``env -i PATH=...``: no
``LD_PRELOAD``, ``PYTHONHOME`` or ``PYTHONPATH``. The FMU's own loader finds
libpython. The closed loop of ``gait`` matches the orchestrator's tick for tick.
"""

import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from orchestration.master import Execution
from pmexo_fmu.engines.cosim import StepSizes, run_cosim, scenario_system
from pmexo_fmu.build.fmu_build import PYTHON_RANGE, build_fmu, compile_loader, libpython
from pmexo_fmu.components import FMU_CLASSES
from pmexo_fmu.system.scenarios import build

from helpers import pythons_on_machine

CC = shutil.which("cc") or shutil.which("gcc")
HERE = Path(__file__).parent
CLEAN_ENV = {"PATH": "/usr/bin:/bin"}

pytestmark = pytest.mark.skipif(CC is None or not sys.platform.startswith("linux"),
                                reason="needs a C compiler on Linux")


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    exe = tmp_path_factory.mktemp("c_host") / "cosim_host"
    subprocess.run([CC, "-O1", "-o", str(exe), str(HERE / "c_host" / "cosim_host.c"), "-ldl"], check=True)
    return exe


def _unzip(fmu: Path, dest: Path) -> Path:
    out = dest / fmu.stem
    with zipfile.ZipFile(fmu) as z:
        z.extractall(out)
    return out


def _fmu_line(name: str, fmu: Path, dest: Path, decimation: int = 1) -> str:
    md = read_model_description(str(fmu))
    return f"fmu {name} {_unzip(fmu, dest)} {md.coSimulation.modelIdentifier} {md.guid} {decimation}"


def _value(v) -> str:
    if isinstance(v, bool):
        return "1" if v else "0"
    return repr(float(v)) if isinstance(v, float) else str(v)


def _plan(system, dest: Path, record: list[str], every: int) -> str:
    """The plan of the C master: the orchestrator's components, start values, and its
    Gauss-Seidel order of gets and sets (``ExchangeGraph.dependency_order``)."""
    ex = Execution(system)
    idx = {c.name: i for i, c in enumerate(system.components)}
    md = {c.name: {v.name: v for v in read_model_description(c.fmu).modelVariables} for c in system.components}
    lines = [_fmu_line(c.name, Path(c.fmu), dest, ex.decimation[c.name]) for c in system.components]
    for c in system.components:
        for name, value in c.parameters.items():
            v = md[c.name][name]
            lines.append(f"start {idx[c.name]} {v.type[0]} {v.valueReference} {_value(value)}")
    lines.append(f"slots {len(ex.index)}")
    drivers = {conn.dst: conn for conn in system.connections}
    for comp, kind, var in ex.graph.dependency_order():
        v = md[comp][var]
        head = f"op {kind} {idx[comp]} {v.type[0]} {v.valueReference}"
        if kind == "get":
            lines.append(f"{head} {ex.index[f'{comp}.{var}']}")
        elif (comp, var) in drivers:
            conn = drivers[(comp, var)]
            lines.append(f"{head} {ex.index[conn.source]} {conn.factor!r} {conn.offset!r}")
        else:
            start = system.component(comp).parameters.get(var, v.start)
            start = float(str(start).lower() in ("true", "1")) if v.type == "Boolean" else float(start or 0.0)
            lines.append(f"{head} -1 1.0 {start!r}")
    ticks = ex.n_ticks
    lines.append(f"run {ex.base_step!r} {ticks} {every} " + " ".join(str(ex.index[s]) for s in record))
    path = dest / "plan.txt"
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def test_the_closed_loop_runs_in_a_c_host_with_no_environment_and_matches_the_orchestrator(fmu_dir, host, tmp_path):
    setup = build("assist", {}, 1.0)  # the closed loop with the GaitAssessment module
    system = scenario_system(setup, str(fmu_dir), StepSizes())
    assert {Path(c.fmu).stem for c in system.components} == set(FMU_CLASSES)  # every FMU takes part
    plan = _plan(system, tmp_path, ["knee.theta", "controller.U_F"], every=10)
    r = subprocess.run([str(host), plan], capture_output=True, text=True, env=CLEAN_ENV, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    # every instance took the loader's direct step calls (pythonfmu's path gives the same numbers, slower)
    assert sorted(line for line in r.stderr.splitlines() if "direct step calls" in line) == \
        sorted(f"{c.name}: direct step calls 1" for c in system.components)
    c_rows = np.array([[float(x) for x in line.split()] for line in r.stdout.split("\n") if line])
    ref = run_cosim(setup, str(fmu_dir), build=False)
    assert c_rows.shape[0] == len(ref["time"]) == 101
    np.testing.assert_allclose(c_rows[:, 0], ref["time"], rtol=0, atol=1e-12)
    # the knee moved (the loop is closed and tracking), and the C master saw what the orchestrator saw
    assert np.ptp(ref["knee.theta"]) > np.radians(5)
    np.testing.assert_allclose(c_rows[:, 1], ref["knee.theta"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(c_rows[:, 2], ref["controller.U_F"], rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", sorted(FMU_CLASSES))
def test_every_fmu_loads_and_steps_in_a_c_host_with_no_environment(name, fmu_dir, host, tmp_path):
    fmu = Path(fmu_dir) / f"{name}.fmu"
    plan = tmp_path / "plan.txt"
    plan.write_text(_fmu_line(name, fmu, tmp_path) + "\nslots 1\nrun 0.001 20 20\n")
    r = subprocess.run([str(host), str(plan)], capture_output=True, text=True, env=CLEAN_ENV, timeout=120)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.split() == ["0", "0.02"]


def test_without_a_suitable_python_instantiate_fails_and_logs_what_it_tried(host, tmp_path):
    # A loader built for a Python that does not exist, and supporting only that one, so
    # that nothing it tries succeeds.
    loader = compile_loader(tmp_path / "loader.so", python_version="3.99", libpython_path="/nonexistent/libpython3.99.so.1.0",
                            python_range=((3, 99), (3, 99)))
    fmu = build_fmu("KneeLoad", tmp_path / "fmus", loader=loader)
    plan = tmp_path / "plan.txt"
    plan.write_text(_fmu_line("knee", fmu, tmp_path) + "\nslots 1\nrun 0.001 1 1\n")
    r = subprocess.run([str(host), str(plan)], capture_output=True, text=True, env=CLEAN_ENV, timeout=120)
    assert r.returncode == 3
    # logged through the host's logger, as an error of the instance, saying what was looked for
    assert "[knee 3 logStatusError] no Python 3.99 to 3.99 found" in r.stderr
    assert "/nonexistent/libpython3.99.so.1.0" in r.stderr and "libpython3.99.so.1.0:" in r.stderr
    assert "fmi2Instantiate returned NULL" in r.stderr


def test_pythonfmus_library_alone_needs_libpython_in_the_process(host, tmp_path):
    """What the loader fixes: without it, dlopen fails in a C host."""
    fmu = build_fmu("KneeLoad", tmp_path / "fmus", loader=None)
    plan = tmp_path / "plan.txt"
    plan.write_text(_fmu_line("knee", fmu, tmp_path) + "\nslots 1\nrun 0.001 1 1\n")
    r = subprocess.run([str(host), str(plan)], capture_output=True, text=True, env=CLEAN_ENV, timeout=120)
    assert r.returncode == 3 and "undefined symbol" in r.stderr


@pytest.mark.skipif(not libpython(), reason="this interpreter has no shared libpython")
def test_the_fmu_keeps_pythonfmus_library_and_the_windows_binary(fmu_dir):
    with zipfile.ZipFile(Path(fmu_dir) / "KneeLoad.fmu") as z:
        names = set(z.namelist())
        assert {"binaries/linux64/KneeLoad.so", "binaries/linux64/libpythonfmu-export.so",
                "binaries/win64/KneeLoad.dll"} <= names
        # the loader is small and is not pythonfmu's library
        assert z.getinfo("binaries/linux64/KneeLoad.so").file_size < 100_000
        assert z.read("binaries/linux64/KneeLoad.so") != z.read("binaries/linux64/libpythonfmu-export.so")


VALGRIND = shutil.which("valgrind")


def _exit_errors(fmu: Path, tmp_path: Path) -> int:
    """Use-after-free errors valgrind sees in pythonfmu's exit-time destructor when an
    FMU has run in a Python host (fmpy) and the process exits."""
    script = tmp_path / "run.py"
    script.write_text(f"from fmpy import simulate_fmu\nsimulate_fmu({str(fmu)!r}, stop_time=0.002, step_size=0.001)\n")
    env = dict(os.environ, PYTHONMALLOC="malloc")
    r = subprocess.run([VALGRIND, "-q", sys.executable, str(script)], capture_output=True, text=True, env=env,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    return sum(1 for line in r.stderr.splitlines() if "finalizePythonInterpreter" in line and " at " in line)


@pytest.mark.skipif(VALGRIND is None, reason="needs valgrind")
def test_the_loader_removes_pythonfmus_use_after_free_at_exit(fmu_dir, tmp_path):
    # pythonfmu's library alone frees its interpreter state twice at exit (seen now and
    # then as "free(): corrupted unsorted chunks" after a run); the loader ends it first.
    plain = build_fmu("KneeLoad", tmp_path / "plain", loader=None)
    assert _exit_errors(plain, tmp_path) >= 1
    assert _exit_errors(Path(fmu_dir) / "KneeLoad.fmu", tmp_path) == 0


def _libpython_of(exe: str) -> str | None:
    code = ("import os, sysconfig; v = sysconfig.get_config_var; "
            "print(os.path.join(v('LIBDIR') or '', v('INSTSONAME') or ''))")
    r = subprocess.run([exe, "-c", code], capture_output=True, text=True, timeout=60)
    path = r.stdout.strip()
    return path if r.returncode == 0 and ".so" in path and os.path.isfile(path) else None


def _findable_without_help(version: str) -> bool:
    """Whether the loader finds Python ``version`` under CLEAN_ENV on its own (its PATH, the
    dynamic linker's cache)."""
    cache = subprocess.run(["ldconfig", "-p"], capture_output=True, text=True).stdout if shutil.which("ldconfig") else ""
    on_path = any(os.path.exists(os.path.join(d, f"python{version}")) for d in CLEAN_ENV["PATH"].split(":"))
    return on_path or f"libpython{version}.so.1.0" in cache


def test_a_c_host_without_the_builders_python_takes_another_says_which_and_runs(fmu_dir, host, tmp_path):
    """A machine that lacks the Python the FMUs were built with: the loader is built for a
    supported version this machine's loader search cannot find, and another supported
    Python 3 (with its shared library) is put on PATH. The closed loop runs on that one and
    matches the orchestrator."""
    lowest, highest = PYTHON_RANGE
    versions = [f"3.{m}" for m in range(lowest[1], highest[1] + 1)]
    pythons = pythons_on_machine()
    usable = {v: pythons[v] for v in versions if v in pythons and _libpython_of(pythons[v])}
    missing = [v for v in versions if not _findable_without_help(v)]
    if not usable or not missing:
        pytest.skip(f"needs a supported Python 3 with a shared library ({sorted(usable)} found) and a supported "
                    f"version the loader cannot find here ({missing} absent)")
    built_for = missing[0]
    other = max((v for v in usable if v != built_for), key=lambda v: int(v.split(".")[1]), default=None)
    if other is None:
        pytest.skip(f"no supported Python 3 other than {built_for} with a shared library on this machine")
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    os.symlink(pythons[other], bin_dir / f"python{other}")
    env = {"PATH": f"{bin_dir}:{CLEAN_ENV['PATH']}"}
    loader = compile_loader(tmp_path / "loader.so", python_version=built_for,
                            libpython_path=f"/nonexistent/libpython{built_for}.so.1.0")

    setup = build("assist", {}, 1.0)
    system = scenario_system(setup, str(fmu_dir), StepSizes())
    plan = _plan(system, tmp_path, ["knee.theta", "controller.U_F"], every=10)
    for c in system.components:  # the unzipped FMUs the plan names get the loader built for the missing Python
        model = read_model_description(c.fmu).coSimulation.modelIdentifier
        shutil.copy(loader, tmp_path / Path(c.fmu).stem / "binaries" / "linux64" / f"{model}.so")
    r = subprocess.run([str(host), plan], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    took = re.findall(rf"logStatusWarning\] took Python (3\.\d+) \(([^)]+)\): Python {re.escape(built_for)}, which "
                      r"this FMU was built with, was not found", r.stderr)
    assert len(took) == 1, r.stderr[-3000:]  # said once, by the instance that loaded it
    version, library = took[0]
    assert version != built_for and version in versions and os.path.isfile(library)
    assert version == other or _findable_without_help(version)  # the newest it could find
    c_rows = np.array([[float(x) for x in line.split()] for line in r.stdout.split("\n") if line])
    ref = run_cosim(setup, str(fmu_dir), build=False)
    assert c_rows.shape[0] == len(ref["time"]) == 101
    np.testing.assert_allclose(c_rows[:, 1], ref["knee.theta"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(c_rows[:, 2], ref["controller.U_F"], rtol=0, atol=1e-6)


# -- the C controller (SlidingModeControllerC): no Python in it ---------------------------------

GAIT_STOP = 30.0
C_MODEL = "SlidingModeControllerC"


@pytest.fixture(scope="module")
def gait_loops(fmu_dir):
    """30 s of gait co-simulated by the orchestrator with the Python and with the C controller."""
    py = run_cosim(build("gait", {}, GAIT_STOP), str(fmu_dir), build=False)
    c = run_cosim(build("gait", {"controller": "c"}, GAIT_STOP), str(fmu_dir), build=False)
    return py, c


def _rms_deg(a, b) -> float:
    return float(np.sqrt(np.mean(np.degrees(a - b) ** 2)))


def test_the_closed_loop_with_the_c_controller_equals_the_python_controllers(fmu_dir, gait_loops):
    system = scenario_system(build("gait", {"controller": "c"}, 1.0), str(fmu_dir))
    assert Path(system.component("controller").fmu).name == f"{C_MODEL}.fmu"
    py, c = gait_loops
    assert len(py["time"]) == len(c["time"]) == round(GAIT_STOP / 0.01) + 1
    assert _rms_deg(c["knee.theta"], py["knee.theta"]) < 1e-6
    for name in py.columns[1:]:  # every recorded signal of the loop, not the angle alone
        np.testing.assert_allclose(c[name], py[name], rtol=1e-9, atol=1e-12 * max(1.0, np.max(np.abs(py[name]))),
                                   err_msg=name)
    # a loop that tracks: the knee follows the reference through the three set points
    assert np.ptp(py["knee.theta"]) > np.radians(40) and _rms_deg(py["knee.theta"], py["reference.theta_ref"]) < 3.0


def test_the_closed_loop_with_the_c_controller_runs_in_a_c_host_with_no_environment(fmu_dir, host, tmp_path,
                                                                                     gait_loops):
    setup = build("gait", {"controller": "c"}, GAIT_STOP)
    system = scenario_system(setup, str(fmu_dir), StepSizes())
    plan = _plan(system, tmp_path, ["knee.theta", "controller.U_F"], every=10)
    r = subprocess.run([str(host), plan], capture_output=True, text=True, env=CLEAN_ENV, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    # every pythonfmu instance took its loader's direct calls; the C controller has no loader, no Python
    assert sorted(line for line in r.stderr.splitlines() if "direct step calls" in line) == \
        sorted(f"{c.name}: direct step calls 1" for c in system.components if c.name != "controller")
    rows = np.array([[float(x) for x in line.split()] for line in r.stdout.split("\n") if line])
    py, c = gait_loops
    assert rows.shape[0] == len(c["time"])
    np.testing.assert_allclose(rows[:, 1], c["knee.theta"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(rows[:, 2], c["controller.U_F"], rtol=0, atol=1e-9)
    assert _rms_deg(rows[:, 1], py["knee.theta"]) < 1e-6


def _controller_alone_plan(fmu_dir, model, dest) -> Path:
    """The controller alone in the C host, its inputs held at a state off the reference."""
    md = read_model_description(str(Path(fmu_dir) / f"{model}.fmu"))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    inputs = {"theta": 0.1, "dtheta": 0.2, "P_F": 3.0e5, "P_E": 2.0e5, "theta_ref": 0.15, "dtheta_ref": 0.1,
              "ddtheta_ref": 0.5, "dddtheta_ref": 0.0, "P0_ref": 2.6e5, "dP0_ref": 0.0, "ddtheta": 1.0}
    lines = [_fmu_line("controller", Path(fmu_dir) / f"{model}.fmu", dest), "slots 2"]
    lines += [f"op set 0 R {vr[n]} -1 1.0 {v!r}" for n, v in inputs.items()]
    lines += [f"op get 0 R {vr['A_F']} 0", f"op get 0 R {vr['sigma1']} 1", "run 0.01 50 10 0 1"]
    plan = dest / "plan.txt"
    plan.write_text("\n".join(lines) + "\n")
    return plan


def test_the_c_controller_runs_in_a_c_host_that_loads_no_python(fmu_dir, host, tmp_path):
    """Alone in the C host, the C controller gives the Python controller's outputs, and the
    dynamic linker loads no libpython into the process (it does for the Python FMU)."""
    runs = {}
    for model in ("SlidingModeController", C_MODEL):
        dest = tmp_path / model
        dest.mkdir()
        plan = _controller_alone_plan(fmu_dir, model, dest)
        r = subprocess.run([str(host), str(plan)], capture_output=True, text=True,
                           env={**CLEAN_ENV, "LD_DEBUG": "libs"}, timeout=120)
        assert r.returncode == 0, r.stderr[-3000:]
        runs[model] = r
    loaded = {m: re.findall(r"calling init: (\S+)", r.stderr) for m, r in runs.items()}
    assert any("libpython" in lib for lib in loaded["SlidingModeController"])
    assert loaded[C_MODEL] and not any("libpython" in lib for lib in loaded[C_MODEL]), loaded[C_MODEL]
    rows = {m: np.array([[float(x) for x in line.split()] for line in r.stdout.split("\n") if line])
            for m, r in runs.items()}
    assert rows[C_MODEL].shape == (6, 3) and np.all(rows[C_MODEL][:, 1] != 0.0)
    np.testing.assert_array_equal(rows[C_MODEL], rows["SlidingModeController"])


@pytest.mark.skipif(VALGRIND is None, reason="needs valgrind")
def test_the_c_controller_has_no_memory_error_or_leak(fmu_dir, host, tmp_path):
    """The C controller alone in the C host under valgrind: no invalid access, every
    allocation freed (the host frees its instance)."""
    plan = _controller_alone_plan(fmu_dir, C_MODEL, tmp_path)
    r = subprocess.run([VALGRIND, "-q", "--error-exitcode=9", "--leak-check=full", "--errors-for-leak-kinds=definite,indirect,possible",
                        str(host), str(plan)], capture_output=True, text=True, env=CLEAN_ENV, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert len(r.stdout.split("\n")) > 5
