"""Scenario expansion and the refusal of bad parameters."""


import pytest

from pmexo_fmu.errors import ScenarioError
from pmexo_fmu.components.shared.plant import plant_signals
from pmexo_fmu.components.human_torque.model import SUBJECTS, leg_segment
from pmexo_fmu.system.scenarios import SCENARIOS, build, describe, resolve


def test_gait_is_fig3():
    s = build("gait")
    assert s.schedule.levels == ((0.0, 200e3), (10.0, 320e3), (20.0, 360e3))
    assert s.reference.frequency == 0.2 and s.stop_time == 30.0
    leg = leg_segment(SUBJECTS["fig3"])
    assert s.plant.load.J == pytest.approx(0.2 + leg.inertia)
    assert s.plant.load.G == pytest.approx(20.0 + leg.gravity_torque)
    # the controller keeps TABLE I's model (D17)
    assert (s.controller.model.load.J, s.controller.model.load.G) == (0.2, 20.0)
    assert s.human.mode == "relaxed" and s.controller.period == 0.01


def test_compliance_and_bandwidth_parameters():
    c = build("compliance", {"subject": "S5", "p0_kpa": "180", "human": "obstruct"})
    assert c.schedule.levels == ((0.0, 180e3),)
    assert c.human.mode == "obstruct" and (c.human.start, c.human.end) == (0.60, 0.72)
    assert c.plant.load.J == pytest.approx(0.2 + leg_segment(SUBJECTS["S5"]).inertia)
    assert c.stop_time == pytest.approx(15.0) and c.metrics_start == pytest.approx(5.0)
    b = build("bandwidth", {"gait_frequency_hz": 0.5})
    assert b.reference.frequency == 0.5 and b.human.frequency == 0.5
    assert b.stop_time == pytest.approx(6.0) and b.metrics_start == pytest.approx(2.0)


def test_options_reach_plant_and_controller():
    s = build("gait", {"valve": "deadband", "k_switch": "continuous", "supply_kpa": 500, "acceleration": "measured"})
    assert s.plant.valve.model == "deadband" and s.controller.model.valve.model == "ideal"
    assert s.plant.force.k_switch == s.controller.model.force.k_switch == "continuous"
    assert s.plant.valve.P_s == s.controller.model.valve.P_s == 500e3
    assert s.controller.acceleration == "measured"
    assert build("gait", {"subject": "none"}).plant.load.J == 0.2


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_start_is_on_the_reference_in_torque_balance(name):
    s = build(name)
    r = s.reference(0.0)
    x = s.initial_state
    assert (x.theta, x.dtheta) == (r.theta, r.dtheta)
    assert 0.5 * (x.P_F + x.P_E) == pytest.approx(s.schedule(0.0)[0])
    acc = plant_signals(x, 0.0, 0.0, 0.0, s.initial_modes, s.plant).ddtheta
    assert acc == pytest.approx(r.ddtheta, abs=1e-6)


@pytest.mark.parametrize("name, overrides, stop, match", [
    ("walk", {}, None, "unknown scenario 'walk'"),
    ("gait", {"p0_kpa": "300"}, None, "has no parameter 'p0_kpa'"),
    ("gait", {"lam": "fast"}, None, "'lam' expects float"),
    ("gait", {"subject": "S9"}, None, "'subject' = 'S9' is not one of"),
    ("gait", {"p0_schedule_kpa": "0:200,5:700"}, None,
     "700 kPa .*p0_schedule_kpa.* not below the supply pressure, parameter .supply_kpa. = 606 kPa"),
    ("compliance", {"p0_kpa": "650"}, None, "650 kPa .* not below the supply"),
    ("gait", {"p0_schedule_kpa": "0:200,x"}, None, "p0_schedule_kpa: PressureSchedule.levels = 'x' is invalid: must be TIME_S:PRESSURE"),
    ("gait", {"gait_frequency_hz": "-0.2"}, None, "'gait_frequency_hz' = -0.2 must be > 0"),
    ("gait", {"lam": "-8"}, None, r"ControllerParams.lam = -8.0 is invalid"),
    ("gait", {"lam": "nan"}, None, "'lam' = nan must be finite"),
    ("gait", {}, -1.0, "stop time -1.0 s must be > 0"),
    ("compliance", {"obstruct_end": "0.5"}, None, "HumanTorque.end"),
])
def test_bad_scenario_input_is_refused_with_its_name(name, overrides, stop, match):
    with pytest.raises(ScenarioError, match=match):
        build(name, overrides, stop)


def test_describe_lists_every_parameter():
    text = describe("compliance")
    for key in resolve("compliance"):
        assert key in text
    assert "'S1'" in text  # the scenario's own default subject


def test_an_unknown_saturation_reading_is_refused_by_name():
    with pytest.raises(ScenarioError, match=r"'saturation' = 'clamp' is not one of \['pressure', 'scale', 'clip'\]"):
        build("gait", {"saturation": "clamp"})
    assert build("gait").controller.saturation == "pressure"
    assert build("gait", {"saturation": "clip"}).controller.saturation == "clip"
