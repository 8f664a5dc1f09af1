"""One misuse matrix for the Python controller FMU and the C one, driven from a C host through
the raw FMI 2.0 functions (``tests/c_host/misuse_host.c``), each case in its own process: every
call out of the FMI state machine, every value out of range and every call on a freed instance
is answered with fmi2Error (or no instance) and a message, the same by both FMUs, and never a
crash; the C FMU's cases also clean under valgrind."""

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

CC = shutil.which("cc") or shutil.which("gcc")
VALGRIND = shutil.which("valgrind")
HERE = Path(__file__).parent
CLEAN_ENV = {"PATH": "/usr/bin:/bin"}
MODELS = ("SlidingModeController", "SlidingModeControllerC", "Delay2")
PORTS = {"Delay2": ("u1", "drop_late")}
"""The Real input and the Boolean parameter the host sets (the controllers': A_F, surface_integral)."""

pytestmark = pytest.mark.skipif(CC is None or not sys.platform.startswith("linux"),
                                reason="needs a C compiler on Linux")

ERROR = 3
CASES = {
    # case: (what the host prints for the calls, a phrase of the message that says why)
    "get before initialization": (["status 3"], "fmi2GetReal in instantiated mode"),
    "terminate after instantiate": (["status 3"], "fmi2Terminate in instantiated mode"),
    "terminate in initialization": (["status 0", "status 0", "status 3"], "fmi2Terminate in initialization mode"),
    "setBoolean 5": (["status 3"], "5 is neither fmi2True (1) nor fmi2False (0)"),
    "a step past the stop time": (["status 0"] * 3 + ["status 3"], "after the stop time 0.05 s that "
                                                                    "fmi2SetupExperiment gave"),
    "name NULL": (["instance NULL"], "no instance name (NULL)"),
    "name empty": (["instance NULL"], "an empty instance name"),
    "name blank": (["instance NULL"], "an empty instance name"),
    "functions NULL": (["instance NULL"], None),  # no logger to say it through: said on stderr
    "logger NULL": (["instance NULL"], None),
    "free twice": (["returned"], "fmi2FreeInstance on an instance that fmi2FreeInstance has freed"),
    "a step after free": (["status 3"], "fmi2DoStep on an instance that fmi2FreeInstance has freed"),
    "a correct sequence": (["status 0"] * 6, None),
}


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    exe = tmp_path_factory.mktemp("misuse_host") / "misuse_host"
    subprocess.run([CC, "-std=c99", "-Wall", "-Werror", "-O1", "-o", str(exe), str(HERE / "c_host" / "misuse_host.c"),
                    "-ldl"], check=True)
    return exe


@pytest.fixture(scope="module")
def unzipped(fmu_dir, tmp_path_factory):
    from pmexo_fmu.build.c_delay import ensure_delay_fmu

    out = {}
    for model in MODELS:
        fmu = Path(fmu_dir) / f"{model}.fmu" if model not in PORTS else \
            ensure_delay_fmu(2, tmp_path_factory.mktemp("delay"))
        dest = tmp_path_factory.mktemp(model)
        with zipfile.ZipFile(fmu) as z:
            z.extractall(dest)
        md = read_model_description(str(fmu))
        vrs = {v.name: v.valueReference for v in md.modelVariables}
        real, boolean = PORTS.get(model, ("A_F", "surface_integral"))
        out[model] = [str(dest / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"),
                      (dest / "resources").as_uri(), md.guid, str(vrs[real]), str(vrs[boolean])]
    return out


def _run(host, args, case, valgrind=False):
    cmd = [str(host), *args, case]
    if valgrind:
        cmd = [VALGRIND, "-q", "--error-exitcode=9", "--leak-check=no", *cmd]
    r = subprocess.run(cmd, capture_output=True, text=True, env=CLEAN_ENV, timeout=300)
    calls = [line for line in r.stdout.splitlines() if not line.startswith("log ")]
    logs = [line for line in r.stdout.splitlines() if line.startswith("log ")]
    return r, calls, logs


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("case", list(CASES))
def test_each_misuse_is_an_error_at_the_call_with_a_message(host, unzipped, model, case):
    r, calls, logs = _run(host, unzipped[model], case)
    want, phrase = CASES[case]
    assert r.returncode == 0, (r.returncode, r.stdout[-2000:], r.stderr[-2000:])  # never a crash
    assert calls == want, (calls, logs)
    if phrase is not None:
        assert any(f"log {ERROR}:" in line and phrase in line for line in logs), logs
    elif case != "a correct sequence":
        assert "fmi2Instantiate without" in r.stderr  # said where it can be: the process's stderr
    else:
        assert not any(line.startswith(f"log {ERROR}") for line in logs), logs


def test_the_c_fmus_answer_the_matrix_as_the_python_controller_does(host, unzipped):
    answers = {model: [_run(host, unzipped[model], case)[1] for case in CASES] for model in MODELS}
    assert answers["SlidingModeController"] == answers["SlidingModeControllerC"] == answers["Delay2"]


@pytest.mark.skipif(VALGRIND is None, reason="needs valgrind")
@pytest.mark.parametrize("case", ["free twice", "a step after free", "get before initialization", "setBoolean 5",
                                  "a correct sequence"])
@pytest.mark.parametrize("model", ["SlidingModeControllerC", "Delay2"])
def test_the_c_fmu_is_clean_under_valgrind(host, unzipped, case, model):
    """No read of freed memory, no invalid access: a second free and a call after free look the
    handle up before they touch it."""
    r, calls, _ = _run(host, unzipped[model], case, valgrind=True)
    assert r.returncode == 0, r.stderr[-3000:]
    assert calls == CASES[case][0]
