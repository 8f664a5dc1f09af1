"""The loop table (loop.LOOP) is consistent with the FMUs it names, and what derives from
it (the systems, the columns, the pages) follows the optional stage without naming it."""

import ast
import importlib
import inspect

import pytest

from pmexo_fmu.system import loop
from pmexo_fmu.engines.cosim import scenario_system
from pmexo_fmu.errors import PmexoError
from pmexo_fmu.build.fmu_set import NATIVE_FMUS
from pmexo_fmu.components import FMU_CLASSES, fmu_class
from pmexo_fmu.components.shared.stage import DTHETA_LIMIT, THETA_LIMIT
from pmexo_fmu.system.scenarios import build
from pmexo_fmu.system.loop import LOOP, PHASES


@pytest.mark.parametrize("row", LOOP, ids=lambda r: r.instance)
def test_each_row_names_real_ports(row):
    assert row.phase in PHASES and (row.law is not None) == (row.phase == "supervise")
    outputs = {p.name for p in row.ports() if p.causality == "output"}
    assert set(row.signals) <= outputs, (row.model, set(row.signals) - outputs)
    assert set(row.models) <= set(FMU_CLASSES) | set(NATIVE_FMUS), row.models
    for target, source in row.wiring.items():
        t_comp, _, t_var = target.partition(".")
        s_comp, _, s_var = source.partition(".")
        t_ports = {p.name: p.causality for p in loop.stage(t_comp).ports()}
        s_ports = {p.name: p.causality for p in loop.stage(s_comp).ports()}
        assert t_ports.get(t_var) == "input" and s_ports.get(s_var) == "output", (target, source)


def test_every_fmu_has_its_page_from_a_row():
    from pmexo_fmu.docgen.fmu_pages import page

    for name in (*FMU_CLASSES, *NATIVE_FMUS):
        assert page(name).equations and page(name).reference["outputs"]


def test_the_optional_stage_follows_from_the_setup():
    on, off = build("assist", {}, 1.0), build("assist", {"assessment": "off"}, 1.0)
    names_on = [c.name for c in scenario_system(on, "fmus").components]
    names_off = [c.name for c in scenario_system(off, "fmus").components]
    assert names_on == names_off + ["assessment"]
    assert loop.columns_for(on) == loop.columns_for(off) + loop.optional_columns()
    assert loop.p0_column(loop.columns_for(on)) == "assessment.P0_ref"
    assert loop.p0_column(loop.columns_for(off)) == "reference.P0_ref"
    wires_on = {(c.source, c.target) for c in scenario_system(on, "fmus").connections}
    assert ("assessment.P0_ref", "controller.P0_ref") in wires_on and \
        ("reference.P0_ref", "controller.P0_ref") not in wires_on


def test_a_row_may_name_alternative_models_and_a_system_chooses_among_them():
    setup = build("gait", {}, 1.0)
    assert loop.stage("controller").models == ("SlidingModeController", "SlidingModeControllerC")
    assert scenario_system(setup, "fmus").component("controller").fmu.endswith("SlidingModeController.fmu")
    # the scenario parameter chooses through the row, and a system may ask for another of its models
    c = build("gait", {"controller": "c"}, 1.0)
    assert scenario_system(c, "fmus").component("controller").fmu.endswith("SlidingModeControllerC.fmu")
    system = scenario_system(setup, "fmus", models={"controller": "SlidingModeControllerC"})
    assert system.component("controller").fmu.endswith("SlidingModeControllerC.fmu")
    assert [(w.source, w.target) for w in system.connections] == \
        [(w.source, w.target) for w in scenario_system(setup, "fmus").connections]
    with pytest.raises(PmexoError, match=r"controller is one of \['SlidingModeController', 'SlidingModeControllerC'\], "
                                         r"not 'Other'"):
        scenario_system(setup, "fmus", models={"controller": "Other"})
    with pytest.raises(PmexoError, match="no stage 'assessment' in this loop"):
        scenario_system(setup, "fmus", models={"assessment": "GaitAssessment"})


def test_scenarios_never_branch_on_a_scenarios_name():
    scenarios = importlib.import_module("pmexo_fmu.system.scenarios")  # pmexo_fmu.system.scenarios is also the API's function
    tree = ast.parse(inspect.getsource(scenarios))
    names = set(scenarios.SCENARIOS)
    for node in ast.walk(tree):
        if isinstance(node, ast.Compare):
            consts = [n.value for n in ast.walk(node) if isinstance(n, ast.Constant)]
            assert not names & set(c for c in consts if isinstance(c, str)), ast.unparse(node)


def test_every_knee_angle_and_velocity_port_has_the_stages_range():
    seen = 0
    for name in FMU_CLASSES:
        for p in fmu_class(name).PORTS:
            if p.causality == "input" and p.name in ("theta", "dtheta"):
                limit = THETA_LIMIT if p.name == "theta" else DTHETA_LIMIT
                assert (p.min, p.max) == (-limit, limit), (name, p.name)
                seen += 1
    assert seen == 9  # MusclePressure, MuscleForce, the controller and Sensors: both; GaitAssessment: theta
