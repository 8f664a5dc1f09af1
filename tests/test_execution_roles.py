"""The execution's roles kept apart, as libcosim keeps them: observers read through a
view they cannot write, manipulators write through the exchange graph, and the
execution alone owns time and the instances (it marks a failed instance through the
instance's own method)."""

import operator

import pytest
from helpers import MockModel, mock_backend

from orchestration.fmi import FMICallException
from orchestration.graph import ExchangeGraph, ObserverView, ValuesView
from orchestration.master import Execution, Manipulator, Observer
from orchestration.system import Component, Connection, Experiment, System


class Clock(MockModel):
    variables = {"y": ("output", "Real", 0.0, [])}

    def step(self, t, h):
        super().step(t, h)
        self.v["y"] = t + h


class Gain(MockModel):
    variables = {"u": ("input", "Real", 0.0, None), "y": ("output", "Real", 0.0, ["u"])}

    def refresh(self):
        self.v["y"] = 2.0 * self.v["u"]


class Fatal(Gain):
    """Answers fmi2Fatal to its second step."""

    def step(self, t, h):
        super().step(t, h)
        if t > 0.005:
            raise FMICallException(function="fmi2DoStep", status=4)


def _execution(gain=Gain, **kw):
    instantiate, describe = mock_backend({"clock": Clock, "gain": gain}, [])
    system = System("m", [Component("c", "clock", 0.01), Component("g", "gain", 0.01)],
                    [Connection("c.y", "g.u")], Experiment(0.0, 0.05, 0.01))
    return Execution(system, instantiate=instantiate, describe=describe, **kw)


class Writer(Observer):
    """Tries to write what it observes."""

    def __init__(self):
        self.refused = []

    def start(self, view):
        self.view = view
        for attempt in (lambda: operator.setitem(view.index, "c.y", 5), lambda: setattr(view, "values", [])):
            try:
                attempt()
            except (TypeError, AttributeError) as exc:
                self.refused.append(type(exc).__name__)

    def observe(self, tick, t, values):
        try:
            values[values_index(self.view)] = -1.0
        except TypeError:
            self.refused.append("observe")
        self.seen = list(values)


def values_index(view):
    return view.index["g.y"]


def test_an_observer_sees_the_values_and_the_time_but_cannot_write_them():
    w = Writer()
    ex = _execution(observers=[w])
    ex.run()
    assert isinstance(w.view, ObserverView) and not hasattr(w.view, "instances") and not hasattr(w.view, "graph")
    assert w.refused == ["TypeError", "AttributeError"] + ["observe"] * 6  # every write refused, at each tick
    assert w.seen[w.view.index["g.y"]] == pytest.approx(0.1)  # what the gain gave, untouched
    assert w.view.time == pytest.approx(0.05) and w.view.tick == 5


def test_the_view_reads_the_live_values():
    values = [1.0, 2.0]
    v = ValuesView(values)
    values[1] = 3.0
    assert list(v) == [1.0, 3.0] and v[1] == 3.0 and len(v) == 2 and v[0:1] == [1.0]


class Probe(Manipulator):
    def __init__(self):
        self.done = False

    def start(self, graph):
        self.graph = graph
        graph.check_input("g.u", "probe")

    def next_time(self):
        return float("inf") if self.done else 0.02

    def act(self, t, writer):
        assert writer is self.graph
        writer.override("g.u", 4.0)
        self.done = True


def test_a_manipulator_writes_through_the_exchange_graph_which_the_algorithm_reads():
    p = Probe()
    ex = _execution(manipulators=[p])
    ex.run()
    assert isinstance(p.graph, ExchangeGraph) and p.graph is ex.graph
    assert ex.graph.input_source("g", "u") == (None, 1.0, 4.0)  # the override, as the algorithm sees it
    assert ex.graph.ever_manipulated == {("g", "u")}


def test_a_fatal_in_the_tick_loop_marks_the_instance_through_its_method():
    ex = _execution(gain=Fatal)
    with pytest.raises(Exception, match="fmi2DoStep"):
        ex.run()
    assert ex.instances["g"].failed_with == 4 and ex.instances["c"].failed_with is None
