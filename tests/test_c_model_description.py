"""Declared once: the C FMU's model description and generated header come from the Python
FMU's declarations, so that the two descriptions cannot drift. Compared port by port."""

import math
import xml.etree.ElementTree as ET
import zipfile

import pytest

from orchestration.fmi import FmuInstance
from pmexo_fmu.build import c_controller
from pmexo_fmu.components import fmu_class

PY, C = "SlidingModeController", "SlidingModeControllerC"


def description(fmu_dir, model):
    with zipfile.ZipFile(fmu_dir / f"{model}.fmu") as z:
        return ET.fromstring(z.read("modelDescription.xml")), set(z.namelist())


def _element(el):
    return el.tag, dict(el.attrib), [_element(c) for c in el]


def test_the_two_model_descriptions_agree_port_by_port(fmu_dir):
    (py, _), (c, files) = description(fmu_dir, PY), description(fmu_dir, C)
    py_vars, c_vars = list(py.find("ModelVariables")), list(c.find("ModelVariables"))
    assert [v.get("name") for v in c_vars] == [v.get("name") for v in py_vars]
    assert len(c_vars) == len(fmu_class(PY).PORTS) == 68
    for a, b in zip(py_vars, c_vars):  # name, value reference, causality, variability, initial, type, unit, range, start
        assert _element(b) == _element(a), a.get("name")
    for section in ("UnitDefinitions", "LogCategories", "DefaultExperiment", "ModelStructure"):
        assert _element(c.find(section)) == _element(py.find(section)), section
    # the root and the capabilities differ only where the FMUs do
    differ = {k for k in set(py.attrib) | set(c.attrib) if py.get(k) != c.get(k)}
    assert differ <= {"modelName", "guid", "generationTool", "generationDateAndTime"}
    assert c.get("modelName") == C and c.get("description") == py.get("description")
    pcs, ccs = py.find("CoSimulation"), c.find("CoSimulation")
    differ = {k for k in set(pcs.attrib) | set(ccs.attrib) if pcs.get(k) != ccs.get(k)}
    assert differ == {"modelIdentifier", "needsExecutionTool"}
    assert ccs.get("modelIdentifier") == C and ccs.get("needsExecutionTool") == "false"
    sources = [f.get("name") for f in ccs.find("SourceFiles")]
    assert sources == list(c_controller.SOURCE_FILES) and all(f"sources/{s}" in files for s in sources)


def test_the_c_fmu_starts_from_the_declared_start_values(fmu_dir, c_binary):
    """The generated header's table, read back through FMI: every input's and parameter's
    value in initialization mode (where FMI 2.0 first lets values be read), before anything is
    set, is the model description's start, by its value reference (an output read computes the
    sample)."""
    root, _ = description(fmu_dir, C)
    with FmuInstance(str(fmu_dir / f"{C}.fmu"), "probe") as inst:
        inst.setup(0.0)
        inst.enter_initialization()
        for sv in root.find("ModelVariables"):
            if sv.get("causality") == "output":
                continue
            typ = sv[0]
            name = sv.get("name")
            got = inst.get([name])[name]
            start = typ.get("start")
            if typ.tag == "Real":
                assert got == float(start), name
            elif typ.tag == "Integer":
                assert got == int(start), name
            elif typ.tag == "Boolean":
                assert bool(got) == (start == "true"), name
            else:
                assert (got.decode() if isinstance(got, bytes) else got) == start, name


def test_an_input_range_of_the_description_is_the_one_the_c_fmu_enforces(fmu_dir, c_binary):
    root, _ = description(fmu_dir, C)
    ranged = [(sv.get("name"), float(sv[0].get("min")), float(sv[0].get("max"))) for sv in root.find("ModelVariables")
              if sv.get("causality") == "input" and sv[0].get("min") is not None]
    assert len(ranged) == 5
    for name, lo, hi in ranged:
        with FmuInstance(str(fmu_dir / f"{C}.fmu"), "probe") as inst:
            inst.setup(0.0)
            inst.enter_initialization()
            inst.exit_initialization()
            inst.set({name: lo})
            inst.set({name: hi})
            assert not [r for r in inst.log if r.status == "error"], name
            inst.set({name: math.nextafter(hi, math.inf)})
            assert any(f"input {name} = " in r.message and "outside the model's range" in r.message
                       for r in inst.log if r.status == "error"), name


def test_the_generated_header_names_every_parameter_as_a_field_of_the_law():
    header = c_controller.model_header("guid")
    params = [p for p in fmu_class(PY).PORTS if p.causality == "parameter"]
    for p in params:
        assert f" {p.name};" in header
    assert header.count("p->") == len([p for p in params if p.type != "String"])
