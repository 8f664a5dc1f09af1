"""The C controller's portability, shown: its sources compile warning-free as C99
(``-std=c99 -pedantic -Wall -Wextra -Werror``) with gcc and with clang, and the clang
binary gives the gcc binary's outputs; they cross-compile for win64 with mingw-w64 (built,
not run); the FMU validates clean; with no compiler the build warns and ships the sources."""

import shutil
import struct
import subprocess
import sys
import warnings
import zipfile
from pathlib import Path

import pytest

from pmexo_fmu.build import c_controller, fmu_build
from pmexo_fmu.build.fmu_build import BuildWarning
from pmexo_fmu.build.fmu_set import build_fmus
from pmexo_fmu.build.validate import python_support, validate

from helpers import rewritten_archive
from test_c_controller import C, PY, OBSTRUCT, assert_equal_at_every_sample, drive, recorded_inputs

LINUX = sys.platform.startswith("linux")


def _sources(tmp_path: Path) -> Path:
    return c_controller.write_sources(tmp_path / "sources", c_controller.guid(c_controller.c_digest()))


def _with_binary(fmu: Path, library: Path, dest: Path) -> Path:
    """A copy of the C FMU with another linux64 binary."""
    out = dest / f"{C}.fmu"
    out.parent.mkdir(parents=True, exist_ok=True)
    return rewritten_archive(fmu, out, f"binaries/linux64/{C}.so", lambda _: library.read_bytes())


@pytest.mark.parametrize("compiler", ["gcc", "clang"])
def test_the_sources_compile_warning_free_and_give_the_same_outputs(compiler, fmu_dir, tmp_path, c_binary):
    cc = shutil.which(compiler)
    if cc is None or not LINUX:
        pytest.skip(f"needs {compiler} on Linux (.ci/run installs it)")
    src = _sources(tmp_path)
    for level in ("-O0", "-O2", "-O3"):  # -Werror: any warning fails the compilation
        lib = c_controller.compile_library(src, tmp_path / f"lib{level}.so", cc, extra=(level,))
    fmu = _with_binary(fmu_dir / f"{C}.fmu", lib, tmp_path / compiler)
    u, _ = recorded_inputs("compliance", OBSTRUCT, 3.0)
    start = {"saturation": "pressure"}
    assert_equal_at_every_sample(drive(fmu.parent, C, u, 3.0, start), drive(fmu_dir, PY, u, 3.0, start))


def test_a_warning_fails_the_compilation(tmp_path):
    """The flags are in force: a source with an unused variable does not compile."""
    cc = shutil.which("gcc") or shutil.which("clang")
    if cc is None or not LINUX:
        pytest.skip("needs gcc or clang on Linux")
    src = _sources(tmp_path)
    law = src / "smc_law.c"
    law.write_text(law.read_text().replace("static double sat(double s) {", "static double sat(double s) {\n    int unused;"))
    with pytest.raises(c_controller.CompileError, match="unused"):
        c_controller.compile_library(src, tmp_path / "lib.so", cc)


def _pe_machine(dll: bytes) -> int:
    assert dll[:2] == b"MZ"
    pe = struct.unpack_from("<I", dll, 0x3C)[0]
    assert dll[pe:pe + 4] == b"PE\0\0"
    return struct.unpack_from("<H", dll, pe + 4)[0]


def test_the_sources_cross_compile_for_win64(tmp_path):
    """Built with mingw-w64, not run (no Windows here): a PE32+ x86-64 DLL exporting the FMI
    functions, importing only the C runtime and the kernel."""
    cc = shutil.which(c_controller.MINGW)
    if cc is None:
        pytest.skip(f"needs {c_controller.MINGW} (gcc-mingw-w64-x86-64; .ci/run installs it)")
    dll = c_controller.compile_library(_sources(tmp_path), tmp_path / f"{C}.dll", cc, "win64")
    data = dll.read_bytes()
    assert _pe_machine(data) == 0x8664  # IMAGE_FILE_MACHINE_AMD64
    objdump = shutil.which("x86_64-w64-mingw32-objdump")
    if objdump:
        text = subprocess.run([objdump, "-p", str(dll)], capture_output=True, text=True, check=True).stdout
        for fn in ("fmi2Instantiate", "fmi2DoStep", "fmi2SetReal", "fmi2GetReal", "fmi2FreeInstance"):
            assert fn in text
        dlls = {line.split(":", 1)[1].strip().lower() for line in text.splitlines() if "DLL Name:" in line}
        assert dlls and all(d in ("kernel32.dll", "msvcrt.dll") or d.startswith("api-ms-win-crt") for d in dlls), dlls


def test_the_built_fmu_carries_the_win64_binary_where_mingw_is_installed(fmu_dir):
    with zipfile.ZipFile(fmu_dir / f"{C}.fmu") as z:
        names = set(z.namelist())
        if shutil.which(c_controller.MINGW) is None:
            assert f"binaries/win64/{C}.dll" not in names
            pytest.skip(f"no {c_controller.MINGW}: the FMU has no win64 binary")
        assert _pe_machine(z.read(f"binaries/win64/{C}.dll")) == 0x8664


def test_the_c_fmu_validates_clean(fmu_dir):
    path = str(fmu_dir / f"{C}.fmu")
    assert validate(path) == []
    r = subprocess.run([sys.executable, "-m", "fmpy", "validate", path], capture_output=True, text=True)
    assert r.returncode == 0 and "No problems found" in r.stdout, r.stdout + r.stderr
    platforms = ["linux64"] if LINUX else []
    if shutil.which(c_controller.MINGW):
        platforms.append("win64")
    assert python_support(path) == f"C sources, no Python; binaries: {', '.join(platforms)}"


def test_without_a_compiler_the_build_warns_and_ships_the_sources(tmp_path, monkeypatch):
    monkeypatch.setattr(fmu_build, "c_compiler", lambda: None)
    monkeypatch.setattr(c_controller, "MINGW", "no-such-mingw-gcc")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        (fmu,) = build_fmus(tmp_path, [C])
    said = [str(w.message) for w in caught if issubclass(w.category, BuildWarning)]
    assert said == [f"{C}: no C compiler found (set CC, or install cc, gcc or clang): the FMU carries its sources "
                    "alone, with no linux64 binary"]
    with zipfile.ZipFile(fmu) as z:
        names = set(z.namelist())
    assert not any(n.startswith("binaries/") for n in names)
    assert {f"sources/{f}" for f in c_controller.SOURCE_FILES} <= names
    assert validate(str(fmu)) == []
    assert python_support(str(fmu)) == "C sources, no Python; no binary: compile its sources/"


def test_pmexo_build_says_which_compiler_built_the_binary(tmp_path, capsys):
    from pmexo_fmu.interfaces.cli import main

    if fmu_build.c_compiler() is None or not LINUX:
        pytest.skip("needs a C compiler on Linux")
    assert main(["build", "--out", str(tmp_path), C]) == 0
    out = capsys.readouterr().out
    assert f"{C}: linux64 binary compiled with {fmu_build.c_compiler()}" in out
    assert f"built {tmp_path / (C + '.fmu')}" in out


def _cmake() -> str | None:
    cmake = shutil.which("cmake")
    if cmake is None:
        return None
    try:
        ok = subprocess.run([cmake, "--version"], capture_output=True, timeout=60).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        ok = False
    return cmake if ok else None


def test_a_tool_that_compiles_source_fmus_builds_it_from_its_sources(fmu_dir, tmp_path, c_binary):
    """fmpy's source-FMU build (CMake, with the FMI standard's own headers) compiles the FMU
    from its sources/ and model description alone; the binary it makes is the Python FMU's equal."""
    if _cmake() is None:
        pytest.skip("needs cmake (fmpy builds source FMUs with it)")
    from fmpy.build import build_platform_binary

    unzipped = tmp_path / "fmu"
    with zipfile.ZipFile(fmu_dir / f"{C}.fmu") as z:
        z.extractall(unzipped)
    shutil.rmtree(unzipped / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(str(unzipped.resolve()), build_dir=str((tmp_path / "build").resolve()))
    lib = unzipped / "binaries" / "linux64" / f"{C}.so"
    assert lib.is_file()
    fmu = _with_binary(fmu_dir / f"{C}.fmu", lib, tmp_path / "fmpy-built")
    u, _ = recorded_inputs("compliance", {**OBSTRUCT, "surface": "integral"}, 3.0)
    start = {"surface_integral": True}
    assert_equal_at_every_sample(drive(fmu.parent, C, u, 3.0, start), drive(fmu_dir, PY, u, 3.0, start))
