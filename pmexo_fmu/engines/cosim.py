"""The paper's scenarios as co-simulation systems of the pmexo FMUs, and their runs.

Each scenario (the same names and parameters as the monolithic engine) expands
to a :class:`~orchestration.system.System` that is complete as FMUs plus
parameter values: the set-point schedule and the human torque live in the
source FMUs, and the initial state in the stateful FMUs' start parameters, so an
exported SSP reproduces the scenario in another master.
"""

from __future__ import annotations

import math

import os
from dataclasses import dataclass, replace
from typing import Sequence

from orchestration.master import MAX_TICKS, TimeEvent
from orchestration.run import RunResult, run_system
from orchestration.system import Component, Connection, Experiment, System, step_gcd

from pmexo_fmu.errors import PmexoError
from pmexo_fmu.build.fmu_set import ensure_fmus
from pmexo_fmu.system.bus import delay_connections
from pmexo_fmu.system.scenarios import ScenarioSetup
from pmexo_fmu.system.loop import LOOP, columns_for, connections, stages_for, wiring_exceptions


@dataclass(frozen=True)
class StepSizes:
    """Communication step sizes of the component groups, s."""

    pneumatics: float = 1.0e-3
    """ValveFlow and MusclePressure."""
    mechanics: float = 1.0e-3
    """MuscleForce, KneeLoad and HumanTorque."""
    controller: float | None = None
    """SlidingModeController and GaitReference; None: the controller's period."""
    base: float | None = None
    """The master's tick; None: the greatest common divisor of the others."""
    sensors: float | None = None
    """Sensors; None: the sensing period (1 kHz)."""

    def __post_init__(self):
        for name in ("pneumatics", "mechanics", "controller", "base", "sensors"):
            v = getattr(self, name)
            if v is None and name not in ("pneumatics", "mechanics"):
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0.0):
                raise PmexoError(f"StepSizes({name}={v!r}): a step must be a finite number of seconds > 0")

    def resolved(self, period: float, sensor_period: float = 1.0e-3) -> "StepSizes":
        ctrl = self.controller if self.controller is not None else period
        sens = self.sensors if self.sensors is not None else sensor_period
        base = self.base if self.base is not None else step_gcd((self.pneumatics, self.mechanics, ctrl, sens))
        return StepSizes(self.pneumatics, self.mechanics, ctrl, base, sens)


WIRING_EXCEPTIONS = wiring_exceptions([s for s in LOOP if not s.optional])
"""The inputs not driven by the output of the same name (the stages every scenario has)."""

CONNECTIONS = connections([s for s in LOOP if not s.optional])
"""The closed loop's connections, by port name (see :func:`pmexo_fmu.system.loop.wire_by_name`)."""


def fmu_path(fmu_dir: str, model: str) -> str:
    return os.path.join(fmu_dir, f"{model}.fmu")


def scenario_system(setup: ScenarioSetup, fmu_dir: str = "fmus", steps: StepSizes = StepSizes(),
                    models: dict[str, str] | None = None, log=None) -> System:
    """The co-simulation system of a scenario (see :func:`pmexo_fmu.system.scenarios.build`): a component
    per stage of :data:`pmexo_fmu.system.loop.LOOP` in the loop, wired by port name.

    Each stage's FMU is the one its row's ``choose`` takes from the setup (the controller:
    ``controller=python|c``); ``models`` (instance -> FMU model) chooses another of a row's models.
    """
    if setup.initial_modes != (True, True):
        raise PmexoError("the FMUs start in inflation mode on both sides; other initial modes are not exposed")
    st = steps.resolved(setup.controller.period, setup.sensors.period)
    stages = stages_for(setup)
    chosen = _chosen_models(setup, stages, models or {})
    components = [Component(s.instance, fmu_path(fmu_dir, chosen[s.instance]), getattr(st, s.step_group),
                            s.parameters(setup, st)) for s in stages]
    wires = [Connection(src, dst) for src, dst in connections(stages)]
    return _with_buses(setup, st, fmu_dir, System(setup.name, components, wires, Experiment(0.0, setup.stop_time,
                                                                                          st.base)), log)


BUSES = (("sensing_bus", "sensing", "sensors.", "controller.", "sensors"),
         ("actuation_bus", "actuation", "controller.", "valve.", "pneumatics"))
"""(instance, bus, from, to, step group): where a scenario's delays put a Delay FMU (D28)."""


def _with_buses(setup, st, fmu_dir, system: System, log=None) -> System:
    """``system`` with a Delay FMU on each delayed bus: every connection from the bus's source stage
    to its destination goes through one of its channels, in order (:func:`pmexo_fmu.system.bus.delay_connections`)."""
    for name, which, src, dst, group in BUSES:
        params = setup.bus.fmu_parameters(which)
        if params["delay"] > 0.0:
            targets = [c.target for c in system.connections if c.source.startswith(src) and c.target.startswith(dst)]
            system = delay_connections(system, targets, fmu_dir=fmu_dir, name=name, step=getattr(st, group), log=log,
                                       **params)
    return system


def _chosen_models(setup, stages, models: dict[str, str]) -> dict[str, str]:
    """Each stage's FMU model: the one its row chooses for the setup, or the one of its row's
    ``models`` asked for."""
    known = {s.instance: s for s in stages}
    for name, model in models.items():
        if name not in known:
            raise PmexoError(f"models: no stage {name!r} in this loop; its stages are {sorted(known)}")
        if model not in known[name].models:
            raise PmexoError(f"models: {name} is one of {list(known[name].models)}, not {model!r}")
    return {s.instance: models.get(s.instance) or s.model_for(setup) for s in stages}


def run_cosim(setup: ScenarioSetup, fmu_dir: str = "fmus", steps: StepSizes = StepSizes(),
              algorithm: str = "gauss-seidel", on_row=None, progress=None,
              events: Sequence[TimeEvent] = (), build: bool = True, max_ticks: int = MAX_TICKS) -> RunResult:
    """Co-simulate a scenario; record the monolithic engine's signals at the controller's rate."""
    if build:
        ensure_fmus(fmu_dir)
    system = scenario_system(setup, fmu_dir, steps)
    result, warnings = run_system(system, algorithm, list(columns_for(setup)[1:]), setup.controller.period, on_row,
                                  progress, events, max_ticks)
    return replace(result, warnings=tuple(warnings))  # kept: the run's summary says them
