"""SSP export and import: round trip, the form libcosim reads, and hostile files refused."""

import re
import stat
import zipfile

import numpy as np
import pytest

from orchestration.run import run_system
from pmexo_fmu.engines.cosim import scenario_system
from orchestration.ssp import SspError, export_ssp, read_ssp
from pmexo_fmu.system.scenarios import build

from helpers import rewritten_ssp

SSD_HEAD = ('<?xml version="1.0"?>\n<ssd:SystemStructureDescription version="1.0" name="x" '
            'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription">')


@pytest.fixture(scope="module")
def gait(fmu_dir):
    return scenario_system(build("gait", {"subject": "S3", "human": "obstruct"}, 1.0), str(fmu_dir))


def test_round_trip_keeps_the_system(gait, tmp_path):
    back = read_ssp(export_ssp(gait, tmp_path / "gait.ssp"))
    assert back.name == gait.name and back.experiment == gait.experiment
    assert [(c.name, c.step) for c in back.components] == [(c.name, c.step) for c in gait.components]
    for a, b in zip(gait.components, back.components):
        assert b.parameters == pytest.approx(a.parameters), a.name
    assert back.connections == gait.connections


@pytest.mark.parametrize("sensors", ["ideal", "realistic"])
def test_the_exported_ssp_senses_the_acceleration_for_the_controller(fmu_dir, tmp_path, sensors):
    """Measured acceleration is the default in every exported system: the controller's
    ddtheta is wired through the 1 kHz Sensors stage to the knee's acceleration, and the
    stage's setting travels as a parameter."""
    back = read_ssp(export_ssp(scenario_system(build("gait", {"sensors": sensors}, 1.0), str(fmu_dir)),
                               tmp_path / "gait.ssp"))
    wires = {(c.source, c.target) for c in back.connections}
    assert ("knee.ddtheta_meas", "sensors.ddtheta") in wires
    assert ("sensors.ddtheta_meas", "controller.ddtheta") in wires
    assert not any(c.target.startswith("controller.") and c.source.split(".")[0] in ("knee", "muscle_pressure")
                   for c in back.connections)  # the controller sees the plant only through the sensors
    assert back.component("controller").parameters["acceleration_measured"] is True
    assert back.component("sensors").parameters["realistic"] is (sensors == "realistic")
    assert back.component("sensors").step == 1e-3


def test_units_come_from_the_fmus_own_definitions(gait, tmp_path, probe_fmu):
    """Every unit on a connector is defined with the SI base its FMU gives it; a unit no
    FMU defines is not written as dimensionless."""
    import xml.etree.ElementTree as ET

    from orchestration.system import Component, Connection, Experiment, System, unit_definitions

    ssd = zipfile.ZipFile(export_ssp(gait, tmp_path / "gait.ssp")).read("SystemStructure.ssd")
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon"}
    root = ET.fromstring(ssd)
    units = {u.get("name"): u.find("ssc:BaseUnit", ns).attrib for u in root.iterfind("ssd:Units/ssc:Unit", ns)}
    assert units["Pa"] == {"kg": "1", "m": "-1", "s": "-2"}
    assert units["rad/s2"] == {"s": "-2", "rad": "1"}
    used = {c.find("ssc:Real", ns).get("unit") for c in root.iterfind(".//ssd:Connector", ns)
            if c.find("ssc:Real", ns) is not None} - {None}
    assert used <= set(units)
    defined = unit_definitions(gait.component("knee").fmu)
    assert defined["N.m"] == ({"kg": 1, "m": 2, "s": -2}, 1.0, 0.0)
    # the probe (pythonfmu, no unit definitions): its connectors carry no unit
    plain = System("p", [Component("a", probe_fmu, 1e-3), Component("b", probe_fmu, 1e-3)],
                   [Connection("a.y", "b.u")], Experiment(0.0, 0.01, 1e-3))
    root = ET.fromstring(zipfile.ZipFile(export_ssp(plain, tmp_path / "p.ssp")).read("SystemStructure.ssd"))
    assert root.find("ssd:Units", ns) is None
    assert all(c.find("ssc:Real", ns).get("unit") is None for c in root.iterfind(".//ssd:Connector", ns)
               if c.find("ssc:Real", ns) is not None)


def test_round_trip_runs_the_same(gait, tmp_path):
    back = read_ssp(export_ssp(gait, tmp_path / "gait.ssp"))
    a, _ = run_system(gait, signals=["knee.theta", "controller.A_F"])
    b, _ = run_system(back, signals=["knee.theta", "controller.A_F"])
    assert np.array_equal(a.data, b.data)


def test_the_ssd_has_the_form_libcosim_reads(gait, tmp_path):
    path = export_ssp(gait, tmp_path / "gait.ssp")
    with zipfile.ZipFile(path) as z:
        names = set(z.namelist())
        ssd = z.read("SystemStructure.ssd").decode()
    assert {"SystemStructure.ssd", "resources/KneeLoad.fmu", "resources/SlidingModeController.fmu"} <= names
    for text in ('<ssd:SystemStructureDescription', '<ssd:Component name="knee" source="resources/KneeLoad.fmu"',
                 '<osp:StepSizeHint value="0.001"', '<osp:StepSizeHint value="0.01"',
                 '<osp:Algorithm>', '<osp:FixedStepAlgorithm baseStepSize="0.001"',
                 'type="com.opensimulationplatform"', '<ssv:ParameterSet version="1.0"',
                 '<ssv:Parameter name="J">', '<ssv:Boolean value="true"',
                 '<ssd:Connection startElement="controller" startConnector="A_F" endElement="valve" '
                 'endConnector="A_F"', '<ssc:Real unit="Pa"'):
        assert text in ssd, text


def test_a_linear_transformation_round_trips(fmu_dir, tmp_path):
    from orchestration.system import Component, Connection, Experiment, System

    s = System("lt", [Component("h", str(fmu_dir / "HumanTorque.fmu"), 1e-3, {"obstruct": True}),
                      Component("k", str(fmu_dir / "KneeLoad.fmu"), 1e-3)],
               [Connection("h.tau_h", "k.tau", 2.0, 0.5)], Experiment(0, 0.5, 1e-3))
    back = read_ssp(export_ssp(s, tmp_path / "lt.ssp"))
    assert back.connections == [Connection("h.tau_h", "k.tau", 2.0, 0.5)]


def _ssp(tmp_path, ssd: str, extra=()):
    p = tmp_path / "bad.ssp"
    with zipfile.ZipFile(p, "w") as z:
        z.writestr("SystemStructure.ssd", ssd)
        for item in extra:
            z.writestr(*item)
    return p


@pytest.mark.parametrize("ssd, match", [
    (SSD_HEAD + "<ssd:System name='x'><ssd:Elements>", "malformed XML"),
    ('<?xml version="1.0"?><!DOCTYPE lol [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">'
     ']><ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription">'
     '&b;</ssd:SystemStructureDescription>', "refused: (EntitiesForbidden|DTDForbidden)"),
    ('<?xml version="1.0"?><!DOCTYPE x [<!ENTITY e SYSTEM "file:///etc/passwd">]>'
     '<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription">&e;'
     '</ssd:SystemStructureDescription>', "refused"),
    ('<?xml version="1.0"?><root/>', "not ssd:SystemStructureDescription"),
    (SSD_HEAD + "<ssd:System name='x'><ssd:Elements><ssd:Component name='a' source='../../etc/KneeLoad.fmu'/>"
     "</ssd:Elements></ssd:System></ssd:SystemStructureDescription>", "points outside the archive"),
    (SSD_HEAD + "<ssd:System name='x'><ssd:Elements><ssd:Component name='a' source='http://host/a.fmu'/>"
     "</ssd:Elements></ssd:System></ssd:SystemStructureDescription>", "is not a file in the system's folder"),
    (SSD_HEAD + "<ssd:System name='x'/><ssd:DefaultExperiment startTime='0' stopTime='nan'/>"
     "</ssd:SystemStructureDescription>", "stopTime='nan' is not finite"),
])
def test_hostile_or_malformed_ssd_is_refused(tmp_path, ssd, match):
    with pytest.raises(SspError, match=match):
        read_ssp(_ssp(tmp_path, ssd))


@pytest.mark.parametrize("member", ["../evil.txt", "/abs/evil.txt", "resources/../../evil.txt"])
def test_archive_members_cannot_escape(tmp_path, member):
    with pytest.raises(SspError, match="outside the archive's folder"):
        read_ssp(_ssp(tmp_path, SSD_HEAD + "</ssd:SystemStructureDescription>", [(member, "x")]))
    assert not (tmp_path.parent / "evil.txt").exists()


def test_symbolic_links_in_the_archive_are_refused(tmp_path):
    p = tmp_path / "link.ssp"
    with zipfile.ZipFile(p, "w") as z:
        z.writestr("SystemStructure.ssd", SSD_HEAD + "</ssd:SystemStructureDescription>")
        info = zipfile.ZipInfo("resources/link.fmu")
        info.external_attr = (stat.S_IFLNK | 0o777) << 16
        z.writestr(info, "/etc/passwd")
    with pytest.raises(SspError, match="symbolic link"):
        read_ssp(p)


def test_not_an_archive_and_missing_files(tmp_path):
    p = tmp_path / "x.ssp"
    p.write_text("hello")
    with pytest.raises(SspError, match="not a readable .ssp"):
        read_ssp(p)
    with pytest.raises(SspError, match="no such file"):
        read_ssp(tmp_path / "missing.ssp")
    with pytest.raises(SspError, match="no SystemStructure.ssd"):
        read_ssp(tmp_path)


def test_a_bad_parameter_value_is_an_ssp_error(tmp_path):
    ssd = (SSD_HEAD.replace('xmlns:ssd=', 'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
                                          'xmlns:ssd=')
           + "<ssd:System name='x'><ssd:Elements><ssd:Component name='a' source='resources/a.fmu'>"
           "<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet name='p'>"
           "<ssv:Parameters><ssv:Parameter name='n'><ssv:Integer value='2.5'/></ssv:Parameter></ssv:Parameters>"
           "</ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>"
           "</ssd:Component></ssd:Elements></ssd:System></ssd:SystemStructureDescription>")
    with pytest.raises(SspError, match="'2.5' is not an integer"):
        read_ssp(_ssp(tmp_path, ssd))


def _strip_osp(src, dest):
    """The same SSP without any OSP annotation (what a plain SSP tool writes)."""
    import re

    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w") as zout:
        for name in zin.namelist():
            data = zin.read(name)
            if name == "SystemStructure.ssd":
                data = re.sub(rb"<ssd:Annotations>.*?</ssd:Annotations>", b"", data, flags=re.S)
                assert b"osp:" not in data
            zout.writestr(name, data)
    return dest


def test_a_plain_ssp_runs_on_its_fmus_default_steps_or_on_step(gait, tmp_path, probe_fmu):
    from orchestration.system import Component, Connection, Experiment, System

    plain = read_ssp(_strip_osp(export_ssp(gait, tmp_path / "gait.ssp"), tmp_path / "plain.ssp"))
    steps = {c.name: c.step for c in plain.components}
    assert steps == {c.name: c.step for c in gait.components}  # each FMU's DefaultExperiment step
    assert plain.experiment.base_step == pytest.approx(1e-3)
    a, _ = run_system(gait, signals=["knee.theta"])
    b, _ = run_system(plain, signals=["knee.theta"])
    assert np.array_equal(a.data, b.data)
    # FMUs that give no default step: refused, naming the reader's own argument (the application names its flag:
    # pmexo run --ssp adds --step, tests/test_cli.py); with it, they run
    bare = System("bare", [Component("a", probe_fmu, 2e-3), Component("b", probe_fmu, 5e-3)],
                  [Connection("a.y", "b.u")], Experiment(0.0, 0.1, 1e-3))
    stripped = _strip_osp(export_ssp(bare, tmp_path / "bare.ssp"), tmp_path / "bare-plain.ssp")
    with pytest.raises(SspError, match=r"give one \(read_ssp's step, in seconds\)$"):
        read_ssp(stripped)
    from pmexo_fmu.errors import PmexoError
    from pmexo_fmu.runs.runner import run_ssp as run_ssp_folder

    with pytest.raises(PmexoError, match=r"--step SECONDS on the command line$"):
        run_ssp_folder(str(stripped), str(tmp_path / "out"))
    s = read_ssp(stripped, step=1e-3)
    assert [c.step for c in s.components] == [1e-3, 1e-3] and s.experiment.base_step == 1e-3
    run_system(s)
    # with their hints the base step is the greatest common divisor, not the smallest step
    assert read_ssp(export_ssp(System("h", bare.components, bare.connections, Experiment(0.0, 0.1, 1e-3)),
                               tmp_path / "h.ssp")).experiment.base_step == 1e-3


def test_one_named_parameter_set_carries_every_components_values(fmu_dir, tmp_path):
    """A master that applies only the parameter set it is given by name (SSP variants) gets
    every component's values: each component's set carries the system's name."""
    import xml.etree.ElementTree as ET

    system = scenario_system(build("gait", {"subject": "S3", "human": "obstruct"}, 1.0), str(fmu_dir))
    ssd = zipfile.ZipFile(export_ssp(system, tmp_path / "gait.ssp")).read("SystemStructure.ssd")
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
    applied = {}
    for comp in ET.fromstring(ssd).iterfind(".//ssd:Component", ns):
        for pset in comp.iterfind(".//ssv:ParameterSet", ns):
            if pset.get("name") == "gait":  # what such a master does with --parameterSet gait
                applied[comp.get("name")] = {p.get("name") for p in pset.iterfind(".//ssv:Parameter", ns)}
    for c in system.components:
        assert applied.get(c.name) == set(c.parameters), c.name
    assert "magnitude" in applied["human"] and "J" in applied["knee"] and "p0_schedule" in applied["reference"]


def test_an_ssp_archive_by_another_name_is_read_as_an_archive(gait, tmp_path):
    ssp = export_ssp(gait, tmp_path / "gait.ssp")
    renamed = tmp_path / "gait.zip"
    renamed.write_bytes(ssp.read_bytes() if hasattr(ssp, "read_bytes") else open(ssp, "rb").read())
    back = read_ssp(renamed)
    assert [c.name for c in back.components] == [c.name for c in gait.components]


def test_an_unknown_saturation_in_an_ssp_is_refused_with_the_three_readings(gait, tmp_path):
    """The controller's saturation reading travels in the SSP as a string; an unknown one
    stops the run at the controller's first step with the readings it takes (D25)."""
    from orchestration.errors import CosimError

    src = export_ssp(gait, tmp_path / "gait.ssp")
    back = read_ssp(src)
    assert dict(next(c for c in back.components if c.name == "controller").parameters)["saturation"] == "pressure"
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(bad, "w") as zout:
        for name in zin.namelist():
            data = zin.read(name)
            if name == "SystemStructure.ssd":
                data = data.replace(b'<ssv:String value="pressure"', b'<ssv:String value="clamp"')
                assert b'"clamp"' in data
            zout.writestr(name, data)
    with pytest.raises(CosimError) as info:
        run_system(read_ssp(bad), signals=["knee.theta"])
    text = str(info.value) + " ".join(getattr(info.value, "messages", []))
    assert "saturation" in text and "'pressure'" in text and "'scale'" in text and "'clip'" in text


def _edited(src, dest, old: bytes, new: bytes):
    """The same SSP with the first ``old`` of its SystemStructure.ssd replaced by ``new``."""
    def edit(text):
        assert old.decode() in text, old
        return text.replace(old.decode(), new.decode(), 1)

    return rewritten_ssp(src, dest, edit)


@pytest.mark.parametrize("old, new, match", [
    # a Real where the FMU's variable is an Integer (harmonics), and the other way round
    (b'<ssv:Integer value="6"', b'<ssv:Real value="6.5"',
     r"component 'reference': 'harmonics' = 6\.5 \(float\) is not a value of its type Integer"),
    (b'<ssv:Real value="0.2" />', b'<ssv:String value="0.2" />',
     r"'gait_frequency' = '0\.2' \(str\) is not a value of its type Real"),
    # inside a 64-bit integer, outside the variable's declared range (1 to 24)
    (b'<ssv:Integer value="6"', b'<ssv:Integer value="25"', r"'harmonics' = 25 is above its max 24"),
    # the subject's inertia (S3's) made negative: below the KneeLoad's declared min
    (b'<ssv:Real value="0.7942425393292667" />', b'<ssv:Real value="-0.79" />',
     r"component 'knee': 'J' = -0\.79 is below its min 0\.0"),

    # the heaviest leg the controller's robust gain serves (D27) made negative
    (b'<ssv:Real value="0.8825244036637248" />', b'<ssv:Real value="-0.5" />',
     r"component 'controller': 'J_plant_max' = -0\.5 is below its min 0\.0"),
])
def test_a_parameter_is_checked_against_its_fmu_variables_type_and_range_before_the_run(
        gait, tmp_path, old, new, match):
    """What an SSP sets must be a value of the FMU variable it sets: its FMI type (no coercion)
    and its declared min and max, refused by the system check before any FMU is instantiated."""
    from orchestration.errors import SystemDefinitionError

    src = export_ssp(gait, tmp_path / "gait.ssp")
    bad = _edited(src, tmp_path / "bad.ssp", old, new)
    with pytest.raises(SystemDefinitionError, match=match):
        run_system(read_ssp(bad), signals=["knee.theta"])


@pytest.mark.parametrize("old, new, match", [
    # a connector kind the schema does not define
    (b'kind="output"', b'kind="sideways"',
     r"the system description is not valid SSP 1\.0 \(SystemStructureDescription\.xsd\): line \d+: .*kind.*sideways"),
    # an element an inline parameter set may not hold (checked against the parameter values' schema)
    (b'<ssv:Parameters>', b'<ssv:Parameters><ssv:Bogus/>',
     r"not valid SSP 1\.0 \(SystemStructureParameterValues\.xsd\): line \d+: .*Bogus"),
    # an element the system may not hold
    (b'<ssd:Elements>', b'<ssd:Elements><ssd:Gadget name="g"/>',
     r"\(SystemStructureDescription\.xsd\): line \d+: .*Gadget"),
])
def test_an_ssd_is_checked_against_the_ssp_schemas(gait, tmp_path, old, new, match):
    src = export_ssp(gait, tmp_path / "gait.ssp")
    bad = _edited(src, tmp_path / "bad.ssp", old, new)
    with pytest.raises(SspError, match=match):
        read_ssp(bad)


def test_a_parameter_file_is_checked_against_the_parameter_values_schema(tmp_path):
    ssd = (SSD_HEAD + "<ssd:System name='x'><ssd:Elements><ssd:Component name='a' source='resources/a.fmu'>"
           "<ssd:ParameterBindings><ssd:ParameterBinding source='values.ssv'/></ssd:ParameterBindings>"
           "</ssd:Component></ssd:Elements></ssd:System></ssd:SystemStructureDescription>")
    ssv = ('<?xml version="1.0"?><ssv:ParameterSet version="1.0" name="p" '
           'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"><ssv:Parameters>'
           '<ssv:Parameter name="n"><ssv:Real value="1.5" unit="m" colour="red"/></ssv:Parameter>'
           '</ssv:Parameters></ssv:ParameterSet>')
    with pytest.raises(SspError, match=r"values\.ssv: the parameter file is not valid SSP 1\.0 "
                                       r"\(SystemStructureParameterValues\.xsd\): line 1: .*colour"):
        read_ssp(_ssp(tmp_path, ssd, [("values.ssv", ssv)]))


def test_an_attribute_over_ten_megabytes_is_refused_naming_the_archives_member(gait, tmp_path):
    src = export_ssp(gait, tmp_path / "gait.ssp")
    bad = _edited(src, tmp_path / "bad.ssp", b'<ssd:System name="gait">',
                  b'<ssd:System name="gait" description="' + b"x" * 10_500_000 + b'">')
    with pytest.raises(SspError, match=r"bad\.ssp: member SystemStructure\.ssd: refused by the XML parser's limits"):
        read_ssp(bad)


def test_a_start_value_that_breaks_a_sampled_fmus_period_is_said_with_the_runs_warnings(gait, tmp_path):
    """The controller samples every ``period`` s; its communication step (10 ms) must divide it. A
    period of 12.5 ms still runs (each sample at the first communication point after its instant,
    as the FMU documents) and the FMU's warning reaches the run's warnings, not only its log."""
    system = read_ssp(export_ssp(gait, tmp_path / "gait.ssp"))
    system.experiment.stop = 0.1
    _, warnings = run_system(system, signals=["knee.theta"])
    assert warnings == []
    system.component("controller").parameters["period"] = 0.0125
    _, warnings = run_system(system, signals=["knee.theta"])
    assert [w for w in warnings if "does not divide the sampling period 0.0125 s" in w
            and w.startswith("SlidingModeController 'controller'")] == warnings and len(warnings) == 1


def test_an_ssp_of_another_version_is_read_and_said_to_be_unchecked(gait, tmp_path):
    src = export_ssp(gait, tmp_path / "gait.ssp")
    v11 = _edited(src, tmp_path / "v11.ssp", b'version="1.0" name="gait"', b'version="1.1" name="gait"')
    with pytest.warns(UserWarning, match=r"v11\.ssp: member SystemStructure\.ssd: SSP version '1\.1': "
                                         r"not checked against a schema"):
        back = read_ssp(v11)
    assert [c.name for c in back.components] == [c.name for c in gait.components]


@pytest.mark.parametrize("value", ["-0.01", "0", "0.0"])
def test_a_step_size_hint_that_is_no_step_is_refused_by_name(gait, tmp_path, value):
    src = export_ssp(gait, tmp_path / "gait.ssp")
    bad = _edited(src, tmp_path / "bad.ssp", b'<osp:StepSizeHint value="0.001"',
                  f'<osp:StepSizeHint value="{value}"'.encode())
    with pytest.raises(SspError, match=rf"component '\w+'.*osp:StepSizeHint value='{re.escape(value)}' must be a step > 0 s"):
        read_ssp(bad)


@pytest.mark.parametrize("words, message", [
    (["knee.JJ", "0.7"], r"start value knee\.JJ: 'JJ' is not a parameter or input of knee .*; did you mean 'J'\?"),
    (["kne.J", "0.7"], r"start value kne\.J: no component 'kne' in .*; did you mean 'knee'\?"),
])
def test_a_misspelt_start_value_of_an_ssp_gets_a_did_you_mean(gait, tmp_path, capsys, words, message):
    from pmexo_fmu.interfaces.cli import main

    ssp = export_ssp(gait, tmp_path / "gait.ssp")
    assert main(["run", "--ssp", str(ssp), "--out", str(tmp_path / "run"), "--start-values", *words, "-q"]) == 2
    assert re.search(message, capsys.readouterr().err)
    assert not (tmp_path / "run").exists()  # refused before anything is written


def test_a_misspelt_variable_of_a_system_gets_a_did_you_mean(gait):
    import dataclasses

    from orchestration.errors import SystemDefinitionError
    from orchestration.system import check_system

    knee = next(c for c in gait.components if c.name == "knee")
    bad = dataclasses.replace(gait, components=[dataclasses.replace(c, parameters={**c.parameters, "theta_strat": 0.3})
                                                if c is knee else c for c in gait.components])
    with pytest.raises(SystemDefinitionError, match=r"no variable 'theta_strat' to set .*; did you mean 'theta_start'\?"):
        check_system(bad)
