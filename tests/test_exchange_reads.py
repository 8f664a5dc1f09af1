"""What the Gauss-Seidel master reads and writes at each tick, against mock slaves: only
the outputs a connection or an observer uses, at the ticks they are used, and each
component's inputs in one call where the dependencies allow; the values are those of
a master that reads every output at every tick."""

import pytest
from helpers import MockModel, mock_backend

from orchestration.master import Execution, Observer
from orchestration.run import Recorder
from orchestration.system import Component, Connection, Experiment, System


class Clock(MockModel):
    """y is the time at the end of its last step; z = 3 y, which nobody uses."""

    variables = {"y": ("output", "Real", 0.0, []), "z": ("output", "Real", 0.0, [])}

    def step(self, t, h):
        super().step(t, h)
        self.v["y"] = t + h
        self.v["z"] = 3.0 * (t + h)


class Adder(MockModel):
    """y = a + b at the same instant (feedthrough); w = 10 a, a feedthrough nobody uses."""

    variables = {"a": ("input", "Real", 0.0, None), "b": ("input", "Real", 0.0, None),
                 "y": ("output", "Real", 0.0, ["a", "b"]), "w": ("output", "Real", 0.0, ["a"])}

    def refresh(self):
        self.v["y"] = self.v["a"] + self.v["b"]
        self.v["w"] = 10.0 * self.v["a"]


class Integrator(MockModel):
    """x accumulates its input over each step (no feedthrough)."""

    variables = {"u": ("input", "Real", 0.0, None), "x": ("output", "Real", 0.0, [])}

    def step(self, t, h):
        super().step(t, h)
        self.v["x"] += self.v["u"] * h


MODELS = {"clock": Clock, "adder": Adder, "integrator": Integrator}


class Everything(Observer):
    """Reads every output at every tick (declares no signals)."""

    def __init__(self):
        self.rows = {}

    def start(self, execution):
        self.index = execution.index

    def observe(self, tick, t, values):
        self.rows[tick] = dict(zip(self.index, values))


def _system(slow_step=0.03):
    comps = [Component("fast", "clock", 0.01), Component("slow", "clock", slow_step),
             Component("add", "adder", 0.01), Component("int", "integrator", 0.01)]
    conns = [Connection("fast.y", "add.a"), Connection("slow.y", "add.b"), Connection("add.y", "int.u")]
    return System("reads", comps, conns, Experiment(0.0, 0.12, 0.01))


class Marker(Observer):
    """Marks each tick in the call log; reads nothing."""

    signals = []

    def __init__(self, calls):
        self.calls = calls

    def observe(self, tick, t, values):
        self.calls.append(("observe", tick, ()))


def _run(system, observer):
    """The execution and, for each tick after the first, its reads and writes (the calls
    between the observation of the previous tick, and its steps, and this one's)."""
    calls = []
    instantiate, describe = mock_backend(MODELS, calls)
    ex = Execution(system, observers=[observer, Marker(calls)], instantiate=instantiate, describe=describe)
    ex.run()
    marks = [i for i, c in enumerate(calls) if c[0] == "observe"]
    ticks = {k: [c for c in calls[a + 1:b] if c[0] != "step"] for k, (a, b) in enumerate(zip(marks, marks[1:]), 1)}
    return ex, ticks


def test_only_used_outputs_are_read_and_each_components_inputs_in_one_call():
    rec = Recorder(["int.x"], every=4)
    _, ticks = _run(_system(), rec)
    assert sorted(ticks) == list(range(1, 13))  # t = 0.01 ... 0.12
    for k, tick in ticks.items():
        reads = {(c, v) for f, c, names in tick if f == "get" for v in names}
        assert ("fast", "z") not in reads and ("slow", "z") not in reads and ("add", "w") not in reads
        sets = [(c, names) for f, c, names in tick if f == "set"]
        assert [s for s in sets if s[0] == "add"] == [("add", ("a", "b"))], k
        # the integrator's state is read only where the recorder observes (every 4 ticks)
        assert (("int", "x") in reads) == (k % 4 == 0), k
        # the slow clock (every 3 ticks) drives the adder: read whenever it is due
        assert (("slow", "y") in reads) == (k % 3 == 0), k
        assert ("fast", "y") in reads and ("add", "y") in reads


def test_a_slow_output_only_observed_is_read_at_the_due_tick_before_each_observation():
    """slow.y recorded but not connected: read at a due tick k (every 3) only if the recorder
    observes in [k, k + 3): at 3, 6 and 12, not at 9 (the next observation, 12, reads it again)."""
    system = _system()
    system = System(system.name, system.components,
                    [c for c in system.connections if c.source != "slow.y"], system.experiment)
    rec = Recorder(["slow.y", "int.x"], every=4)
    _, ticks = _run(system, rec)
    assert [k for k, tick in ticks.items() if any(f == "get" and c == "slow" for f, c, _ in tick)] == [3, 6, 12]
    assert [round(x, 12) for x in rec.data()[:, 1]] == [0.0, 0.03, 0.06, 0.12]  # at t = 0, 0.04, 0.08, 0.12


@pytest.mark.parametrize("slow_step", [0.01, 0.03, 0.04])
@pytest.mark.parametrize("every", [1, 3, 4, 5])
def test_recorded_values_are_those_of_a_master_that_reads_everything(slow_step, every):
    signals = ["fast.y", "slow.y", "add.y", "int.x"]
    rec = Recorder(signals, every=every)
    _run(_system(slow_step), rec)
    full = Everything()
    instantiate, describe = mock_backend(MODELS, [])
    Execution(_system(slow_step), observers=[full], instantiate=instantiate, describe=describe).run()
    data = rec.data()
    assert data.shape[0] == 12 // every + 1
    for row in data:
        k = int(round(row[0] / 0.01))
        assert list(row[1:]) == [full.rows[k][s] for s in signals], k
    assert any(full.rows[12][s] != 0.0 for s in signals)


def test_the_gait_loop_sets_each_component_once_and_reads_at_most_what_it_uses(fmu_dir):
    """The closed loop at 1 ms with the controller and the record at 10 ms: one fmi2SetReal per
    due component per tick; between controller samples nothing reads the sensors' or the
    controller's outputs, nor an output that is only recorded."""
    from pmexo_fmu.engines.cosim import scenario_system
    from pmexo_fmu.system.scenarios import build
    from pmexo_fmu.system.loop import SIGNALS

    ex = Execution(scenario_system(build("gait", stop_time=0.1), str(fmu_dir)),
                   observers=[Recorder(list(SIGNALS), every=10)])
    try:
        ex._instantiate()
        ex.algorithm.setup(ex)
        ex.algorithm.compile()
        plans = ex.algorithm.plans
        assert len(plans) == 10
        for r, (ops, steps) in enumerate(plans):
            due = [c for c, *_ in steps]
            sets = [op.comp for op in ops if op.kind == "set"]
            assert sorted(sets) == sorted(c for c in due if c not in ("reference", "human")), r
            reads = [(op.comp, n) for op in ops if op.kind == "get" for n in op.names]
            assert len(reads) == len(set(reads))
            if r:
                assert not {c for c, _ in reads} & {"sensors", "controller", "reference"}
                assert ("knee", "tau_stop") not in reads and ("muscle_force", "F_F") not in reads
                assert len(ops) == 10
            else:
                assert {f"{c}.{n}" for c, n in reads} >= set(SIGNALS)
    finally:
        ex.free()
