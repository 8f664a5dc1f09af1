"""Hostile or careless input meets a clear refusal: no link followed, nothing silently taken,
no traceback, every study's record ending as ok, failed or interrupted."""

from __future__ import annotations

import os
import re

import pytest

from pmexo_fmu.interfaces.cli import main
from pmexo_fmu.errors import PmexoError

from helpers import rewritten_archive, rewritten_ssp

RUN = ["run", "gait", "--engine", "monolithic", "--stop-time", "0.2", "--no-figure", "-q"]


@pytest.mark.parametrize("planted", [".pmexo.lock", "results.csv", "summary.json"])
def test_a_link_planted_in_a_run_folder_is_refused_by_name_and_never_followed(tmp_path, capsys, planted):
    victim = tmp_path / "victim.txt"
    victim.write_text("not the run's")
    folder = tmp_path / "run"
    folder.mkdir()
    os.symlink(victim, folder / planted)
    assert main(RUN + ["--out", str(folder), "--overwrite"]) == 2
    err = capsys.readouterr().err
    assert f"{str(folder / planted)!r} is a symbolic link" in err
    assert victim.read_text() == "not the run's" and os.path.islink(folder / planted)


def test_a_link_planted_in_a_study_folder_is_refused_by_name(tmp_path, capsys):
    victim = tmp_path / "victim.txt"
    victim.write_text("not the study's")
    folder = tmp_path / "sweep"
    folder.mkdir()
    os.symlink(victim, folder / ".pmexo.lock")
    assert main(["sweep", "gait", "--grid", "lam=8", "--engine", "monolithic", "--stop-time", "0.2", "-q",
                 "--out", str(folder)]) == 2
    assert "is a symbolic link" in capsys.readouterr().err
    assert victim.read_text() == "not the study's"


@pytest.mark.parametrize("argv, message", [
    (RUN + ["--set", "lam=8", "--set", "lam=9"], "--set lam is given twice ('8', then '9')"),
    (RUN + ["--out", ""], "--out '' names no folder or file"),
    (["reproduce", "--only", ",", "--stop-time", "0.2"], "--only ',' names an empty prefix"),
    (["reproduce", "--only", "fig3,", "--stop-time", "0.2"], "--only 'fig3,' names an empty prefix"),
    (["sweep", "gait", "--grid", "lam=8,9", "--set", "lam=10", "--engine", "monolithic"],
     "lam is given to both the grid (--grid) and the fixed values (--set)"),
    (["sweep", "gait", "--grid", "lam=" + ",".join(map(str, range(1, 501))), "--grid",
      "k1=" + ",".join(map(str, range(1, 301)))], "the grid makes 150000 runs (500 lam x 300 k1), more than the 10000"),
    (["sweep", "gait", "--grid", "lam=8,,9"], "--grid expects KEY=V1,V2,..., got 'lam=8,,9'"),
    (["sweep", "gait", "--engine", "monolithic"], "a sweep needs a grid: give at least one --grid"),
    (["compare", "a", "a", "--out", "fig.xyz"], "cannot write a figure as 'fig.xyz': give it one of the extensions"),
])
def test_an_ambiguous_or_empty_option_is_refused_before_anything_runs(tmp_path, monkeypatch, capsys, argv, message):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert message in capsys.readouterr().err
    assert os.listdir(tmp_path) == []  # nothing ran, nothing was written


@pytest.mark.parametrize("content, message", [
    ("", "not a results.csv"),
    ("time,knee.theta\n0,1,2\n", "rows of 3 values under a header of 2 columns"),
    ("time,knee.theta\n0,x\n", "a row is not 2 numbers"),
])
def test_a_broken_results_csv_is_refused_by_name(tmp_path, capsys, content, message):
    good = tmp_path / "good"
    assert main(RUN + ["--out", str(good)]) == 0
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "results.csv").write_text(content)
    assert main(["compare", str(good), str(bad), "-q"]) == 2
    err = capsys.readouterr().err
    assert f"{bad / 'results.csv'}: {message}" in err and "Traceback" not in err
    import pmexo_fmu as pm

    with pytest.raises(PmexoError, match=message):
        pm.load(str(bad))


@pytest.mark.parametrize("kwargs, message", [
    ({"set": {"lam": True}}, "parameter 'lam' expects float, got True"),
    ({"set": {"harmonics": 6.5}}, "parameter 'harmonics' expects int, got 6.5"),
    ({"set": {"subject": ["S1"]}}, "parameter 'subject' expects text, got ['S1']"),
    ({"set": "lam=8"}, "set= takes a mapping (dict) of parameter names to values, not 'lam=8' (str)"),
    ({"steps": 0.001}, "steps= takes a pmexo_fmu.engines.cosim.StepSizes"),
    ({"stop_time": "5"}, "stop_time= takes a number, not '5' (str)"),
    ({"figure": 1, "out": "x"}, "figure= takes True or False, not 1 (int)"),
])
def test_the_api_refuses_a_value_of_the_wrong_type_by_name(tmp_path, monkeypatch, kwargs, message):
    import pmexo_fmu as pm

    monkeypatch.chdir(tmp_path)
    with pytest.raises(PmexoError) as info:
        pm.run("gait", **{"stop_time": 0.05, **kwargs})
    assert message in str(info.value)
    assert os.listdir(tmp_path) == []


def test_a_whole_number_given_as_a_float_is_still_an_integer():
    import pmexo_fmu as pm

    r = pm.run("gait", set={"harmonics": 6.0, "lam": 8}, stop_time=0.05, engine="monolithic")
    assert r.summary["parameters"]["harmonics"] == 6 and isinstance(r.summary["parameters"]["harmonics"], int)


def test_column_names_with_commas_or_quotes_are_written_quoted_and_read_back(tmp_path):
    from pmexo_fmu.runs.results import CsvRecorder, read_results

    names = ("time", "valve,left.mdot", 'knee "right".theta', "plain.x")
    path = str(tmp_path / "results.csv")
    with CsvRecorder(path, names) as rec:
        rec([0.0, 1.0, 2.0, 3.0])
        rec([0.1, 4.0, 5.0, 6.0])
    columns, data = read_results(path)
    assert columns == names and data.tolist() == [[0.0, 1.0, 2.0, 3.0], [0.1, 4.0, 5.0, 6.0]]


@pytest.fixture(scope="module")
def gait_ssp(tmp_path_factory, fmu_dir):
    path = tmp_path_factory.mktemp("ssp") / "gait.ssp"
    assert main(["export-ssp", "gait", "--out", str(path), "--fmu-dir", str(fmu_dir), "-q"]) == 0
    return path


def _ssp_refused(path, capsys, message):
    assert main(["run", "--ssp", str(path), "--stop-time", "0.02", "-q", "--no-figure", "--out",
                 str(path) + "-run"]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err, err
    assert not os.path.exists(str(path) + "-run")


def test_a_corrupt_ssp_member_is_a_clear_error(gait_ssp, tmp_path, capsys):
    import zipfile

    bad = tmp_path / "bad.ssp"
    data = bytearray(gait_ssp.read_bytes())
    with zipfile.ZipFile(gait_ssp) as z:
        info = z.getinfo("SystemStructure.ssd")
    data[info.header_offset + 30 + len(info.filename) + len(info.extra) + 40] ^= 0xFF
    bad.write_bytes(bytes(data))
    _ssp_refused(bad, capsys, "member 'SystemStructure.ssd' cannot be extracted")


def test_an_ssp_that_is_not_a_regular_file_is_refused_by_name(gait_ssp, tmp_path, capsys):
    link = tmp_path / "link.ssp"
    os.symlink(gait_ssp, link)
    _ssp_refused(link, capsys, f"{link}: the SSP is a symbolic link")
    fifo = tmp_path / "fifo.ssp"
    os.mkfifo(fifo)
    _ssp_refused(fifo, capsys, f"{fifo}: the SSP is not a regular file")
    _ssp_refused("/dev/zero", capsys, "/dev/zero: the SSP is not a regular file")


@pytest.mark.parametrize("case, message", [
    ("members", "10001 members, more than 10000; refused"),
    ("bomb", "member 'resources/zeros.bin' expands"),
    ("integer", "is outside an FMI Integer's range"),
    ("boolean", "'maybe' is not a Boolean"),
    ("start", "DefaultExperiment startTime=-1.0, stopTime=30.0: the start must be >= 0"),
    ("stop", "DefaultExperiment startTime=5.0, stopTime=2.0"),
])
def test_an_ssp_beyond_the_limits_or_types_of_the_standards_is_refused(gait_ssp, tmp_path, capsys, case, message):
    edit, extra = None, ()
    if case == "members":
        extra = [(f"resources/x{i}.txt", b"") for i in range(10001 - 9)]  # beside the SSD and 8 FMUs
    elif case == "bomb":
        extra = [("resources/zeros.bin", bytes(50 * 2 ** 20))]
    elif case == "integer":
        edit = lambda t: t.replace('<ssv:Integer value="6" />', '<ssv:Integer value="4294967302" />', 1)
    elif case == "boolean":
        edit = lambda t: t.replace('<ssv:Boolean value="false" />', '<ssv:Boolean value="maybe" />', 1)
    elif case == "start":
        edit = lambda t: t.replace('startTime="0.0"', 'startTime="-1.0"', 1)
    else:
        edit = lambda t: t.replace('startTime="0.0"', 'startTime="5.0"', 1).replace('stopTime="30.0"',
                                                                                   'stopTime="2.0"', 1)
    bad = rewritten_ssp(gait_ssp, tmp_path / f"{case}.ssp", edit, extra)
    _ssp_refused(bad, capsys, message)


@pytest.mark.parametrize("setting, message", [
    ("lam=1e300", "parameter 'lam' = 1e+300 1/s is not below the controller's Nyquist frequency"),
    ("gait_frequency_hz=1e6", "parameter 'gait_frequency_hz' = 1e+06 Hz with 'harmonics' = 6"),
    ("controller_rate_hz=1e9", "parameter 'controller_rate_hz' = 1e+09 Hz must divide the 1000 Hz sensing rate"),
    ("controller_rate_hz=1500", "parameter 'controller_rate_hz' = 1500 Hz must divide"),
    ("pressure_noise_kpa=1e300", "parameter 'pressure_noise_kpa' = 1e+300 must be below 'supply_kpa'"),
    ("angle_quantum_deg=1e300", "parameter 'angle_quantum_deg' = 1e+300 must be below 360 deg"),
    ("p0_ramp_s=1e300", "parameter 'p0_ramp_s' = 1e+300 is invalid"),
    ("supply_kpa=1e-3", "parameter 'supply_kpa' = 0.001 kPa"),
])
def test_a_value_far_beyond_its_meaning_is_refused_naming_the_parameter(tmp_path, capsys, setting, message):
    assert main(RUN + ["--set", setting, "--out", str(tmp_path / "r")]) == 2
    assert message in capsys.readouterr().err
    assert not os.path.exists(tmp_path / "r")


def test_a_legal_extreme_still_runs(tmp_path):
    # a huge robust gain and a vanishing boundary layer: a bang-bang controller the valves saturate
    assert main(RUN + ["--set", "k1=1e300", "--set", "phi1=1e-300", "--out", str(tmp_path / "r")]) == 0


@pytest.mark.parametrize("case, message", [
    ("members", "10001 members, more than 10000"),
    ("bomb", "member 'binaries/zeros.bin' expands"),
    ("not a zip", "not a readable FMU (zip) archive"),
    ("link", "an FMU must be a regular file"),
])
def test_an_fmu_whose_extraction_would_exhaust_the_machine_is_refused_before_it(tmp_path, case, message):
    import zipfile

    from orchestration.errors import OrchestrationError
    from orchestration.fmi import unzipped

    path = tmp_path / "x.fmu"
    if case == "members":
        with zipfile.ZipFile(path, "w") as z:
            for i in range(10001):
                z.writestr(f"resources/{i}.txt", b"")
    elif case == "bomb":
        with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", b"<fmiModelDescription/>")
            z.writestr("binaries/zeros.bin", bytes(50 * 2 ** 20))
    elif case == "not a zip":
        path.write_text("hello")
    else:
        (tmp_path / "real.fmu").write_text("hello")
        os.symlink(tmp_path / "real.fmu", path)
    with pytest.raises(OrchestrationError, match=re.escape(message)):
        unzipped(str(path))
    assert not list(tmp_path.glob("**/zeros.bin"))


def test_the_fmu_pages_tool_answers_help_and_writes_nothing(tmp_path, monkeypatch, capsys):
    from pmexo_fmu.docgen import fmu_pages as fmu_docs

    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as info:
        fmu_docs.main(["--help"])
    assert info.value.code == 0 and "usage: python -m pmexo_fmu.docgen.fmu_pages" in capsys.readouterr().out
    assert os.listdir(tmp_path) == []  # no folder named --help


def _fmu_with_member(tmp_path, member):
    import zipfile as zf
    bad = tmp_path / "bad.fmu"
    with zf.ZipFile(bad, "w") as z:
        z.writestr("modelDescription.xml", "<fmiModelDescription/>")
        z.writestr(member, "x")
    return bad


@pytest.mark.parametrize("member", ["/etc/evil", "resources/../../evil", "C:/evil"])
def test_an_fmu_member_outside_the_archive_is_refused_by_name_before_extraction(tmp_path, member):
    from orchestration.errors import OrchestrationError
    from orchestration.fmi import check_archive

    bad = _fmu_with_member(tmp_path, member)
    with pytest.raises(OrchestrationError, match=r"member .* has a path outside the archive's folder"):
        check_archive(str(bad))


def test_an_fmu_that_cannot_be_extracted_names_the_fmu_and_the_folder(tmp_path, monkeypatch):
    import errno

    import orchestration.fmi as fmi
    from orchestration.errors import OrchestrationError

    fmu = _fmu_with_member(tmp_path, "resources/a.txt")

    def full(path, unzipdir=None):
        raise OSError(errno.EFBIG, "File too large", os.path.join(unzipdir, "resources", "a.txt"))

    monkeypatch.setattr(fmi, "extract", full)
    with pytest.raises(OrchestrationError, match=r"bad\.fmu: cannot extract it into .*: File too large \(.*a\.txt\)"):
        fmi.unzipped(str(fmu))


def test_an_instantiation_the_fmu_refuses_says_the_fmus_reason(fmu_dir, tmp_path):
    """A GUID that is not the FMU's: fmpy says only that instantiation failed; the error carries
    what the FMU logged."""
    from orchestration.errors import OrchestrationError
    from orchestration.fmi import FmuInstance

    bad = rewritten_archive(fmu_dir / "SlidingModeControllerC.fmu", tmp_path / "SlidingModeControllerC.fmu",
                            "modelDescription.xml",
                            lambda d: re.sub(rb'guid="[^"]*"', b'guid="{00000000-0000-0000-0000-000000000000}"', d))
    with pytest.raises(OrchestrationError, match=r"could not instantiate .*; the FMU said: .*fmi2Instantiate with GUID "
                                                 r"\{00000000-0000-0000-0000-000000000000\}, but this FMU's is"):
        FmuInstance(str(bad), "guid")
