"""Systems to and from SSP 1.0 (``SystemStructure.ssd``, ``.ssp`` archives).

Written so that libcosim reads it as is: the prefixes ``ssd:``, ``ssc:``, ``ssv:``,
``osp:`` exactly (its parser matches them literally), parameter values as an inline
``ssv:ParameterSet`` in each component's ``ssd:ParameterBindings``, every one named after
the system (one named set per system variant: a master that applies only the set it is
given by name gets every component's values, and one that applies all gets them too), step sizes as
``osp:StepSizeHint`` per component and ``osp:FixedStepAlgorithm baseStepSize`` in
the default experiment. Read by namespace, so other tools' prefixes work too.

Reading is defensive: XML is parsed by lxml with no network, no DTD loaded and no entity
expanded (a document with a DTD is refused), within libxml2's limits (a text node or an
attribute of at most 10 MB), and checked against the SSP 1.0 schemas; archive members must
stay inside the archive (no absolute paths, ``..``, or links) and within a size budget, and
the components of an archive must come from inside it.
"""

from __future__ import annotations

import atexit
import math
import os
import shutil
import stat
import warnings
import xml.etree.ElementTree as ET
import zipfile
import zlib
from pathlib import Path

import fmpy.ssp
from fmpy import read_model_description
from lxml import etree

from .errors import OrchestrationError
from .fmi import check_members, private_tempdir
from .system import (FMI_INTEGER, Component, Connection, Experiment, System, describe_fmu, step_gcd,
                     unit_definitions)

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
OSP_ANNOTATION = "com.opensimulationplatform"
MAX_ARCHIVE_BYTES = 2 * 1024 ** 3
"""Largest total uncompressed size of an .ssp archive that is extracted."""
MAX_MEMBERS = 10_000
"""Most members of an .ssp archive that is extracted (a system of a few FMUs has tens)."""
MAX_RATIO = 1000
"""Largest compression ratio of a member larger than 1 MiB (a zip bomb has millions)."""
MAX_SSD_BYTES = 16 * 1024 ** 2
"""Largest SystemStructure.ssd or parameter file that is parsed (real ones are kilobytes; a system of
hundreds of components a few MB). Parsing and checking one this size takes about two seconds."""


class SspError(OrchestrationError, ValueError):
    """An SSP file could not be read or written; says which file and why."""


class SspNoStep(SspError):
    """An SSP system that gives no step (no FixedStepAlgorithm, no hints, no FMU default): the
    caller must give one (:func:`read_ssp`'s ``step``)."""


class SspWarning(UserWarning):
    """An SSP file was read, with something its user should know (a check that could not be made)."""


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _fmt(v: float) -> str:
    return repr(float(v))


# -- writing ------------------------------------------------------------------------------------

def system_to_ssd(system: System, sources: dict[str, str]) -> bytes:
    """The SystemStructure.ssd of ``system``; ``sources`` maps component name -> source URI."""
    for prefix, uri in NS.items():
        ET.register_namespace(prefix, uri)
    root = ET.Element(_q("ssd", "SystemStructureDescription"), {"version": "1.0", "name": system.name})
    sys_el = ET.SubElement(root, _q("ssd", "System"), {"name": system.name})
    elements = ET.SubElement(sys_el, _q("ssd", "Elements"))
    connected = {}
    for conn in system.connections:
        connected.setdefault(conn.src[0], set()).add(conn.src[1])
        connected.setdefault(conn.dst[0], set()).add(conn.dst[1])
    used_units = set()
    defined: dict[str, tuple[dict[str, int], float, float]] = {}
    for c in system.components:
        defined.update(unit_definitions(c.fmu))
    for c in system.components:
        info = describe_fmu(c.fmu)
        comp = ET.SubElement(elements, _q("ssd", "Component"),
                             {"name": c.name, "source": sources[c.name], "type": "application/x-fmu-sharedlibrary"})
        names = sorted(connected.get(c.name, ()), key=list(info).index)
        conns = ET.SubElement(comp, _q("ssd", "Connectors")) if names else None  # SSP 1.0: none, or one or more
        for name in names:
            v = info[name]
            con = ET.SubElement(conns, _q("ssd", "Connector"), {"name": name, "kind": v.causality})
            attrs = {}
            if v.type == "Real" and v.unit in defined:  # a unit the FMUs define, with its SI base
                attrs["unit"] = v.unit
                used_units.add(v.unit)
            ET.SubElement(con, _q("ssc", v.type if v.type in ("Real", "Integer", "Boolean", "String") else "Real"),
                          attrs)
        if c.parameters:
            pb = ET.SubElement(ET.SubElement(comp, _q("ssd", "ParameterBindings")), _q("ssd", "ParameterBinding"))
            pset = ET.SubElement(ET.SubElement(pb, _q("ssd", "ParameterValues")), _q("ssv", "ParameterSet"),
                                 {"version": "1.0", "name": system.name})
            params = ET.SubElement(pset, _q("ssv", "Parameters"))
            for name, value in c.parameters.items():
                typ = info[name].type
                p = ET.SubElement(params, _q("ssv", "Parameter"), {"name": name})
                if typ == "Real":
                    ET.SubElement(p, _q("ssv", "Real"), {"value": _fmt(value)})
                elif typ == "Boolean":
                    ET.SubElement(p, _q("ssv", "Boolean"), {"value": "true" if value else "false"})
                elif typ in ("Integer", "Enumeration"):
                    ET.SubElement(p, _q("ssv", "Integer"), {"value": str(int(value))})
                else:
                    ET.SubElement(p, _q("ssv", "String"), {"value": str(value)})
        ann = ET.SubElement(ET.SubElement(comp, _q("ssd", "Annotations")), _q("ssc", "Annotation"),
                            {"type": OSP_ANNOTATION})
        ET.SubElement(ann, _q("osp", "StepSizeHint"), {"value": _fmt(c.step)})
    conns_el = ET.SubElement(sys_el, _q("ssd", "Connections")) if system.connections else None
    for conn in system.connections:
        (sc, sv), (dc, dv) = conn.src, conn.dst
        el = ET.SubElement(conns_el, _q("ssd", "Connection"),
                           {"startElement": sc, "startConnector": sv, "endElement": dc, "endConnector": dv})
        if conn.factor != 1.0 or conn.offset != 0.0:
            ET.SubElement(el, _q("ssc", "LinearTransformation"),
                          {"factor": _fmt(conn.factor), "offset": _fmt(conn.offset)})
    if used_units:
        units = ET.SubElement(root, _q("ssd", "Units"))
        for name in sorted(used_units):
            u = ET.SubElement(units, _q("ssc", "Unit"), {"name": name})
            exps, factor, offset = defined[name]
            base = {k: str(v) for k, v in exps.items()}
            if factor != 1.0:
                base["factor"] = _fmt(factor)
            if offset != 0.0:
                base["offset"] = _fmt(offset)
            ET.SubElement(u, _q("ssc", "BaseUnit"), base)
    ex = system.experiment
    de = ET.SubElement(root, _q("ssd", "DefaultExperiment"), {"startTime": _fmt(ex.start), "stopTime": _fmt(ex.stop)})
    ann = ET.SubElement(ET.SubElement(de, _q("ssd", "Annotations")), _q("ssc", "Annotation"), {"type": OSP_ANNOTATION})
    ET.SubElement(ET.SubElement(ann, _q("osp", "Algorithm")), _q("osp", "FixedStepAlgorithm"),
                  {"baseStepSize": _fmt(ex.base_step)})
    ET.indent(root, space="  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")


def export_ssp(system: System, path: str | os.PathLike) -> Path:
    """Write ``system`` as a self-contained ``.ssp``: the SSD plus every FMU under ``resources/``."""
    path = Path(path)
    sources, files = {}, {}
    for c in system.components:
        name = os.path.basename(c.fmu)
        if name in files and os.path.abspath(files[name]) != os.path.abspath(c.fmu):
            stem, ext = os.path.splitext(name)
            name = f"{stem}_{c.name}{ext}"
        files[name] = c.fmu
        sources[c.name] = f"resources/{name}"
    ssd = system_to_ssd(system, sources)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".part")
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", ssd)
            for name, src in files.items():
                z.write(src, f"resources/{name}")
        os.replace(tmp, path)
    except BaseException:  # an interrupt or a full disk: the archive is written whole or not at all
        tmp.unlink(missing_ok=True)
        raise
    return path


# -- reading ------------------------------------------------------------------------------------

_EXTRACTED: list[str] = []


def _cleanup():
    for d in _EXTRACTED:
        shutil.rmtree(d, ignore_errors=True)


def _safe_extract(archive: Path) -> Path:
    """Extract an .ssp into a folder kept for the life of the process (FMUs load from it)."""
    try:
        z = zipfile.ZipFile(archive)
    except (zipfile.BadZipFile, OSError) as exc:
        raise SspError(f"{archive}: not a readable .ssp (zip) archive: {exc}") from None
    with z:
        check_members(archive, z.infolist(), SspError, MAX_MEMBERS, MAX_ARCHIVE_BYTES, MAX_RATIO)
        for info in z.infolist():
            name = info.filename
            parts = Path(name).parts
            if name.startswith(("/", "\\")) or (len(name) > 1 and name[1] == ":") or ".." in parts:
                raise SspError(f"{archive}: member {name!r} would be extracted outside the archive's folder")
            mode = info.external_attr >> 16
            if stat.S_ISLNK(mode):
                raise SspError(f"{archive}: member {name!r} is a symbolic link")
        dest = Path(private_tempdir("ssp"))
        if not _EXTRACTED:
            atexit.register(_cleanup)
        _EXTRACTED.append(str(dest))
        root = dest.resolve()
        for info in z.infolist():
            target = (dest / info.filename).resolve()
            if root != target and root not in target.parents:
                raise SspError(f"{archive}: member {info.filename!r} would be extracted outside the archive's folder")
            if info.is_dir():
                target.mkdir(parents=True, exist_ok=True)
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            try:
                with z.open(info) as src, open(target, "wb") as out:
                    _copy_at_most(src, out, info.file_size)
            except (zipfile.BadZipFile, OSError, EOFError, zlib.error, SspError) as exc:
                raise SspError(f"{archive}: member {info.filename!r} cannot be extracted: {exc}") from None
    return dest


def _copy_at_most(src, out, size: int) -> None:
    """Copy a member, never more bytes than its header states (a header that lies is refused)."""
    left = size
    while True:
        chunk = src.read(min(1 << 20, left + 1))
        if not chunk:
            return
        left -= len(chunk)
        if left < 0:
            raise SspError(f"more data than the {size} bytes its header states")
        out.write(chunk)


def _regular(path: Path, what: str) -> None:
    """Refuse a link, a device, a FIFO or a socket where a file is read (only regular files)."""
    if path.is_symlink():
        raise SspError(f"{path}: {what} is a symbolic link (to {os.readlink(path)!r}); give the file itself")
    try:
        mode = path.stat().st_mode
    except OSError as exc:
        raise SspError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if not stat.S_ISREG(mode):
        raise SspError(f"{path}: {what} is not a regular file")
    size = path.stat().st_size
    if path.suffix.lower() in (".ssd", ".ssv") and size > MAX_SSD_BYTES:
        raise SspError(f"{path}: {size} bytes, more than the {MAX_SSD_BYTES} a system description may have; refused")


def _parse(path: Path):
    """A system or parameter file's root element (lxml), comments and processing instructions dropped."""
    _regular(path, "a system or parameter file")
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False,
                             remove_comments=True, remove_pis=True)
    try:
        with open(path, "rb") as f:  # fed a MiB at a time: a stop signal is heard between two
            for chunk in iter(lambda: f.read(1 << 20), b""):
                parser.feed(chunk)
        tree = parser.close().getroottree()
    except etree.XMLSyntaxError as exc:
        text = " ".join(str(exc).split())
        if "limit" in text.lower():
            raise SspError(f"{path}: refused by the XML parser's limits: {text}") from None
        raise SspError(f"{path}: malformed XML: {text}") from None
    except OSError as exc:
        raise SspError(f"{path}: cannot read: {exc}") from None
    if tree.docinfo.doctype or tree.docinfo.internalDTD is not None:
        raise SspError(f"{path}: refused: DTDForbidden (DTDs and entities are not allowed)")
    return tree.getroot()


_SCHEMAS: dict[str, object] = {}
SCHEMA_ERRORS_SHOWN = 5
"""How many of a file's schema violations a refusal lists."""


def _schema(name: str):
    """One of the SSP 1.0 XML schemas fmpy ships (``fmpy/ssp/schema``), loaded once."""
    if name not in _SCHEMAS:
        _SCHEMAS[name] = etree.XMLSchema(file=os.path.join(os.path.dirname(fmpy.ssp.__file__), "schema", name))
    return _SCHEMAS[name]


def _validate(path: Path, root, schema: str, what: str) -> None:
    """Check a parsed file (its root element) against an SSP 1.0 schema, and each inline
    ``ssv:ParameterSet`` of a system description against the parameter values' schema; refuse
    it with the first violations, each with its line."""
    checks = [(root.getroottree(), schema)]
    if schema == "SystemStructureDescription.xsd":
        checks += [(pset, "SystemStructureParameterValues.xsd") for pset in root.iterfind(".//ssv:ParameterSet", NS)]
    for node, name in checks:
        xsd = _schema(name)
        if not xsd.validate(node):
            errors = [f"line {e.line}: {e.message}" for e in list(xsd.error_log)[:SCHEMA_ERRORS_SHOWN]]
            more = len(xsd.error_log) - len(errors)
            raise SspError(f"{path}: {what} is not valid SSP 1.0 ({name}): " + "; ".join(errors)
                           + (f"; and {more} more" if more > 0 else ""))


def _float(el, attr: str, where: str, default=None) -> float:
    raw = el.get(attr)
    if raw is None:
        if default is not None:
            return default
        raise SspError(f"{where}: missing attribute {attr!r}")
    try:
        v = float(raw)
    except ValueError:
        raise SspError(f"{where}: {attr}={raw!r} is not a number") from None
    if not math.isfinite(v):
        raise SspError(f"{where}: {attr}={raw!r} is not finite")
    return v


def _osp(el):
    """The OSP annotation elements below an ssd:Annotations parent, if any."""
    anns = el.find("ssd:Annotations", NS)
    if anns is None:
        return []
    out = []
    for a in anns:
        if a.get("type") == OSP_ANNOTATION:
            out.extend(a.iter())
    return out


def _osp_named(el, tag: str):
    for node in _osp(el):
        if node.tag.endswith("}" + tag) or node.tag == tag:
            return node
    return None


def _parameter_value(p, where):
    for typ in ("Real", "Integer", "Boolean", "String"):
        v = p.find(f"ssv:{typ}", NS)
        if v is not None:
            raw = v.get("value")
            if raw is None:
                raise SspError(f"{where}: parameter {p.get('name')!r} has no value")
            if typ == "Real":
                return _float(v, "value", f"{where}: parameter {p.get('name')!r}")
            if typ == "Integer":
                try:
                    value = int(raw)
                except ValueError:
                    raise SspError(f"{where}: parameter {p.get('name')!r}: {raw!r} is not an integer") from None
                if not FMI_INTEGER[0] <= value <= FMI_INTEGER[1]:
                    raise SspError(f"{where}: parameter {p.get('name')!r}: {raw} is outside an FMI Integer's range "
                                   f"({FMI_INTEGER[0]} to {FMI_INTEGER[1]})")
                return value
            if typ == "Boolean":
                if raw.strip() not in ("true", "false", "1", "0"):
                    raise SspError(f"{where}: parameter {p.get('name')!r}: {raw!r} is not a Boolean (true or false)")
                return raw.strip() in ("true", "1")
            return raw
    raise SspError(f"{where}: parameter {p.get('name')!r} has no ssv:Real, Integer, Boolean or String value")


def read_ssp(path: str | os.PathLike, step: float | None = None) -> System:
    """A :class:`System` from an ``.ssp`` archive (any zip archive, whatever its name), a
    folder with ``SystemStructure.ssd``, or an ``.ssd``.

    Step sizes: a component's ``osp:StepSizeHint``, else its FMU's DefaultExperiment
    ``stepSize``, else the base step. The base step: ``step`` if given, else the
    ``osp:FixedStepAlgorithm baseStepSize``, else the greatest common divisor of the
    components' steps; an SSP that gives none of these is refused, naming ``step``.
    """
    path = Path(path)
    if not path.exists() and not path.is_symlink():
        raise SspError(f"{path}: no such file or folder")
    archive = False
    if not path.is_dir() or path.is_symlink():
        _regular(path, "the SSP")
    if path.is_dir():
        folder, ssd = path, path / "SystemStructure.ssd"
    elif path.suffix.lower() == ".ssp" or zipfile.is_zipfile(path):  # an archive by any name (.zip)
        folder, archive = _safe_extract(path), True
        ssd = folder / "SystemStructure.ssd"
    else:
        folder, ssd = path.parent, path
    try:
        return _read_system(path, folder, ssd, archive, step)
    except SspError as exc:
        if not archive:
            raise
        # name the archive's member, not the folder it was extracted to
        raise type(exc)(str(exc).replace(f"{folder}{os.sep}", f"{path}: member ")) from None


def _read_system(path: Path, folder: Path, ssd: Path, archive: bool, step: float | None) -> System:
    if not ssd.is_file():
        raise SspError(f"{path}: no SystemStructure.ssd")
    root = _parse(ssd)
    if root.tag != _q("ssd", "SystemStructureDescription"):
        raise SspError(f"{ssd}: the root element is {root.tag!r}, not ssd:SystemStructureDescription")
    sys_el = root.find("ssd:System", NS)
    if sys_el is None:
        raise SspError(f"{ssd}: no ssd:System")
    name = sys_el.get("name") or root.get("name") or "system"
    base_folder = folder.resolve()
    components = [_read_component(el, ssd, folder, base_folder, archive)
                  for el in sys_el.findall("ssd:Elements/ssd:Component", NS)]
    connections = [_read_connection(el, ssd) for el in sys_el.findall("ssd:Connections/ssd:Connection", NS)]
    de = root.find("ssd:DefaultExperiment", NS)
    start = _float(de, "startTime", f"{ssd}: DefaultExperiment", 0.0) if de is not None else 0.0
    stop = _float(de, "stopTime", f"{ssd}: DefaultExperiment", 10.0) if de is not None else 10.0
    if start < 0.0 or not stop > start:
        raise SspError(f"{ssd}: DefaultExperiment startTime={start!r}, stopTime={stop!r}: the start must be >= 0 and "
                       "the stop after it")
    fixed = _osp_named(de, "FixedStepAlgorithm") if de is not None else None
    for c in components:  # no hint: the FMU's own default step, if it gives one
        if c.step <= 0 and os.path.isfile(c.fmu):
            try:
                default = read_model_description(c.fmu).defaultExperiment
            except Exception:  # an unreadable FMU is reported by the system check, by name
                default = None
            if default is not None and default.stepSize:
                c.step = float(default.stepSize)
    steps = [c.step for c in components if c.step > 0]
    if step is not None:
        base = float(step)
    elif fixed is not None:
        base = _float(fixed, "baseStepSize", f"{ssd}: FixedStepAlgorithm")
        if not base > 0.0:
            raise SspError(f"{ssd}: FixedStepAlgorithm baseStepSize={fixed.get('baseStepSize')!r} must be a step > 0 s")
    elif steps:
        base = step_gcd(steps)
    else:
        raise SspNoStep(f"{ssd}: no base step: the file has no osp:FixedStepAlgorithm and no step size hints, and "
                       "its FMUs give no default step; give one (read_ssp's step, in seconds)")
    for c in components:
        if c.step <= 0:
            c.step = base  # libcosim: no hint means every base step
    version = root.get("version", "1.0")
    if version == "1.0":
        # what the checks above did not name
        _validate(ssd, root, "SystemStructureDescription.xsd", "the system description")
    else:  # fmpy's SSP 1.1 schema does not load in libxml2 ("content model is not determinist")
        where = f"{path}: member SystemStructure.ssd" if archive else str(ssd)
        warnings.warn(f"{where}: SSP version {version!r}: not checked against a schema (only SSP 1.0's is "
                      "available)", SspWarning, stacklevel=3)
    return System(name, components, connections, Experiment(start, stop, base))


def _read_component(el, ssd: Path, folder: Path, base_folder: Path, archive: bool) -> Component:
    """One ssd:Component: its FMU (inside the archive's folder), its step size hint (-1: none) and
    its parameter values."""
    cname, source = el.get("name"), el.get("source")
    where = f"{ssd}: component {cname!r}"
    if not cname or not source:
        raise SspError(f"{ssd}: a component needs a name and a source")
    if "://" in source and not source.startswith("file:"):
        raise SspError(f"{where}: source {source!r} is not a file in the system's folder")
    source = source[len("file:"):] if source.startswith("file:") else source
    fmu = (folder / source).resolve()
    if archive and base_folder not in fmu.parents:
        raise SspError(f"{where}: source {source!r} points outside the archive")
    hint = _osp_named(el, "StepSizeHint")
    hinted = _float(hint, "value", where) if hint is not None else None
    if hinted is not None and not hinted > 0.0:
        raise SspError(f"{where}: osp:StepSizeHint value={hint.get('value')!r} must be a step > 0 s")
    params = {}
    for pb in el.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        if pb.get("source"):
            src = (ssd.parent / pb.get("source")).resolve()
            if archive and base_folder not in src.parents:
                raise SspError(f"{where}: parameter source {pb.get('source')!r} points outside the folder")
            psets = [_parse(src)]
            _validate(src, psets[0], "SystemStructureParameterValues.xsd", "the parameter file")
        else:
            psets = pb.findall("ssd:ParameterValues/ssv:ParameterSet", NS)
        for pset in psets:
            for p in pset.findall("ssv:Parameters/ssv:Parameter", NS):
                params[p.get("name")] = _parameter_value(p, where)
    return Component(cname, str(fmu), hinted if hinted is not None else -1.0, params)


def _read_connection(el, ssd: Path) -> Connection:
    """One ssd:Connection, with its linear transformation if it has one."""
    attrs = [el.get(a) for a in ("startElement", "startConnector", "endElement", "endConnector")]
    if not all(attrs):
        raise SspError(f"{ssd}: a connection needs startElement, startConnector, endElement and endConnector")
    lt = el.find("ssc:LinearTransformation", NS)
    factor = _float(lt, "factor", f"{ssd}: connection", 1.0) if lt is not None else 1.0
    offset = _float(lt, "offset", f"{ssd}: connection", 0.0) if lt is not None else 0.0
    return Connection(f"{attrs[0]}.{attrs[1]}", f"{attrs[2]}.{attrs[3]}", factor, offset)
