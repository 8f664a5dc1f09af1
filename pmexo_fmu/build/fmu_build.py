"""Build the pmexo FMUs with pythonfmu and complete their model descriptions.

``build_fmus(out_dir)`` writes ``<out_dir>/<Name>.fmu`` for every FMU. Each FMU
carries a minimal copy of this package (the standard-library model and the FMU
classes, with the normative gait data) and pythonfmu's own runtime, so any host
with a Python 3.8 to 3.13 (:data:`PYTHON_RANGE`) runs it without pmexo-fmu installed.
Its entry module imports that copy from the FMU's own resources folder under a name
private to the folder (:func:`entry_script`), so that FMUs of any builds run side by
side in one interpreter, and beside a host's own ``pmexo_fmu``.

pythonfmu writes no units, ranges, dependencies or initial unknowns; the build
adds them from each class's declared ports: ``UnitDefinitions`` (with display
units deg, deg/s, kPa), a unit and the physical min/max on every real variable,
``ModelStructure`` with the outputs' direct dependencies on inputs, the state
derivatives and the initial unknowns, a ``DefaultExperiment``, and metadata.

On Linux x86-64 the build also compiles a small loader (``build/loader.c``) with
the machine's C compiler (``$CC``, ``cc``, ``gcc`` or ``clang``) and makes it the
FMU's ``binaries/linux64`` library, with pythonfmu's library beside it: the loader
finds and loads libpython itself, so the FMU runs in hosts that are not Python
with no environment set, and it takes the step calls (set, get, step) straight to
the slave's methods (docs/using-fmus.md). Without a compiler the FMU keeps
pythonfmu's library alone, and the build says what that means.
"""

from __future__ import annotations

import fnmatch
import hashlib
import importlib.metadata
import importlib.util
import io
import json
import os
import re
import platform
import py_compile
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import warnings
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pythonfmu
from pythonfmu.builder import FmuBuilder

from pmexo_fmu import __version__
from pmexo_fmu.errors import PmexoError
from pmexo_fmu.components import FMU_CLASSES, fmu_class
from pmexo_fmu.units import UNITS

PACKAGE_DIR = Path(__file__).resolve().parent.parent
"""The package's root folder (``pmexo_fmu``)."""
LOADER_SOURCE = PACKAGE_DIR / "build" / "loader.c"
LOADER_TARGET = "libpythonfmu-export.so"
"""The name pythonfmu's library takes beside the loader in ``binaries/linux64``."""
_BUNDLED = ("__init__.py", "errors.py", "components")
"""What of this package travels inside each FMU: nothing that needs numpy."""
_NOT_BUNDLED = ("__pycache__", "*.pyc", "*.md", "*_ref.csv", "sliding_mode_controller_c", "delay")
"""What of those folders stays out: the pages and reference CSVs (documentation, not inputs of the
model) and the C FMUs' sources (the controller's and the Delay FMU's: FMUs of their own)."""

class BuildError(PmexoError):
    """An FMU could not be built or its description is inconsistent."""


def _g(x: float) -> str:
    return repr(float(x))


def complete_model_description(xml: bytes, cls) -> bytes:
    """Add units, ranges, dependencies and metadata to pythonfmu's description of ``cls``."""
    root = ET.fromstring(xml)
    root.set("variableNamingConvention", "flat")
    if cls.__doc__:
        root.set("description", " ".join(cls.__doc__.split("\n\n")[0].split()))
    ports = {p.name: p for p in cls.PORTS}
    mv = root.find("ModelVariables")
    svs = list(mv)
    index = {sv.get("name"): i + 1 for i, sv in enumerate(svs)}
    missing = set(ports) - set(index)
    if missing:
        raise BuildError(f"{cls.__name__}: ports missing from the model description: {sorted(missing)}")
    used_units = _complete_variables(svs, ports, index, cls)
    _unit_definitions(root, used_units, cls)
    _model_structure(root, ports, index, cls)
    ET.indent(root, space="  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")


def _complete_variables(svs, ports, index, cls) -> set[str]:
    """Each variable's description, and each Real's unit, display unit, range, derivative and
    start; returns the units used."""
    used_units = set()
    for sv in svs:
        p = ports.get(sv.get("name"))
        if p is None:
            raise BuildError(f"{cls.__name__}: variable {sv.get('name')!r} has no declared port")
        sv.set("description", p.description)
        typ = sv[0]
        if typ.tag != p.type:
            raise BuildError(f"{cls.__name__}.{p.name}: type {typ.tag} differs from its port ({p.type})")
        if p.type == "Real":
            if p.unit not in UNITS:
                raise BuildError(f"{cls.__name__}.{p.name}: unit {p.unit!r} has no definition")
            used_units.add(p.unit)
            typ.set("unit", p.unit)
            if UNITS[p.unit].on_variables:
                typ.set("displayUnit", UNITS[p.unit].shown)
            if p.min is not None:
                typ.set("min", _g(p.min))
            if p.max is not None:
                typ.set("max", _g(p.max))
            if p.derivative is not None:
                typ.set("derivative", str(index[p.derivative]))
            if "start" in typ.attrib:  # the port's own start: pythonfmu writes 16 digits, one short of some
                typ.set("start", _g(p.start))
        elif p.type == "Integer" and (p.min is not None or p.max is not None):
            if p.min is not None:
                typ.set("min", str(int(p.min)))
            if p.max is not None:
                typ.set("max", str(int(p.max)))
    return used_units


def _unit_definitions(root, used_units, cls) -> None:
    """UnitDefinitions (from :data:`pmexo_fmu.units.UNITS`) and the DefaultExperiment."""
    # UnitDefinitions after CoSimulation, DefaultExperiment after LogCategories (schema order).
    units = ET.Element("UnitDefinitions")
    for name in sorted(used_units):
        exps, factor, displays = UNITS[name][:3]
        u = ET.SubElement(units, "Unit", name=name)
        base = {k: str(v) for k, v in exps.items()}
        if factor != 1.0:
            base["factor"] = _g(factor)
        ET.SubElement(u, "BaseUnit", base)
        for dname, dfactor in displays.items():
            ET.SubElement(u, "DisplayUnit", name=dname, factor=_g(dfactor))
    children = list(root)
    cs_pos = [i for i, c in enumerate(children) if c.tag == "CoSimulation"][0]
    root.insert(cs_pos + 1, units)
    for old in root.findall("DefaultExperiment"):
        root.remove(old)
    children = list(root)
    mv_pos = [i for i, c in enumerate(children) if c.tag == "ModelVariables"][0]
    root.insert(mv_pos, ET.Element("DefaultExperiment", startTime="0.0", stopTime=_g(cls.DEFAULT_STOP),
                                   stepSize=_g(cls.DEFAULT_STEP)))


def _model_structure(root, ports, index, cls) -> None:
    """ModelStructure: the outputs with their declared direct dependencies, the derivatives, the
    initial unknowns."""
    old = root.find("ModelStructure")
    root.remove(old)
    ms = ET.SubElement(root, "ModelStructure")
    outputs = [p for p in cls.PORTS if p.causality == "output"]
    derivs = [p for p in cls.PORTS if p.derivative is not None]
    inputs = {p.name for p in cls.PORTS if p.causality == "input"}
    for name, deps in cls.DEPENDENCIES.items():
        bad = set(deps) - inputs
        if name not in ports or bad:
            raise BuildError(f"{cls.__name__}: dependency of {name!r} on unknown inputs {sorted(bad)}")

    def deps_of(name):
        return " ".join(str(index[d]) for d in sorted(cls.DEPENDENCIES.get(name, ()), key=index.get))

    if outputs:
        el = ET.SubElement(ms, "Outputs")
        for p in outputs:
            ET.SubElement(el, "Unknown", index=str(index[p.name]), dependencies=deps_of(p.name))
    if derivs:
        el = ET.SubElement(ms, "Derivatives")
        for p in derivs:
            ET.SubElement(el, "Unknown", index=str(index[p.name]))
    initial = sorted({index[p.name] for p in outputs + derivs})
    if initial:
        el = ET.SubElement(ms, "InitialUnknowns")
        for i in initial:
            ET.SubElement(el, "Unknown", index=str(i))


PYTHON_RANGE = ((3, 8), (3, 13))
"""The Python versions a built FMU runs on (lowest, highest), whichever one it was built
with: pythonfmu 0.7.0's runtime needs 3.8 (``typing.Literal``), and 3.13 is the newest
tested. The loader and the entry module refuse any other with a message."""

_SCRIPT = '''\
"""Entry module of the @NAME@ FMU (pmexo-fmu @VERSION@, build @DIGEST@).

pythonfmu 0.7.0 imports this module by the name in slavemodule.txt, runs this file again
in its namespace at every instantiation (with the FMU's resources folder just put first on
sys.path), and takes the slave class the file defines. Every pythonfmu FMU of a process
shares one interpreter, so the class comes from the package this FMU carries, imported
from its own resources folder under a name private to that folder: never a pmexo_fmu the
host has (installed, on sys.path, or carried by another FMU). pythonfmu's runtime is the
FMU's own copy too, unless the process's pythonfmu is the same files. The resources
folder is taken off sys.path again, so that it does not shadow the host's imports.
"""
import sys

if not @LOWEST@ <= tuple(sys.version_info[:2]) <= @HIGHEST@:
    raise ImportError("the @NAME@ FMU (pmexo-fmu @VERSION@) runs on Python @RANGE@; this process runs "
                      "Python %s" % sys.version.split()[0])


# pythonfmu compiles this file at every instantiation: the code that finds the class is
# compiled from this text once, at the first run in this module's namespace.
_PMEXO_CODE = r"""
def _pmexo_slave_class(first):
    # the slave class from the package in the resources folder being instantiated
    import importlib
    import importlib.machinery
    import importlib.util
    import os

    entry = "@ENTRY@"
    here = None
    if not first and sys.path:  # pythonfmu has just put the resources folder first
        try:
            with open(os.path.join(sys.path[0], "slavemodule.txt")) as fh:
                if fh.read().strip() == entry:
                    here = sys.path.pop(0)
        except (OSError, TypeError):
            pass
    if here is None:  # imported: the folder of this file
        here = os.path.dirname(os.path.abspath(__file__))
    folder = os.path.realpath(here)
    namespace = globals()
    copies = namespace.setdefault("_pmexo_copies", [])
    for record in list(copies):
        if not os.path.isdir(record[0]):  # its FMU was unzipped in a folder since removed
            copies.remove(record)
            for name in [n for n in sys.modules if n == record[1] or n.startswith(record[1] + ".")
                         or n.startswith(record[1] + "_pythonfmu")]:
                del sys.modules[name]
        elif record[0] == folder:
            return record[2]

    def same_runtime(runtime):
        loaded = sys.modules.get("pythonfmu")
        origin = getattr(loaded, "__file__", None)
        if loaded is None:
            spec = importlib.machinery.PathFinder.find_spec(
                "pythonfmu", [p for p in sys.path if isinstance(p, str) and os.path.realpath(p or ".") != folder])
            origin = spec.origin if spec is not None else None
        if not origin:
            return False
        theirs = os.path.dirname(origin)
        for name in os.listdir(runtime):
            if name.endswith(".py"):
                try:
                    with open(os.path.join(runtime, name), "rb") as a, open(os.path.join(theirs, name), "rb") as b:
                        if a.read() != b.read():
                            return False
                except OSError:
                    return False
        return True

    def package(name, path):
        spec = importlib.util.spec_from_file_location(name, os.path.join(path, "__init__.py"),
                                                      submodule_search_locations=[path])
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
        return module

    base, n = "_pmexo_fmu_@DIGEST@_@SNAKE@", 1
    while "%s_%d" % (base, n) in sys.modules:
        n += 1
    private = "%s_%d" % (base, n)
    runtime = os.path.join(folder, "pythonfmu")
    own_runtime = os.path.isfile(os.path.join(runtime, "__init__.py")) and not same_runtime(runtime)
    saved = {}
    if own_runtime:  # the FMU's pythonfmu under its own name while the package imports it
        saved = dict((n, sys.modules.pop(n)) for n in list(sys.modules) if n == "pythonfmu" or n.startswith("pythonfmu."))
    try:
        if own_runtime:
            package("pythonfmu", runtime)
        package(private, os.path.join(folder, "pmexo_fmu"))
        cls = getattr(importlib.import_module(private + ".components.@MODULE@"), "@NAME@")
    except BaseException:
        for name in [n for n in sys.modules if n == private or n.startswith(private + ".")]:
            del sys.modules[name]
        raise
    finally:
        if own_runtime:
            own = dict((n, sys.modules.pop(n)) for n in list(sys.modules) if n == "pythonfmu" or n.startswith("pythonfmu."))
            sys.modules.update(saved)
            sys.modules.update((private + "_" + n, m) for n, m in own.items())
    copies.append((folder, private, cls))
    return cls
"""
if "_pmexo_slave_class" not in globals():  # the first run of this file in this namespace
    exec(compile(_PMEXO_CODE, __file__, "exec"), globals())

@NAME@ = _pmexo_slave_class(globals() is locals())
globals()["@NAME@"] = @NAME@  # pythonfmu takes the class from the module

# pythonfmu 0.7.0 releases, after each run of this file, one reference to this module's
# namespace that it never took. Taking one here on every run keeps the namespace alive,
# so that any number of instances can be created and freed in one process.
globals().setdefault("_namespace_refs", []).append(globals())
'''


def entry_module(name: str, digest: str) -> str:
    """The name of an FMU's entry module: unique to the model and the build (pythonfmu
    imports it by name, and one interpreter holds one module of a name)."""
    return f"pmexo_{snake_name(name)}_fmu_{digest}"


def python_range_text() -> str:
    """The supported Python versions as text: "3.8 to 3.13"."""
    (a, b), (c, d) = PYTHON_RANGE
    return f"{a}.{b} to {c}.{d}"


def entry_script(name: str, digest: str) -> str:
    """The source of the FMU ``name``'s entry module for a build of ``digest``."""
    fields = {"@NAME@": name, "@MODULE@": FMU_CLASSES[name], "@SNAKE@": snake_name(name), "@DIGEST@": digest,
              "@ENTRY@": entry_module(name, digest), "@VERSION@": __version__, "@LOWEST@": repr(PYTHON_RANGE[0]),
              "@HIGHEST@": repr(PYTHON_RANGE[1]), "@RANGE@": python_range_text()}
    return re.sub("|".join(fields), lambda m: fields[m.group(0)], _SCRIPT)


def stage_package(dest: Path) -> Path:
    pkg = dest / "pmexo_fmu"
    pkg.mkdir(parents=True)
    ignore = shutil.ignore_patterns(*_NOT_BUNDLED)
    for name in _BUNDLED:
        src = PACKAGE_DIR / name
        if src.is_dir():
            shutil.copytree(src, pkg / name, ignore=ignore)
        else:
            shutil.copy2(src, pkg / name)
    return pkg


class BuildWarning(UserWarning):
    """An FMU was built, but with less than it could have (e.g. no loader)."""


def c_compiler() -> str | None:
    """The C compiler the build uses: ``$CC``, else the first of cc, gcc, clang on PATH."""
    cc = os.environ.get("CC")
    if cc:
        return shutil.which(cc) or cc
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return path
    return None


def libpython() -> str:
    """The shared libpython of the running interpreter, or "" if it has none."""
    libdir, soname = sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("INSTSONAME")
    if libdir and soname and ".so" in soname:
        path = os.path.join(libdir, soname)
        if os.path.isfile(path):
            return path
    return ""


def compile_loader(dest: str | os.PathLike, python_version: str | None = None,
                   libpython_path: str | None = None, python_range=PYTHON_RANGE) -> Path:
    """Compile the FMU loader into ``dest``; raise :class:`BuildError` if it cannot be.

    ``python_version`` ("3.11") and ``libpython_path`` default to the running
    interpreter's: the loader looks for that version's libpython first, then for the
    other versions of ``python_range`` (((3, 8), (3, 13)): lowest and highest), and
    refuses a host's Python outside that range."""
    if not (sys.platform.startswith("linux") and platform.machine() in ("x86_64", "AMD64")):
        raise BuildError(f"the loader is built for linux64 only, not {sys.platform} {platform.machine()}")
    cc = c_compiler()
    if cc is None:
        raise BuildError("no C compiler found (set CC, or install cc, gcc or clang)")
    version = python_version or f"{sys.version_info.major}.{sys.version_info.minor}"
    lib = libpython() if libpython_path is None else libpython_path
    (lo_major, lo_minor), (hi_major, hi_minor) = python_range
    if not (lo_major == hi_major == 3 and 0 <= lo_minor <= hi_minor):
        raise BuildError(f"the loader's Python range {python_range!r} is not a range of Python 3 versions")
    for text in (version, lib):
        if '"' in text or "\\" in text:
            raise BuildError(f"cannot build the loader for {text!r}: quotes or backslashes in the name")
    dest = Path(dest)
    cmd = [cc, "-shared", "-fPIC", "-O2", "-fvisibility=hidden", f'-DPMEXO_PY_VERSION="{version}"',
           f'-DPMEXO_LIBPYTHON="{lib}"', f"-DPMEXO_PY_MIN={lo_minor}", f"-DPMEXO_PY_MAX={hi_minor}",
           "-o", str(dest), str(LOADER_SOURCE), "-ldl", "-lpthread"]
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise BuildError(f"the C compiler {cc} could not run: {exc}") from exc
    if r.returncode != 0:
        raise BuildError(f"the C compiler {cc} failed on {LOADER_SOURCE.name}:\n{r.stderr.strip()}")
    return dest


_NO_LOADER = ("the FMUs carry pythonfmu's Linux library alone ({why}): they run in Python hosts "
              "(fmpy, libcosimpy), but a C host must preload libpython (docs/using-fmus.md)")


def loader_or_warn(dest: Path) -> Path | None:
    try:
        return compile_loader(dest)
    except BuildError as exc:
        warnings.warn(_NO_LOADER.format(why=exc), BuildWarning, stacklevel=3)
        return None


def _installed_pythonfmu() -> Path:
    """The folder of the installed pythonfmu distribution (its Python runtime and its
    libraries), else of the imported module. Not simply the imported module's: a process
    that has run a plain pythonfmu FMU has that FMU's resources folder first on sys.path
    (pythonfmu puts it there), with a copy of pythonfmu's Python files but not its libraries,
    and a process started from it (a sweep's worker) imports that copy."""
    try:
        folder = Path(importlib.metadata.distribution("pythonfmu").locate_file("pythonfmu")).resolve()
        if (folder / "__init__.py").is_file():
            return folder
    except importlib.metadata.PackageNotFoundError:
        pass
    return Path(pythonfmu.__file__).resolve().parent


PYTHONFMU_DIR = _installed_pythonfmu()
"""pythonfmu's installed package: its Python runtime and its libraries go into every FMU."""


def _files(root: Path, skip: tuple[str, ...] = ("__pycache__", "*.pyc")) -> list[Path]:
    files = sorted(root.rglob("*")) if root.is_dir() else [root]
    return [f for f in files if f.is_file() and not any(fnmatch.fnmatch(part, pattern) for pattern in skip
                                                        for part in f.relative_to(root.parent).parts)]


def source_digest(package_dir: str | os.PathLike = PACKAGE_DIR, pythonfmu_dir: str | os.PathLike = PYTHONFMU_DIR,
                  python: str | None = None) -> str:
    """A digest of everything that goes into an FMU: the build code (this module, with its
    entry script, and the unit table of ``units.py``), the loader's source, the files of this package the FMU
    carries, pythonfmu's version and the files of it the FMU carries (its Python runtime and
    its libraries), and the Python version (``python``, "3.11"; by default the running
    one's). FMUs built with another digest are stale."""
    package_dir, pythonfmu_dir = Path(package_dir), Path(pythonfmu_dir)
    h = hashlib.sha256()

    def add(label: str, data: bytes) -> None:
        h.update(f"{label}\0{len(data)}\0".encode())
        h.update(data)

    add("python", (python or f"{sys.version_info.major}.{sys.version_info.minor}").encode())
    add("pythonfmu", pythonfmu_version(pythonfmu_dir).encode())
    for f in _files(pythonfmu_dir):
        if (f.suffix == ".py" and f.parent == pythonfmu_dir) or f.is_relative_to(pythonfmu_dir / "resources"):
            add(f"pythonfmu/{f.relative_to(pythonfmu_dir)}", f.read_bytes())
    add("build/fmu_build.py", (package_dir / "build" / "fmu_build.py").read_bytes())
    add("units.py", (package_dir / "units.py").read_bytes())
    add("build/loader.c", (package_dir / "build" / "loader.c").read_bytes())
    for name in _BUNDLED:
        for f in _files(package_dir / name, _NOT_BUNDLED):
            add(str(f.relative_to(package_dir)), f.read_bytes())
    return h.hexdigest()[:16]


def pythonfmu_version(pythonfmu_dir: str | os.PathLike = PYTHONFMU_DIR) -> str:
    """The version of the pythonfmu in ``pythonfmu_dir`` (from its ``_version.py``)."""
    text = (Path(pythonfmu_dir) / "_version.py").read_text()
    m = re.search(r"__version__\s*=\s*['\"]([^'\"]+)['\"]", text)
    if not m:
        raise BuildError(f"pythonfmu in {pythonfmu_dir}: no __version__ in _version.py")
    return m.group(1)


def built_digest(fmu_path: str | os.PathLike) -> str | None:
    """The source digest recorded in a built FMU, or None if it has none or cannot be read."""
    try:
        with zipfile.ZipFile(fmu_path) as z:
            return json.loads(z.read("resources/pmexo_build.json"))["digest"]
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None


def checkout_dir() -> Path | None:
    """The source checkout this package runs from (an editable install), or None (a wheel)."""
    root = PACKAGE_DIR.parent
    try:
        text = (root / "pyproject.toml").read_text()
    except OSError:
        return None
    return root if re.search(r'^name = "pmexo-fmu"', text, re.M) else None


def default_fmu_dir() -> str:
    """Where the FMUs are built and found unless a command or call says (one rule for the CLI and
    the API): ``$PMEXO_FMU_DIR`` if set; else an ``fmus`` folder of FMUs in the current directory if
    there is one; else the checkout's ``fmus/`` when the current directory is inside the checkout this package
    runs from; else ``$XDG_CACHE_HOME/pmexo-fmu/fmus-<source digest>`` (``~/.cache`` by default), one
    folder per version of the model, so that FMUs of other sources are never mixed. Nothing is made
    in the current directory unasked."""
    env = os.environ.get("PMEXO_FMU_DIR")
    if env:
        return env
    if os.path.isdir("fmus") and any(n.endswith(".fmu") for n in os.listdir("fmus")):
        return "fmus"  # a folder of FMUs here (not any folder of that name: docs/fmus holds the pages' index)
    root = checkout_dir()
    if root is not None and Path.cwd().resolve().is_relative_to(root.resolve()):
        return str(root / "fmus")
    cache = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(cache, "pmexo-fmu", f"fmus-{source_digest()}")


def snake_name(name: str) -> str:
    return re.sub(r"(?<!^)(?=[A-Z])", "_", name).lower()


_PACKAGES_RE = re.compile(r"resources/(pmexo_fmu|pythonfmu)/.*\.py$")
"""The Python files of the FMU's packages, which it carries compiled for the build's Python too."""


def _bytecode(arcname: str, source: bytes, tmp: Path) -> tuple[str, bytes]:
    """The archive name and contents of the compiled form of the FMU's file ``arcname``, for
    the running Python, checked against a hash of its source (not its time, which an unzip
    does not keep): every FMU is unzipped into a fresh folder, and an import that finds no
    current bytecode compiles every file of the package again."""
    src = tmp / "bytecode" / arcname
    src.parent.mkdir(parents=True, exist_ok=True)
    src.write_bytes(source)
    out = tmp / "bytecode" / "out.pyc"
    try:
        py_compile.compile(str(src), cfile=str(out), dfile=arcname, doraise=True,
                           invalidation_mode=py_compile.PycInvalidationMode.CHECKED_HASH)
    except py_compile.PyCompileError as exc:
        raise BuildError(f"{arcname} does not compile: {exc.msg}") from exc
    return importlib.util.cache_from_source(arcname), out.read_bytes()


def build_fmu(name: str, out_dir: str | os.PathLike, staged: Path | None = None,
              loader: Path | None | bool = True, digest: str | None = None) -> Path:
    """Build one FMU into ``out_dir/<name>.fmu`` and return its path.

    ``loader``: the compiled loader to use, True to compile one, None or False for
    pythonfmu's Linux library alone. ``digest``: :func:`source_digest`, if the caller has it."""
    digest = digest or source_digest()
    cls = fmu_class(name)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    dest = out_dir / f"{name}.fmu"
    with tempfile.TemporaryDirectory(prefix="pmexo_build_") as tmp:
        tmp = Path(tmp)
        pkg = staged or stage_package(tmp / "pkg")
        if loader is True:
            loader = loader_or_warn(tmp / "loader.so")
        linux_lib = f"binaries/linux64/{name}.so"
        # Beside the package, as in the FMU's resources: the entry module imports the
        # package from its own folder (pythonfmu imports it while it builds).
        script = pkg.parent / f"{entry_module(name, digest)}.py"
        script.write_text(entry_script(name, digest))
        raw = tmp / "raw"
        builder_dir = Path(sys.modules[FmuBuilder.__module__].__file__).resolve().parent
        if builder_dir != PYTHONFMU_DIR or not (builder_dir / "resources" / "binaries").is_dir():
            raise BuildError(f"cannot build {name}: this process imported pythonfmu from {builder_dir}, not the "
                             f"installed {PYTHONFMU_DIR} (a copy an FMU carries, which has no libraries: pythonfmu "
                             "puts an FMU's resources folder first on sys.path); build in a fresh process")
        try:
            built = FmuBuilder.build_FMU(script, dest=raw / f"{name}.fmu", project_files=[pkg])
        except Exception as exc:
            raise BuildError(f"pythonfmu could not build {name}: {exc}") from exc
        with zipfile.ZipFile(built) as zin:
            md = complete_model_description(zin.read("modelDescription.xml"), cls)
            buf = io.BytesIO()
            with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zout:
                for item in zin.infolist():
                    data = md if item.filename == "modelDescription.xml" else zin.read(item.filename)
                    if item.filename == linux_lib and loader:
                        zout.writestr(f"binaries/linux64/{LOADER_TARGET}", data)
                        data = Path(loader).read_bytes()
                    zout.writestr(item.filename, data)
                    if _PACKAGES_RE.match(item.filename):
                        zout.writestr(*_bytecode(item.filename, data, tmp))
                zout.writestr("resources/pmexo_build.json", json.dumps({
                    "model": name, "version": __version__, "digest": digest,
                    # the loader checks fmuGUID against it (a host may extract only resources/ and binaries/)
                    "guid": re.search(rb'\bguid="([^"]*)"', md).group(1).decode(),
                    "linux64_loader": bool(loader),
                    "python": f"{sys.version_info.major}.{sys.version_info.minor}",
                    "python_range": [".".join(map(str, v)) for v in PYTHON_RANGE],
                    "entry_module": entry_module(name, digest)}))
        tmp_dest = dest.with_suffix(".fmu.part")
        try:
            tmp_dest.write_bytes(buf.getvalue())
            os.replace(tmp_dest, dest)
        except BaseException:  # an interrupt or a full disk: no partial file left beside the FMUs
            tmp_dest.unlink(missing_ok=True)
            raise
    return dest
