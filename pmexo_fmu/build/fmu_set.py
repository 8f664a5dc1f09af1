"""Every FMU of pmexo, built or brought up to date together: the Python FMUs
(:mod:`pmexo_fmu.build.fmu_build`) and the FMUs in C (:mod:`pmexo_fmu.build.c_controller`, which uses
``fmu_build``'s helpers: the completed model description, the compiler, the digest).

Standard library, pythonfmu and a C compiler (for the C FMU's binary) only.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from pmexo_fmu.build import c_controller
from pmexo_fmu.build.fmu_build import (
    BuildError,
    build_fmu,
    built_digest,
    source_digest,
    loader_or_warn,
    stage_package,
)
from pmexo_fmu.components import FMU_CLASSES

NATIVE_FMUS = ("SlidingModeControllerC",)
"""The FMUs in C, with no Python (:mod:`pmexo_fmu.build.c_controller`), built beside the pythonfmu ones."""


def build_fmus(out_dir: str | os.PathLike = "fmus", names=None, log=None) -> list[Path]:
    """Build every FMU (or ``names``) into ``out_dir``; ``log`` hears what compiled the C FMU's binaries."""
    names = list(names or (*FMU_CLASSES, *NATIVE_FMUS))
    for n in names:
        if n not in FMU_CLASSES and n not in NATIVE_FMUS:
            raise BuildError(f"unknown FMU {n!r}; the pmexo FMUs are {sorted((*FMU_CLASSES, *NATIVE_FMUS))}")
    python = [n for n in names if n in FMU_CLASSES]
    built = {}
    if python:
        with tempfile.TemporaryDirectory(prefix="pmexo_stage_") as tmp:
            staged = stage_package(Path(tmp) / "pkg")
            loader = loader_or_warn(Path(tmp) / "loader.so")
            digest = source_digest()
            built = {n: build_fmu(n, out_dir, staged, loader, digest) for n in python}
    if any(n in NATIVE_FMUS for n in names):
        built[c_controller.MODEL_NAME] = c_controller.build_c_fmu(out_dir, log)
    return [built[n] for n in names]



def ensure_fmus(fmu_dir: str | os.PathLike = "fmus", names=None, log=None) -> list[Path]:
    """Build the FMUs that are missing from ``fmu_dir`` or were built from other sources."""
    if os.path.exists(fmu_dir) and not os.path.isdir(fmu_dir):
        raise BuildError(f"the FMU folder {os.fspath(fmu_dir)!r} is a file: give --fmu-dir a folder")
    names = list(names or (*FMU_CLASSES, *NATIVE_FMUS))
    digest = source_digest()
    stale = [n for n in names if n in FMU_CLASSES and built_digest(Path(fmu_dir) / f"{n}.fmu") != digest]
    if any(n in NATIVE_FMUS for n in names):
        if built_digest(Path(fmu_dir) / f"{c_controller.MODEL_NAME}.fmu") != c_controller.c_digest():
            stale.append(c_controller.MODEL_NAME)
    if stale:
        if log:
            log(f"building {', '.join(stale)} into {fmu_dir}")
        build_fmus(fmu_dir, stale)
    return [Path(fmu_dir) / f"{n}.fmu" for n in names]
