"""The master's algorithms against mock slaves (no FMU), as libcosim tests its own:
what each component sees, at which instant, and in which order the calls come."""

import math

import pytest
from helpers import MockModel, mock_backend

from orchestration.master import ALGORITHMS, Algorithm, Execution, GaussSeidel, Manipulator, Observer
from orchestration.system import Component, Connection, Experiment, System


class Clock(MockModel):
    """y is the time at the end of its last step (a state: no input)."""

    variables = {"y": ("output", "Real", 0.0, [])}

    def step(self, t, h):
        super().step(t, h)
        self.v["y"] = t + h


class Gain(MockModel):
    """y = 2 u at the same instant (direct feedthrough, declared)."""

    variables = {"u": ("input", "Real", 0.0, None), "y": ("output", "Real", 0.0, ["u"])}

    def refresh(self):
        self.v["y"] = 2.0 * self.v["u"]


class Sum(MockModel):
    """x accumulates the input it holds over each step (a state: no feedthrough)."""

    variables = {"u": ("input", "Real", 0.0, None), "x": ("output", "Real", 0.0, [])}

    def step(self, t, h):
        super().step(t, h)
        self.v["x"] += self.v["u"]


MODELS = {"clock": Clock, "gain": Gain, "sum": Sum}


class Rec(Observer):
    def __init__(self):
        self.rows = []

    def observe(self, tick, t, values):
        self.rows.append((round(t, 12), list(values)))


def run(algorithm, clock_step=0.01, gain_step=0.01, stop=0.05, manipulators=()):
    calls = []
    instantiate, describe = mock_backend(MODELS, calls)
    base = min(clock_step, gain_step)
    system = System("m", [Component("c", "clock", clock_step), Component("g", "gain", gain_step)],
                    [Connection("c.y", "g.u")], Experiment(0.0, stop, base))
    rec = Rec()
    ex = Execution(system, algorithm, observers=[rec], manipulators=manipulators, instantiate=instantiate,
                   describe=describe)
    ex.run()
    gy = ex.index["g.y"]
    return {t: v[gy] for t, v in rec.rows}, calls, ex


def test_gauss_seidel_gives_a_feedthrough_the_value_of_the_same_instant():
    y, _, _ = run("gauss-seidel")
    assert y == {t: pytest.approx(2 * t) for t in (0.0, 0.01, 0.02, 0.03, 0.04, 0.05)}


def test_jacobi_delays_every_edge_by_one_step_of_its_source():
    y, _, _ = run("jacobi")
    assert y == {0.0: 0.0, 0.01: 0.0, 0.02: pytest.approx(0.02), 0.03: pytest.approx(0.04),
                 0.04: pytest.approx(0.06), 0.05: pytest.approx(0.08)}


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_a_state_output_reaches_a_stateful_consumer_for_its_next_step(algorithm):
    """In both algorithms the sum steps from t with the clock's value at t: a state output
    published when the clock's step ends is transferred before the next step (Jacobi's one
    step of delay shows on feedthrough, above). Transferring before publishing would lag it
    one step more."""
    calls = []
    instantiate, describe = mock_backend(MODELS, calls)
    system = System("s", [Component("c", "clock", 0.01), Component("s", "sum", 0.01)],
                    [Connection("c.y", "s.u")], Experiment(0.0, 0.05, 0.01))
    rec = Rec()
    ex = Execution(system, algorithm, observers=[rec], instantiate=instantiate, describe=describe)
    ex.run()
    assert [v[ex.index["s.x"]] for _, v in rec.rows] == pytest.approx([0.0, 0.0, 0.01, 0.03, 0.06, 0.10],
                                                                        abs=1e-12)


def test_a_fast_component_holds_a_slow_ones_output_between_its_steps():
    y, calls, _ = run("gauss-seidel", clock_step=0.02, gain_step=0.01, stop=0.06)
    assert y == {0.0: 0.0, 0.01: 0.0, 0.02: pytest.approx(0.04), 0.03: pytest.approx(0.04),
                 0.04: pytest.approx(0.08), 0.05: pytest.approx(0.08), 0.06: pytest.approx(0.12)}
    steps = [(c, d) for f, c, d in calls if f == "step"]
    assert [d for c, d in steps if c == "c"] == [(0.0, 0.02), (0.02, 0.02), (0.04, 0.02)]
    assert [d[0] for c, d in steps if c == "g"] == [0.0, 0.01, 0.02, 0.03, 0.04, 0.05]


def test_gauss_seidel_sets_before_it_reads_and_reads_before_it_steps():
    """Contract: within a tick every input is set before the outputs that depend on it
    are read, and every value of the instant is resolved before any component steps."""
    _, calls, _ = run("gauss-seidel", stop=0.02)
    run_calls = calls[calls.index(("step", "c", (0.0, 0.01))) - 3:]
    tick = run_calls[:run_calls.index(("step", "g", (0.0, 0.01))) + 1]
    order = [(f, c) for f, c, _ in tick]
    assert order.index(("get", "c")) < order.index(("set", "g")) < order.index(("get", "g"))
    assert max(order.index(x) for x in order if x[0] != "step") < order.index(("step", "c"))


def test_an_algorithm_and_a_manipulator_of_ones_own_plug_in():
    class Counting(GaussSeidel):
        resolved = 0

        def resolve(self, tick, t):
            Counting.resolved += 1
            super().resolve(tick, t)

    class KickAt(Manipulator):
        def __init__(self):
            self.done = False

        def next_time(self):
            return float("inf") if self.done else 0.02

        def act(self, t, writer):
            writer.override("g.u", 10.0)
            self.done = True

    assert issubclass(Counting, Algorithm) and set(ALGORITHMS) == {"gauss-seidel", "jacobi"}
    y, _, _ = run(Counting(), manipulators=[KickAt()])
    assert Counting.resolved == 6
    assert y[0.01] == pytest.approx(0.02) and y[0.02] == 20.0 and y[0.05] == 20.0


def test_a_manipulator_must_name_an_input():
    class Bad(Manipulator):
        def start(self, execution):
            execution.check_input("c.y", "bad manipulator")

    with pytest.raises(Exception, match="bad manipulator: c.y is not an input of the system"):
        run("gauss-seidel", manipulators=[Bad()])


class Strict(MockModel):
    """A clock that refuses a jump in time (each step must start where its last one ended, as an
    FMU's does) and records the instants it steps from."""

    variables = {"y": ("output", "Real", 0.0, [])}

    def __init__(self):
        super().__init__()
        self.starts = []

    def step(self, t, h):
        if abs(t - self.time) > 1e-9:
            raise AssertionError(f"a jump in time: stepped from {t} after ending at {self.time}")
        self.starts.append(round(t, 12))
        super().step(t, h)
        self.v["y"] = t + h


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("steps", [(1, 2, 3), (2, 3), (1, 5, 7), (3, 4)])
@pytest.mark.parametrize("base", [0.001, 0.0001])
def test_components_at_rates_that_do_not_nest_each_step_at_their_own_multiples(algorithm, steps, base):
    """Steps of 2 and 3 base steps (and primes): the master's plan repeats every lcm of them, and
    each component steps exactly at the multiples of its own step, never jumping in time (a step
    as a user writes it, 0.0003 s on a 0.0001 s base, is 2.9999999999999996 base steps in floats)."""
    calls = []
    instantiate, describe = mock_backend({"strict": Strict}, calls)
    comps = [Component(f"c{n}", "strict", round(n * base, 12)) for n in steps]
    stop = 2 * math.lcm(*steps) * base  # two periods of the plan
    system = System("rates", comps, [], Experiment(0.0, round(stop, 12), base))
    ex = Execution(system, algorithm, instantiate=instantiate, describe=describe)
    ex.run()
    for n in steps:
        starts = [d[0] for f, c, d in calls if f == "step" and c == f"c{n}"]
        want = [round(k * n * base, 12) for k in range(2 * math.lcm(*steps) // n)]
        assert starts == want, (n, starts)


@pytest.mark.parametrize("factor, offset", [(3.0, 0.0), (1.0, 0.5), (-2.0, 0.25)])
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_a_connection_applies_its_factor_and_offset(algorithm, factor, offset):
    calls = []
    instantiate, describe = mock_backend(MODELS, calls)
    system = System("fo", [Component("c", "clock", 0.01), Component("g", "gain", 0.01)],
                    [Connection("c.y", "g.u", factor, offset)], Experiment(0.0, 0.05, 0.01))
    rec = Rec()
    ex = Execution(system, algorithm, observers=[rec], instantiate=instantiate, describe=describe)
    ex.run()
    cy, gy = ex.index["c.y"], ex.index["g.y"]
    lag = 0 if algorithm == "gauss-seidel" else 1  # Jacobi: one step of the source late (above)
    rows = [v for _, v in rec.rows]
    for k in range(lag + 1, len(rows)):
        assert rows[k][gy] == pytest.approx(2.0 * (factor * rows[k - lag][cy] + offset)), k


class Counter(MockModel):
    """n counts its steps (an Integer state), up toggles every step (a Boolean state)."""

    variables = {"n": ("output", "Integer", 0, []), "up": ("output", "Boolean", 0, [])}

    def step(self, t, h):
        super().step(t, h)
        self.v["n"] += 1
        self.v["up"] = 1 - self.v["up"]


class Gate(MockModel):
    """y = k + 100 b from an Integer and a Boolean input, at the same instant (declared)."""

    variables = {"k": ("input", "Integer", 0, None), "b": ("input", "Boolean", 0, None),
                 "y": ("output", "Real", 0.0, ["k", "b"])}

    def refresh(self):
        assert isinstance(self.v["k"], int) and self.v["b"] in (0, 1), (self.v["k"], self.v["b"])
        self.v["y"] = float(self.v["k"] + 100 * self.v["b"])


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_integer_and_boolean_connections_carry_whole_values(algorithm):
    """An Integer and a Boolean connection deliver their sources' values; a Real written to an
    Integer input (an override of 2.6) arrives rounded to the nearest integer, 3, not truncated.
    (A factor or offset on an Integer connection is refused by the system check.)"""
    from orchestration.master import TimeEvent

    calls = []
    instantiate, describe = mock_backend({"counter": Counter, "gate": Gate}, calls)
    system = System("ib", [Component("c", "counter", 0.01), Component("g", "gate", 0.01)],
                    [Connection("c.n", "g.k"), Connection("c.up", "g.b")], Experiment(0.0, 0.06, 0.01))
    rec = Rec()
    ex = Execution(system, algorithm, observers=[rec], events=[TimeEvent(0.05, "g.k", "override", 2.6)],
                   instantiate=instantiate, describe=describe)
    ex.run()
    y = [v[ex.index["g.y"]] for _, v in rec.rows]
    k = [0, 1, 2, 3, 4, 3, 3]  # the counter's n, overridden from 0.05 s on
    same_instant = [float(n + 100 * (i % 2)) for i, n in enumerate(k)]  # the flag toggles every step
    assert y == (same_instant if algorithm == "gauss-seidel" else [0.0] + same_instant[:-1])  # Jacobi: a step late


def test_time_events_override_bias_and_reset_an_input_at_their_instants():
    from orchestration.master import TimeEvent

    calls = []
    instantiate, describe = mock_backend(MODELS, calls)
    system = System("ev", [Component("c", "clock", 0.01), Component("g", "gain", 0.01)],
                    [Connection("c.y", "g.u")], Experiment(0.0, 0.06, 0.01))
    rec = Rec()
    events = [TimeEvent(0.02, "g.u", "override", 5.0), TimeEvent(0.03, "g.u", "reset"),
              TimeEvent(0.04, "g.u", "bias", 1.0)]
    ex = Execution(system, "gauss-seidel", observers=[rec], events=events, instantiate=instantiate, describe=describe)
    ex.run()
    y = {t: v[ex.index["g.y"]] for t, v in rec.rows}
    assert y[0.01] == pytest.approx(0.02) and y[0.02] == 10.0  # overridden from its instant on
    assert y[0.03] == pytest.approx(0.06)  # back to the connection's value
    assert y[0.04] == pytest.approx(2 * (0.04 + 1.0)) and y[0.06] == pytest.approx(2 * (0.06 + 1.0))  # biased


class Held(Sum):
    """A Sum that records the input it holds over each of its steps."""

    seen: list = []

    def step(self, t, h):
        Held.seen.append((round(t, 12), round(self.v["u"], 12)))
        super().step(t, h)


@pytest.mark.parametrize("algorithm, held", [
    # libcosim's rule: a connection transfers when the lcm of its two decimations (6) divides the
    # step counter, so the 3 ms consumer holds the 2 ms clock's start value until t = 6 ms
    ("jacobi", [(0.0, 0.0), (0.003, 0.0), (0.006, 0.006), (0.009, 0.006)]),
    # dependency order: the consumer samples the clock's output held since its last step (t = 2, 6, 8 ms)
    ("gauss-seidel", [(0.0, 0.0), (0.003, 0.002), (0.006, 0.006), (0.009, 0.008)]),
])
def test_a_consumer_at_a_rate_that_does_not_nest_holds_what_each_algorithm_transfers(algorithm, held):
    """A 2 ms clock drives a 3 ms consumer: what the consumer holds over each of its steps."""
    calls = []
    instantiate, describe = mock_backend({"clock": Clock, "held": Held}, calls)
    Held.seen = []
    system = System("nest", [Component("c", "clock", 0.002), Component("s", "held", 0.003)],
                    [Connection("c.y", "s.u")], Experiment(0.0, 0.012, 0.001))
    Execution(system, algorithm, instantiate=instantiate, describe=describe).run()
    assert Held.seen == held
