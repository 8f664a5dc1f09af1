"""The FMUs in a host that is not Python: a minimal C program loads KneeLoad.fmu's
shared library, with libpython preloaded, and gets fmpy's numbers."""

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile

import pytest
from fmpy import read_model_description, simulate_fmu

CC = shutil.which("cc") or shutil.which("gcc")


@pytest.mark.skipif(CC is None or not sys.platform.startswith("linux"), reason="needs a C compiler on Linux")
def test_a_c_host_runs_the_fmu(fmu_dir, tmp_path):
    exe = tmp_path / "fmu_host"
    subprocess.run([CC, "-O1", "-o", str(exe), os.path.join(os.path.dirname(__file__), "c_host", "fmu_host.c"),
                    "-ldl"], check=True)
    fmu = fmu_dir / "KneeLoad.fmu"
    unzipped = tmp_path / "KneeLoad"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(unzipped)
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    libpython = os.path.join(sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("INSTSONAME"))
    if not os.path.exists(libpython):
        pytest.skip("this interpreter has no shared libpython to preload")
    args = [str(exe), str(unzipped), "KneeLoad", md.guid, str(vr["theta_start"]), str(vr["theta"]), "100"]
    # A clean environment: no PYTHONPATH, the FMU carries its own model.
    env = {"PATH": "/usr/bin:/bin", "LD_PRELOAD": libpython, "PYTHONHOME": sys.base_prefix}
    r = subprocess.run(args, capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 0, r.stderr
    ref = simulate_fmu(str(fmu), stop_time=0.1, step_size=1e-3, start_values={"theta_start": 0.5}, output=["theta"])
    assert float(r.stdout) == pytest.approx(ref["theta"][-1], rel=1e-12)
    # without libpython the library cannot even be loaded, and says why
    r = subprocess.run(args, capture_output=True, text=True, env={"PATH": "/usr/bin:/bin"}, timeout=60)
    assert r.returncode != 0 and "undefined symbol" in r.stderr
