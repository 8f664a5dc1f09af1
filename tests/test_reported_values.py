"""What the command and the docs say of a run is what the run did."""

import json
import os
import re

import pytest

from pmexo_fmu.interfaces.cli import main

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_the_summary_gives_the_stop_time_the_run_used(tmp_path, capsys):
    assert main(["run", "gait", "--engine", "monolithic", "--stop-time", "0.5", "--no-figure",
                 "--out", str(tmp_path / "r"), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["stop_time_s"] == 0.5 and s["parameters"]["stop_time_s"] == 0.5  # not the scenario's 30


def test_converge_says_when_no_step_is_within_the_tolerance():
    from pmexo_fmu.studies.converge import within_text

    assert within_text(None, 0.1) == "no step within 0.1 deg"
    assert within_text(0.5, 0.1) == "largest step within 0.1 deg: 0.5 ms"


def test_a_shortened_reproduce_still_measures_every_run():
    from pmexo_fmu.studies.paper import experiments
    from pmexo_fmu.system.scenarios import build

    tasks = experiments(5.0)  # the help's quick look
    setups = [build(t.scenario, t.overrides, t.stop_time) for t in tasks]  # none refused on settle_cycles
    assert all(s.stop_time == 5.0 and s.stop_time - s.metrics_start >= 2.5 for s in setups)
    full = {t.name: t for t in experiments()}
    assert full["fig4-S1-360-relaxed"].overrides.get("settle_cycles") is None  # unshortened: the scenario's


def test_fmus_readme_lists_every_fmu():
    from pmexo_fmu.components import FMU_CLASSES

    text = open(os.path.join(ROOT, "fmus", "README.md")).read()
    assert set(re.findall(r"`(\w+)\.fmu`", text)) == set(FMU_CLASSES)


def test_the_start_values_example_of_the_help_names_real_parameters(fmu_dir):
    from orchestration.system import describe_fmu

    from pmexo_fmu.system.loop import COMPONENTS

    from pmexo_fmu.interfaces.cli import parser

    run = parser()._subparsers._group_actions[0].choices["run"]
    help_text = next(a.help for a in run._actions if "--start-values" in a.option_strings)
    words = help_text.split("e.g. --start-values ", 1)[1].split()
    pairs = list(zip(words[::2], words[1::2]))
    assert pairs
    for name, value in pairs:
        comp, _, var = name.partition(".")
        info = describe_fmu(str(fmu_dir / f"{COMPONENTS[comp]}.fmu")).get(var)
        assert info is not None and info.causality == "parameter", name
        float(value)
