"""The build cache's digest covers everything that goes into an FMU.

``ensure_fmus`` and the API's cache folder (``fmus-<digest>``) reuse FMUs whose recorded
digest equals :func:`~pmexo_fmu.build.fmu_build.source_digest`: a change in any input of the
build (its code and unit table, the loader, the model, pythonfmu, the Python version)
must give another digest, and so a rebuild.
"""

import shutil
import subprocess
import sys

import pytest

from pmexo_fmu.build import fmu_build, fmu_set
from pmexo_fmu.build.fmu_build import PACKAGE_DIR, PYTHONFMU_DIR, built_digest, source_digest
from pmexo_fmu.build.fmu_set import ensure_fmus

_IGNORE = shutil.ignore_patterns("__pycache__", "*.pyc")


def _edit(path, old: str, new: str) -> None:
    text = path.read_text()
    assert text.count(old) == 1, f"{old!r} is not once in {path}"
    path.write_text(text.replace(old, new))


@pytest.fixture
def package_copy(tmp_path):
    dest = tmp_path / "pmexo_fmu"
    shutil.copytree(PACKAGE_DIR, dest, ignore=_IGNORE)
    assert source_digest(dest) == source_digest()  # the copy is the same input
    return dest


EDITS = {
    "a unit factor of the build": ("units.py", '"bar": Unit({"kg": 1, "m": -1, "s": -2}, 1.0e5, {})',
                                   '"bar": Unit({"kg": 1, "m": -1, "s": -2}, 1.0e4, {})'),
    "the entry script": ("build/fmu_build.py", "globals()[\"@NAME@\"] = @NAME@", "globals()[\"@NAME@\"] = (@NAME@)"),
    "the loader": ("build/loader.c", "#define REAL_LIBRARY", "/* edited */\n#define REAL_LIBRARY"),
    "the model": ("components/knee_load/model.py", "\n", "\n# edited\n"),
    "the gait data": ("components/gait_reference/knee_flexion_normative.csv", "\n", "\n\n"),
}


@pytest.mark.parametrize("what", sorted(EDITS))
def test_the_digest_changes_with_each_part_of_the_build(what, package_copy):
    path, old, new = EDITS[what]
    target = package_copy / path
    text = target.read_text()
    assert old in text, f"{old!r} is not in {path}"
    target.write_text(text.replace(old, new, 1))
    assert source_digest(package_copy) != source_digest()


@pytest.mark.parametrize("path", ["components/knee_load/KneeLoad.md", "components/knee_load/KneeLoad_ref.csv",
                                  "components/sliding_mode_controller_c/smc_law.c"])
def test_a_page_or_the_c_fmus_source_leaves_the_python_fmus_digest(path, package_copy):
    # what the Python FMUs do not carry: an FMU's page and reference result, the C controller's sources
    target = package_copy / path
    target.write_text(target.read_text() + "\n")
    assert source_digest(package_copy) == source_digest()


def test_the_digest_changes_with_pythonfmu_and_the_python_version(tmp_path):
    copy = tmp_path / "pythonfmu"
    shutil.copytree(PYTHONFMU_DIR, copy, ignore=_IGNORE)
    assert source_digest(pythonfmu_dir=copy) == source_digest()
    _edit(copy / "_version.py", fmu_build.pythonfmu_version(), "0.7.1")
    assert source_digest(pythonfmu_dir=copy) != source_digest()
    assert source_digest(python="3.12") != source_digest(python="3.11")


def test_ensure_fmus_rebuilds_what_a_change_of_the_build_code_made_stale(package_copy, tmp_path, monkeypatch):
    out = tmp_path / "fmus"
    fmu = ensure_fmus(out, ["HumanTorque"])[0]
    first = fmu.read_bytes()
    assert ensure_fmus(out, ["HumanTorque"])[0].read_bytes() == first  # current: reused
    # the build code changes (a unit factor), nothing of the model does
    path, old, new = EDITS["a unit factor of the build"]
    _edit(package_copy / path, old, new)
    changed = source_digest(package_copy)
    monkeypatch.setattr(fmu_set, "source_digest", lambda: changed)
    ensure_fmus(out, ["HumanTorque"])
    assert built_digest(fmu) == changed and fmu.read_bytes() != first  # rebuilt


def test_a_process_with_an_fmus_copy_of_pythonfmu_first_on_its_path_digests_and_refuses_to_build(tmp_path):
    """A process that has run a plain pythonfmu FMU has its resources folder first on sys.path,
    with pythonfmu's Python files but not its libraries (a sweep's worker inherits that path).
    The digest is still the installed pythonfmu's (no rebuild of current FMUs), and a build
    refuses, naming the copy, instead of writing FMUs without binaries."""
    copy = tmp_path / "resources" / "pythonfmu"
    copy.mkdir(parents=True)
    for f in PYTHONFMU_DIR.glob("*.py"):  # what pythonfmu puts into an FMU
        shutil.copy(f, copy)
    code = (f"import sys; sys.path.insert(0, {str(copy.parent)!r}); import pythonfmu; "
            f"assert pythonfmu.__file__.startswith({str(copy)!r}), pythonfmu.__file__; "
            "from pmexo_fmu.build.fmu_build import BuildError, build_fmu, source_digest; print(source_digest())\n"
            f"try:\n    build_fmu('HumanTorque', {str(tmp_path / 'out')!r}); print('built')\n"
            "except BuildError as exc:\n    print(exc)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    digest, message = r.stdout.strip().split("\n", 1)
    assert digest == source_digest()
    assert message.startswith(f"cannot build HumanTorque: this process imported pythonfmu from {copy}")
    assert not (tmp_path / "out" / "HumanTorque.fmu").exists()
