"""Validate FMUs: fmpy's checks plus the project's own.

The project's checks, on any FMI 2.0 FMU (not only pmexo's):

- every Real variable has a unit, and every unit is defined in ``UnitDefinitions``;
- every output declares its dependencies (``ModelStructure/Outputs/Unknown/@dependencies``),
  so that a master can order direct feedthrough;
- every start value lies within its variable's min/max;
- a ``DefaultExperiment`` with a step size is present;
- the archive is one a master extracts: a regular zip file, no member outside its folder
  (absolute, a drive, ``..``), no member or total that would exhaust the machine (the master's
  own check, ``orchestration.fmi.check_archive``, which refuses such an FMU at a run).
"""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ET
import zipfile

from fmpy.validation import validate_fmu

from orchestration.errors import OrchestrationError
from orchestration.fmi import check_archive


def project_checks(fmu_path: str) -> list[str]:
    """Problems found by the project's own checks (empty if none)."""
    with zipfile.ZipFile(fmu_path) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    problems = []
    defined = {u.get("name") for u in root.findall("UnitDefinitions/Unit")}
    svs = root.findall("ModelVariables/ScalarVariable")
    for sv in svs:
        name = sv.get("name")
        real = sv.find("Real")
        typ = sv[0] if len(sv) else None
        if real is not None:
            unit = real.get("unit")
            if not unit:
                problems.append(f"variable {name!r} has no unit")
            elif unit not in defined:
                problems.append(f"variable {name!r} has unit {unit!r}, which UnitDefinitions does not define")
        if typ is not None and typ.get("start") is not None and typ.tag in ("Real", "Integer"):
            start = float(typ.get("start"))
            lo, hi = typ.get("min"), typ.get("max")
            if lo is not None and start < float(lo):
                problems.append(f"variable {name!r}: start {start!r} is below min {lo}")
            if hi is not None and start > float(hi):
                problems.append(f"variable {name!r}: start {start!r} is above max {hi}")
    for unknown in root.findall("ModelStructure/Outputs/Unknown"):
        if unknown.get("dependencies") is None:
            idx = int(unknown.get("index"))
            problems.append(f"output {svs[idx - 1].get('name')!r} declares no dependencies")
    de = root.find("DefaultExperiment")
    if de is None or de.get("stepSize") is None:
        problems.append("no DefaultExperiment with a stepSize")
    return problems


def python_support(fmu_path: str) -> str | None:
    """For an FMU built by pmexo: the Python versions it runs on and the one it was built
    with ("runs on Python 3.8 to 3.13, built with 3.11"), from its ``pmexo_build.json``; for
    the C controller, the platforms of its binaries; None for other FMUs (or FMUs built before the range was recorded)."""
    try:
        with zipfile.ZipFile(fmu_path) as z:
            info = json.loads(z.read("resources/pmexo_build.json"))
        if "binaries" in info:  # the C controller: no Python (pmexo_fmu/build/c_controller.py)
            platforms = sorted({b.split("/")[1] for b in info["binaries"]})
            return (f"C sources, no Python; binaries: {', '.join(platforms)}" if platforms
                    else "C sources, no Python; no binary: compile its sources/")
        lowest, highest = info["python_range"]
        return f"runs on Python {lowest} to {highest}, built with {info['python']}"
    except (OSError, KeyError, ValueError, TypeError, zipfile.BadZipFile):
        return None


def validate(fmu_path: str) -> list[str]:
    """fmpy's validation problems followed by the project's, for one FMU."""
    if os.path.isdir(fmu_path):
        return [f"{fmu_path}: a folder, not an FMU file (give its FMUs: {os.path.join(fmu_path, '*.fmu')})"]
    if not os.path.isfile(fmu_path):
        return [f"{fmu_path}: no such file"]
    try:
        check_archive(fmu_path)  # before fmpy reads it: a master would refuse to extract it
    except OrchestrationError as exc:
        return [str(exc)]
    try:
        problems = [f"fmpy: {p}" for p in validate_fmu(fmu_path)]
    except Exception as exc:  # fmpy raises on unreadable archives
        return [f"fmpy could not read the FMU: {exc}"]
    try:
        problems += project_checks(fmu_path)
    except (KeyError, ET.ParseError, zipfile.BadZipFile) as exc:
        problems.append(f"could not read modelDescription.xml: {exc}")
    return problems
