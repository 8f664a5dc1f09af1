"""The monolithic engine's plant, assembled from the loop's rows (pmexo_fmu.system.assembly), and the one
shared integrator (pmexo_fmu.components.shared.integrate.solve_rk4)."""

import dataclasses
import math
import random

import pytest

from orchestration.errors import SimulationError
from pmexo_fmu.system.assembly import AssembledPlant, Dynamics
from pmexo_fmu.errors import PmexoError
from pmexo_fmu.system.loop import COLUMN_ORDER, Stage, connections, stages_for
from pmexo_fmu.components.shared.integrate import rk4, solve_rk4
from pmexo_fmu.components.shared.plant import PlantState, plant_signals
from pmexo_fmu.system.scenarios import build


def _plant(setup):
    stages = stages_for(setup)
    return AssembledPlant(stages, connections(stages), setup, COLUMN_ORDER)


def test_the_plant_is_the_four_stages_in_series_with_named_states():
    setup = build("gait")
    plant = _plant(setup)
    assert plant.state_names == ("knee.theta", "knee.dtheta", "muscle_pressure.P_F", "muscle_pressure.P_E")
    assert set(plant.external) == {"controller.A_F", "controller.A_E", "human.tau_h"}
    assert plant.held_columns == ("controller.A_F", "controller.A_E")  # the human's torque is a signal of time
    assert plant.y0 == tuple(setup.initial_state)
    assert plant.atol == (1e-12, 1e-10, 1e-4, 1e-4)


@pytest.mark.parametrize("seed", range(3))
def test_the_assembled_plant_equals_the_model_chained_by_hand(seed):
    """Against model.plant.plant_signals, the four stages in series written out: bit for bit, at
    random states, commands, human torques and hysteresis modes."""
    rng = random.Random(seed)
    setup = build("gait", {"human": "obstruct"})
    for _ in range(200):
        modes = (rng.random() < 0.5, rng.random() < 0.5)
        setup = dataclasses.replace(setup, initial_modes=modes)
        plant = _plant(setup)
        x = PlantState(rng.uniform(0.0, 1.2), rng.uniform(-5, 5), rng.uniform(0, 6e5), rng.uniform(0, 6e5))
        # a closed valve (no flow) keeps the last hysteresis mode: then the modes decide the force
        A_F, A_E = (0.0 if rng.random() < 0.3 else rng.uniform(-3e-5, 3e-5) for _ in range(2))
        t = rng.uniform(0.0, 10.0)
        tau_h = setup.human(t)
        plant.hold({"controller.A_F": A_F, "controller.A_E": A_E})
        v = plant.values(t, x)
        s = plant_signals(x, A_F, A_E, tau_h, modes, setup.plant)
        assert (v["valve.mdot_F"], v["valve.mdot_E"], v["muscle_force.F_F"], v["muscle_force.F_E"],
                v["muscle_force.tau"], v["knee.ddtheta"], v["knee.tau_stop"], v["human.tau_h"]) == \
               (s.mdot_F, s.mdot_E, s.L_F, s.L_E, s.tau, s.ddtheta, s.tau_stop, tau_h)
        assert plant.derivative(t, x) == [x.dtheta, s.ddtheta, s.dP_F, s.dP_E]
        plant.commit(t, x)  # the hysteresis modes follow the flows, as the chained model's
        assert plant.discrete["muscle_force"] == (s.inflating_F, s.inflating_E)
        assert plant.reader(("knee.ddtheta_meas", "muscle_pressure.P_E"))(t, x) == (s.ddtheta, x.P_E)


def _row(name, dyn, **kw):
    return Stage(name, ("KneeLoad",), "mechanics", lambda s, st: {}, {}, None, dynamics=dyn, **kw)


def test_an_algebraic_loop_between_rows_is_refused():
    a = Dynamics(("y",), ("x",), lambda s: None, lambda x, u, p, d: (u[0],))
    b = Dynamics(("x",), ("y",), lambda s: None, lambda x, u, p, d: (u[0],))
    with pytest.raises(PmexoError, match="algebraic loop through a, b"):
        AssembledPlant([_row("a", a), _row("b", b)], [("a.x", "b.x"), ("b.y", "a.y")], None)


def test_an_unconnected_plant_input_is_refused():
    a = Dynamics(("y",), ("x",), lambda s: None, lambda x, u, p, d: (u[0],))
    with pytest.raises(PmexoError, match=r"input a\.y of the plant is not connected"):
        AssembledPlant([_row("a", a)], [], None)


def test_a_derivative_must_name_the_rows_own_signals():
    a = Dynamics((), ("v",), lambda s: None, lambda x, u, p, d: (1.0,), states=("x",), start=lambda s: (0.0,),
                 derivative=("w",))
    with pytest.raises(PmexoError, match=r"plant row 'a': its derivative \('w',\) must name"):
        AssembledPlant([_row("a", a)], [], None)


def test_an_input_signal_that_is_not_finite_is_named_at_its_instant():
    src = Stage("src", ("HumanTorque",), "mechanics", lambda s, st: {}, {}, lambda q: {},
                signal=lambda s: lambda t: {"f": math.nan if t > 0.25 else 1.0})
    a = Dynamics(("f",), ("v",), lambda s: None, lambda x, u, p, d: (u[0],), states=("x",), start=lambda s: (0.0,),
                 derivative=("v",))
    plant = AssembledPlant([src, _row("a", a)], [("src.f", "a.f")], None)
    # one state whose derivative is the source's output: x' = f
    assert plant.derivative(0.1, (0.0,)) == [1.0]
    with pytest.raises(SimulationError, match=r"src\.f = nan at t = 0\.3 s: input is not finite"):
        plant.derivative(0.3, (0.0,))


def test_the_shared_integrator_reports_as_scipys_solvers_do():
    ok = solve_rk4(lambda t, y: (y[1], -y[0]), 0.0, [1.0, 0.0], 1.0, 100, ("x", "v"))
    assert ok.success and ok.status == 0 and ok.t == 1.0
    assert ok.y[0] == pytest.approx(math.cos(1.0), abs=1e-9) and ok.y[1] == pytest.approx(-math.sin(1.0), abs=1e-9)
    bad = solve_rk4(lambda t, y: (y[0] * 1e300, 0.0, 0.0), 0.0, [1e10, 0.0, 0.0], 1.0, 10, ("a", "b", "c"))
    assert (bad.success, bad.status, bad.variable, bad.value) == (False, -1, "a", math.inf)
    assert bad.message == "a = inf became non-finite during the step"


def test_the_integrator_commits_after_each_step_at_its_end():
    ends = []
    solve_rk4(lambda t, y: (1.0, 1.0, 1.0), 0.5, [0.0, 0.0, 0.0], 0.25, 5, on_step=lambda t, y: ends.append(t))
    assert ends == [0.5 + j * 0.05 for j in range(1, 6)]


def test_one_integrator_for_any_number_of_states_gives_the_same_bits():
    """The loop written out for 2 states (the stage FMUs) and for 4 (the plant) is the same RK4:
    the two decoupled halves of a 4-state system step exactly as two 2-state systems."""
    f2 = lambda t, y: (y[1], -math.sin(y[0]) + 0.1 * t)  # noqa: E731
    f4 = lambda t, y: f2(t, y[:2]) + f2(t, y[2:])  # noqa: E731
    two = rk4(f2, [0.3, 0.0], 0.0, 1.0, 50)
    four = rk4(f4, [0.3, 0.0, 0.3, 0.0], 0.0, 1.0, 50)
    one = rk4(lambda t, y: (y[0],), [1.0], 0.0, 1.0, 50)
    assert four == two + two and one[0] == pytest.approx(math.e, rel=1e-8)
