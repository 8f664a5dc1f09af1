"""Installable as users install it: a wheel built from the sources, installed in a fresh virtual
environment, runs a scenario and its FMUs run in a plain fmpy host, from a folder outside the
checkout (an editable install would hide a file the wheel leaves out)."""

import json
import os
import shutil
import site
import subprocess
import sys
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _sources(dest: Path) -> Path:
    """The files git tracks (what a clean checkout holds), copied to ``dest``."""
    try:
        files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: the wheel is built from the files git tracks")
    for name in files.splitlines():
        src = ROOT / name
        if src.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)
    return dest


@pytest.fixture(scope="module")
def wheel_env(tmp_path_factory):
    src = _sources(tmp_path_factory.mktemp("src"))
    dist = tmp_path_factory.mktemp("dist")
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(dist), str(src)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    (wheel,) = dist.glob("pmexo_fmu-*.whl")
    env_dir = tmp_path_factory.mktemp("venv")
    venv.create(env_dir, with_pip=False)
    py = env_dir / "bin" / "python"
    # the dependencies from this interpreter's site-packages (a path, not its .pth files: the
    # editable install of the checkout is not seen), the package only from the wheel
    purelib = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                             capture_output=True, text=True, check=True).stdout.strip()
    Path(purelib, "deps.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    r = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "-q", str(wheel)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    return wheel, env_dir


def test_the_wheel_holds_every_file_the_package_reads(wheel_env):
    import zipfile

    wheel, _ = wheel_env
    names = set(zipfile.ZipFile(wheel).namelist())
    c = "pmexo_fmu/components/sliding_mode_controller_c"
    for path in ("pmexo_fmu/components/gait_reference/knee_flexion_normative.csv", "pmexo_fmu/build/loader.c",
                 *(f"{c}/{f}" for f in os.listdir(ROOT / c))):
        assert path in names, path


def test_the_installed_wheel_runs_a_scenario_and_its_fmus_run_in_fmpy(wheel_env, tmp_path):
    _, env_dir = wheel_env
    py, pmexo = env_dir / "bin" / "python", env_dir / "bin" / "pmexo"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PMEXO_FMU_DIR")}
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache")  # outside a checkout the FMUs go to the user cache
    where = subprocess.run([str(py), "-c", "import pmexo_fmu; print(pmexo_fmu.__file__)"], cwd=tmp_path,
                           capture_output=True, text=True, env=env)
    assert where.returncode == 0, where.stderr
    assert str(env_dir) in where.stdout and str(ROOT) not in where.stdout  # the wheel's copy, not the checkout
    r = subprocess.run([str(pmexo), "run", "gait", "--stop-time", "2", "--out", "gait", "-q"], cwd=tmp_path,
                       capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads((tmp_path / "gait" / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["rms_error_deg"] < 2.0
    assert not (tmp_path / "fmus").exists()  # nothing made in the current folder unasked
    (fmus,) = (tmp_path / "cache" / "pmexo-fmu").glob("fmus-*")
    host = ("from fmpy import simulate_fmu\n"
            f"r = simulate_fmu({str(fmus / 'KneeLoad.fmu')!r}, stop_time=0.1, step_size=1e-3, "
            "start_values={'theta_start': 0.5})\n"
            "print(r['theta'][-1])\n")
    r = subprocess.run([str(py), "-c", host], cwd=tmp_path, capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert 0.0 < float(r.stdout.split()[-1]) < 1.0
