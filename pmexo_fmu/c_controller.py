"""The sliding-mode controller as a C source FMU: ``SlidingModeControllerC``.

The same law as the Python FMU ``SlidingModeController`` (``model/controller.py``, eq 12-51,
D10-D13, D23, D25), in C99 with no dependency beyond libm (``native/smc/``), for the hosts a
pythonfmu FMU cannot reach: a tool that compiles an FMU's sources for its own platform, a
real-time target, a host with no Python (docs/fmus/SlidingModeControllerC.md).

Declared once. Everything the C side knows of its variables comes from the Python FMU's
declarations (``SlidingModeController.PORTS``, i.e. ``fmus/params.py``'s groups over the
model's dataclasses): :func:`model_header` generates ``smc_model.h`` (the value references,
types, causalities, ranges with the text of the range messages, start values, the parameter
struct the law reads and the code that fills it, and the model's constants), and
:func:`model_description` writes the model description through the same
:func:`~pmexo_fmu.fmu_build.complete_model_description` as the Python FMU's, so that the two
descriptions differ only where the FMUs do (the model identifier, the sources, no execution
tool). A port added to the Python FMU without a field of the C law does not compile.

:func:`build_c_fmu` writes ``SlidingModeControllerC.fmu``: ``sources/`` (listed in the model
description's ``<SourceFiles>``), and the binaries this machine's compilers give:
``binaries/linux64`` with the C compiler (:func:`~pmexo_fmu.fmu_build.c_compiler`), and
``binaries/win64`` with mingw-w64 where it is installed (cross-compiled, not run here). With
no C compiler the FMU carries its sources alone and the build warns.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import uuid
import warnings
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from . import __version__
from . import fmu_build
from .fmus import fmu_class
from .model.common import PA_PER_BAR, P_GAUGE_MAX
from .model.controller import SATURATION_REQUIREMENT, SATURATIONS
from .model.valve import ValveParams

MODEL_NAME = "SlidingModeControllerC"
"""The C FMU's model name and model identifier."""
PYTHON_MODEL = "SlidingModeController"
"""The Python FMU whose declarations the C FMU takes."""
SOURCE_DIR = Path(__file__).resolve().parent / "native" / "smc"
SOURCE_FILES = ("smc_fmu.c", "smc_law.c")
"""The C files a tool compiles (the model description's ``<SourceFiles>``)."""
HEADER_FILES = ("smc_law.h", "pmexo_fmi2.h")
GENERATED_HEADER = "smc_model.h"
WARNING_FLAGS = ("-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror")
"""The flags every compilation of the C sources takes: the sources are warning-free C99."""
FLOAT_FLAGS = ("-ffp-contract=off",)
"""No fused multiply-add: the C law rounds each operation as the Python controller does."""
MINGW = "x86_64-w64-mingw32-gcc"
"""The mingw-w64 cross compiler the build uses for ``binaries/win64`` where it is installed."""


def python_class():
    return fmu_class(PYTHON_MODEL)


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _c_double(x) -> str:
    x = float(x)
    if x == float("inf"):
        return "HUGE_VAL"
    if x == float("-inf"):
        return "-HUGE_VAL"
    return repr(x)


def _bounds(p) -> str:
    """The range as the Python FMU's setters write it in their messages (fmus/base.py)."""
    lo, hi = p.min, p.max
    return f"[{lo if lo is not None else '-inf'}, {hi if hi is not None else 'inf'}] {p.unit}"


_TYPE = {"Real": "SMC_REAL", "Integer": "SMC_INTEGER", "Boolean": "SMC_BOOLEAN", "String": "SMC_STRING"}
_PREFIX = {"Real": "R", "Integer": "I", "Boolean": "B", "String": "S"}
_CAUSALITY = {"input": "SMC_INPUT", "output": "SMC_OUTPUT", "parameter": "SMC_PARAMETER"}


def guid(digest: str) -> str:
    """The C FMU's GUID: a function of its sources' digest, so that a description and a
    binary of different builds refuse each other."""
    return str(uuid.uuid5(uuid.NAMESPACE_URL, f"pmexo-fmu/{MODEL_NAME}/{digest}"))


def model_header(guid_text: str) -> str:
    """The text of ``smc_model.h``, generated from the Python FMU's ports (see the module docstring)."""
    cls = python_class()
    ports = list(cls.PORTS)
    for p in ports:
        if p.causality not in _CAUSALITY:
            raise ValueError(f"{PYTHON_MODEL}.{p.name}: causality {p.causality!r} has no C form")
    index: dict[str, int] = {t: 0 for t in _TYPE}
    rows, enums = [], {t: [] for t in _TYPE}
    for vr, p in enumerate(ports):
        i = index[p.type]
        index[p.type] += 1
        enums[p.type].append(f"SMC_{_PREFIX[p.type]}_{p.name} = {i}")
        lo = float(p.min) if p.min is not None else float("-inf")
        hi = float(p.max) if p.max is not None else float("inf")
        start = p.start
        start_num = float(bool(start)) if p.type == "Boolean" else float(start or 0) if p.type != "String" else 0.0
        start_text = str(start) if p.type == "String" else ""
        rows.append(f"    {{{_c_string(p.name)}, {_TYPE[p.type]}, {_CAUSALITY[p.causality]}, {i}, {_c_double(lo)}, "
                    f"{_c_double(hi)}, {_c_string(_bounds(p))}, {_c_double(start_num)}, {_c_string(start_text)}}}, "
                    f"/* vr {vr} */")
    params = [p for p in ports if p.causality == "parameter"]
    fields = []
    fill = []
    for p in params:
        if p.type == "Real":
            fields.append(f"    double {p.name};")
            fill.append(f"    p->{p.name} = r[SMC_R_{p.name}];")
        elif p.type in ("Integer", "Boolean"):
            fields.append(f"    int {p.name};")
            fill.append(f"    p->{p.name} = {'iv' if p.type == 'Integer' else 'bv'}[SMC_{_PREFIX[p.type]}_{p.name}];")
        else:  # a choice given as text: its index in the choices (the law's enumeration), -1 if none
            fields.append(f"    int {p.name};")
    v = ValveParams()
    consts = {
        "SMC_PA_PER_BAR": _c_double(PA_PER_BAR),
        "SMC_P_GAUGE_MAX": _c_double(P_GAUGE_MAX),
        "SMC_U_SLOPE": _c_double(v.U_slope), "SMC_U_OPEN": _c_double(v.U_open),
        "SMC_U_EXHAUST": _c_double(v.U_exhaust), "SMC_U_CENTER_SLOPE": _c_double(v.U_center_slope),
        "SMC_U_CENTER": _c_double(v.U_center), "SMC_CENTER_BAND": _c_double(v.center_band),
        "SMC_U_MIN": _c_double(v.U_min), "SMC_U_MAX": _c_double(v.U_max),
    }
    out = [
        f"/* {GENERATED_HEADER}: generated by pmexo_fmu/c_controller.py from the declarations of the Python FMU",
        f" * {PYTHON_MODEL} (pmexo_fmu/fmus/control.py, params.py) and the model's defaults. Do not edit: a",
        " * build writes it again. */",
        "#ifndef PMEXO_SMC_MODEL_H",
        "#define PMEXO_SMC_MODEL_H",
        "",
        "#include <math.h>",
        "",
        f"#define SMC_MODEL_NAME {_c_string(MODEL_NAME)}",
        f"#define SMC_GUID {_c_string(guid_text)}",
        "/* the controller's ideal valve: eq 51's voltage map with ValveParams' defaults (D13) */",
        *(f"#define {k} {val}" for k, val in consts.items()),
        f"#define SMC_P_S_REQUIREMENT "
        f"{_c_string(f'must be > 0 and at most {P_GAUGE_MAX:g} Pa gauge (the models' + chr(39) + ' pressure range)')}",
        f"#define SMC_SATURATION_REQUIREMENT {_c_string(SATURATION_REQUIREMENT)}",
        f"#define SMC_N_VARIABLES {len(ports)}",
        *(f"#define SMC_N_{t.upper()} {index[t]}" for t in _TYPE),
        "",
        "/* the parameters the law reads, one field per parameter port, by its name */",
        "typedef struct {",
        *fields,
        "} SmcParams;",
        "",
        "enum { SMC_REAL, SMC_INTEGER, SMC_BOOLEAN, SMC_STRING };",
        "enum { SMC_INPUT, SMC_OUTPUT, SMC_PARAMETER };",
        *(f"enum {{ {', '.join(e)} }};" for t, e in enums.items() if e),
        "",
        "#ifdef SMC_MODEL_TABLES",
        "typedef struct {",
        "    const char *name;",
        "    int type, causality, index; /* index: in the instance's array of its type */",
        "    double min, max;",
        "    const char *bounds; /* the range as the messages write it */",
        "    double start;",
        "    const char *start_text;",
        "} SmcVariable;",
        "",
        "/* every variable, by value reference */",
        "static const SmcVariable SMC_VARIABLES[SMC_N_VARIABLES] = {",
        *rows,
        "};",
        "",
        f"static const char *const SMC_SATURATIONS[{len(SATURATIONS)}] = "
        f"{{{', '.join(_c_string(s) for s in SATURATIONS)}}};",
        "",
        "static void smc_params_from_variables(SmcParams *p, const double *r, const int *iv, const int *bv) {",
        *fill,
        "    (void)iv;",
        "    (void)bv;",
        "}",
        "#endif",
        "",
        "#endif",
        "",
    ]
    return "\n".join(out)


def _skeleton(guid_text: str) -> bytes:
    """The model description before :func:`~pmexo_fmu.fmu_build.complete_model_description`,
    with what pythonfmu writes for the Python FMU (the variables, their order and start
    values, the log categories) and the C FMU's own capabilities."""
    cls = python_class()
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": MODEL_NAME, "guid": guid_text,
        "generationTool": f"pmexo-fmu {__version__}", "author": cls.author, "license": cls.license,
        "version": cls.version, "copyright": cls.copyright})
    cs = ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": MODEL_NAME, "needsExecutionTool": "false",
        "canHandleVariableCommunicationStepSize": "true", "canInterpolateInputs": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false", "canGetAndSetFMUstate": "false",
        "canSerializeFMUstate": "false", "canNotUseMemoryManagementFunctions": "true"})
    files = ET.SubElement(cs, "SourceFiles")
    for name in SOURCE_FILES:
        ET.SubElement(files, "File", name=name)
    cats = ET.SubElement(root, "LogCategories")
    for status in ("Warning", "Discard", "Error", "Fatal"):
        ET.SubElement(cats, "Category", name=f"logStatus{status}",
                      description=f"Log messages with fmi2{status} status.")
    ET.SubElement(cats, "Category", name="logAll", description="Log all messages.")
    mv = ET.SubElement(root, "ModelVariables")
    for vr, p in enumerate(cls.PORTS):
        attrs = {"name": p.name, "valueReference": str(vr), "description": p.description,
                 "causality": p.causality}
        if p.causality == "parameter":
            attrs["variability"] = "fixed"
        else:
            attrs["variability"] = "continuous" if p.type == "Real" else "discrete"
        if p.causality == "output":
            attrs["initial"] = "calculated"
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        typ = ET.SubElement(sv, p.type)
        if p.causality != "output":
            start = p.start
            typ.set("start", ("true" if start else "false") if p.type == "Boolean" else
                    str(int(start)) if p.type == "Integer" else str(start) if p.type == "String" else repr(float(start)))
    ET.SubElement(root, "ModelStructure")
    return ET.tostring(root, encoding="utf-8")


def model_description(guid_text: str) -> bytes:
    """The C FMU's model description (see the module docstring)."""
    return fmu_build.complete_model_description(_skeleton(guid_text), python_class())


def c_digest() -> str:
    """A digest of everything the C FMU is made of: the C sources, this module, and the
    Python FMU's declarations and build code (:func:`~pmexo_fmu.fmu_build.source_digest`)."""
    h = hashlib.sha256(fmu_build.source_digest().encode())
    for f in sorted(SOURCE_DIR.iterdir()):
        if f.is_file():
            h.update(f"{f.name}\0".encode() + f.read_bytes())
    h.update(Path(__file__).read_bytes())
    return h.hexdigest()[:16]


def write_sources(dest: str | os.PathLike, guid_text: str) -> Path:
    """The FMU's ``sources/``: the C files, their headers and the generated header, into ``dest``."""
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    for name in SOURCE_FILES + HEADER_FILES:
        shutil.copy(SOURCE_DIR / name, dest / name)
    (dest / GENERATED_HEADER).write_text(model_header(guid_text))
    return dest


class CompileError(RuntimeError):
    """A compiler failed on the C FMU's sources."""


def compile_library(sources: str | os.PathLike, dest: str | os.PathLike, cc: str, target: str = "linux64",
                    extra: tuple[str, ...] = ()) -> Path:
    """Compile the C sources in ``sources`` (:func:`write_sources`) into the shared library
    ``dest`` with the compiler ``cc``, for ``target`` (``linux64``, or ``win64`` with
    mingw-w64), warning-free (:data:`WARNING_FLAGS`); raise :class:`CompileError` with the
    compiler's output if it fails."""
    sources, dest = Path(sources), Path(dest)
    flags = ["-shared", "-O2", *WARNING_FLAGS, *FLOAT_FLAGS, *extra]
    if target == "linux64":
        flags += ["-fPIC", "-fvisibility=hidden"]
    elif target == "win64":
        flags += ["-static-libgcc"]
    else:
        raise CompileError(f"no build for the platform {target!r} (linux64 or win64)")
    cmd = [cc, *flags, "-I", str(sources), *(str(sources / f) for f in SOURCE_FILES), "-o", str(dest), "-lm"]
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise CompileError(f"the C compiler {cc} could not run: {exc}") from exc
    if r.returncode != 0 or not dest.is_file():
        raise CompileError(f"{cc} failed on the {MODEL_NAME} sources:\n{(r.stderr or r.stdout).strip()}")
    return dest


def _linux_host() -> bool:
    return sys.platform.startswith("linux") and platform.machine() in ("x86_64", "AMD64")


def build_c_fmu(out_dir: str | os.PathLike = "fmus", log=None) -> Path:
    """Build ``<out_dir>/SlidingModeControllerC.fmu`` (see the module docstring); ``log``
    (a function of one text) hears which compiler built which binary."""
    digest = c_digest()
    guid_text = guid(digest)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    dest = out_dir / f"{MODEL_NAME}.fmu"
    binaries: dict[str, str] = {}
    with tempfile.TemporaryDirectory(prefix="pmexo_cbuild_") as tmp:
        tmp = Path(tmp)
        src = write_sources(tmp / "sources", guid_text)
        cc = fmu_build.c_compiler()
        if not _linux_host():
            warnings.warn(f"{MODEL_NAME}: no linux64 binary built on {sys.platform} {platform.machine()}: the FMU "
                          "carries its sources for a tool to compile", fmu_build.BuildWarning, stacklevel=2)
        elif cc is None:
            warnings.warn(f"{MODEL_NAME}: no C compiler found (set CC, or install cc, gcc or clang): the FMU "
                          "carries its sources alone, with no linux64 binary", fmu_build.BuildWarning, stacklevel=2)
        else:
            lib = compile_library(src, tmp / f"{MODEL_NAME}.so", cc)
            binaries[f"binaries/linux64/{MODEL_NAME}.so"] = str(lib)
            if log:
                log(f"{MODEL_NAME}: linux64 binary compiled with {cc}")
        mingw = shutil.which(MINGW)
        if mingw:
            dll = compile_library(src, tmp / f"{MODEL_NAME}.dll", mingw, "win64")
            binaries[f"binaries/win64/{MODEL_NAME}.dll"] = str(dll)
            if log:
                log(f"{MODEL_NAME}: win64 binary cross-compiled with {mingw} (not run here)")
        part = dest.with_suffix(".fmu.part")
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", model_description(guid_text))
            for f in sorted(src.iterdir()):
                z.write(f, f"sources/{f.name}")
            for arcname, path in binaries.items():
                z.write(path, arcname)
            z.writestr("resources/pmexo_build.json", json.dumps({
                "model": MODEL_NAME, "version": __version__, "digest": digest,
                "binaries": sorted(binaries), "compiler": cc if binaries else None}))
        os.replace(part, dest)
    return dest


def built_digest(fmu_path: str | os.PathLike) -> str | None:
    """The digest recorded in a built C FMU, or None."""
    try:
        with zipfile.ZipFile(fmu_path) as z:
            return json.loads(z.read("resources/pmexo_build.json"))["digest"]
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None
