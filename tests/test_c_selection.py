"""The controller chosen per system: ``controller=c`` puts SlidingModeControllerC in the loop,
from the command line, an exported SSP and the Python API; what does not apply is refused."""

import zipfile

import numpy as np
import pytest

import pmexo_fmu as pm
from orchestration.ssp import read_ssp
from pmexo_fmu.interfaces.cli import main
from pmexo_fmu.system.controller_fmus import reference_setup
from pmexo_fmu.engines.cosim import run_cosim, scenario_system
from pmexo_fmu.errors import ScenarioError
from pmexo_fmu.engines.monolithic import run_monolithic
from pmexo_fmu.system.scenarios import build


def test_an_unknown_controller_is_refused_with_the_choices():
    with pytest.raises(ScenarioError, match=r"parameter 'controller' = 'java' is not one of \['python', 'c'\]"):
        build("gait", {"controller": "java"})


def test_the_monolithic_engine_refuses_the_c_controller_by_name():
    with pytest.raises(ScenarioError, match=r"controller = 'c' selects an FMU \(SlidingModeControllerC\), which only "
                                            r"the co-simulation engine runs"):
        run_monolithic(build("gait", {"controller": "c"}, 0.1))


def test_an_exported_ssp_carries_the_chosen_controller(fmu_dir, c_binary, tmp_path, capsys):
    out = tmp_path / "gait-c.ssp"
    assert main(["export-ssp", "gait", "--set", "controller=c", "--stop-time", "1", "--fmu-dir", str(fmu_dir),
                 "--out", str(out)]) == 0
    names = set(zipfile.ZipFile(out).namelist())
    assert "resources/SlidingModeControllerC.fmu" in names and "resources/SlidingModeController.fmu" not in names
    system = read_ssp(out)
    assert system.component("controller").fmu.endswith("SlidingModeControllerC.fmu")
    r = pm.run_ssp(str(out))
    ref = run_cosim(build("gait", {"controller": "c"}, 1.0), str(fmu_dir), build=False)
    np.testing.assert_allclose(r.get("knee.theta"), ref["knee.theta"], rtol=0, atol=1e-12)


def test_the_python_api_runs_either_controller(fmu_dir, c_binary):
    runs = {k: pm.run("compliance", set={"controller": k, "cycles": 1, "settle_cycles": 0}, fmu_dir=str(fmu_dir),
                      figure=False) for k in ("python", "c")}
    assert runs["c"].summary["parameters"]["controller"] == "c"  # recorded with the run
    np.testing.assert_allclose(runs["c"].get("controller.U_F"), runs["python"].get("controller.U_F"), rtol=1e-9,
                               atol=1e-12)
    assert np.ptp(runs["c"].get("knee.theta")) > 0.5
    systems = {k: scenario_system(build("compliance", {"controller": k}), str(fmu_dir)) for k in ("python", "c")}
    # the same wiring and parameter values: only the controller's FMU differs
    assert systems["c"].connections == systems["python"].connections
    for a, b in zip(systems["c"].components, systems["python"].components):
        assert a.parameters == b.parameters and (a.fmu == b.fmu) == (a.name != "controller")


def test_the_monolithic_reference_of_a_c_controller_run_is_the_python_law():
    setup = build("gait", {"controller": "c"}, 0.5)
    ref = reference_setup(setup)
    assert ref.values["controller"] == "python" and setup.values["controller"] == "c"
    assert {k: v for k, v in ref.values.items() if k != "controller"} == \
        {k: v for k, v in setup.values.items() if k != "controller"}
    assert ref.controller == setup.controller and reference_setup(ref) is ref
    run_monolithic(ref)  # runs; the setup itself is refused (above)


def test_libcosim_runs_the_c_controller_as_this_master_does(fmu_dir, c_binary, tmp_path):
    """The cross-check with controller=c: libcosim runs the exported system with the C
    controller, and this master's Jacobi mode gives its trajectory to rounding."""
    pytest.importorskip("libcosimpy")
    from pmexo_fmu.studies.crosscheck import crosscheck

    r = crosscheck("gait", str(tmp_path), {"controller": "c"}, stop_time=1.0, fmu_dir=str(fmu_dir), figure=False)
    assert "resources/SlidingModeControllerC.fmu" in zipfile.ZipFile(r["ssp"]).namelist()
    assert r["knee_angle"]["jacobi_vs_libcosim_max_rad"] <= 1e-9
    assert r["knee_angle"]["gauss_seidel_vs_monolithic"]["rms_deg"] < 0.05
