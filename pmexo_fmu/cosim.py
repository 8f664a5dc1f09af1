"""The paper's scenarios as co-simulation systems of the pmexo FMUs, and their runs.

Each scenario (the same names and parameters as the monolithic engine) expands
to a :class:`~orchestration.system.System` that is complete as FMUs plus
parameter values: the set-point schedule and the human torque live in the
source FMUs, and the initial state in the stateful FMUs' start parameters, so an
exported SSP reproduces the scenario in another master.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Sequence

from orchestration.master import MAX_TICKS, TimeEvent
from orchestration.run import RunResult, run_system
from orchestration.system import Component, Connection, Experiment, System, step_gcd

from .controller_fmus import controller_fmu
from .errors import PmexoError
from .fmu_build import ensure_fmus
from .fmus import fmu_class
from .fmus import params as P
from .fmus.base import Port
from .scenarios import ScenarioSetup
from .signals import COMPONENTS, STEP_GROUPS, columns_for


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

    def resolved(self, period: float, sensor_period: float = 1.0e-3) -> "StepSizes":
        ctrl = self.controller if self.controller is not None else period
        sens = self.sensors if self.sensors is not None else sensor_period
        base = self.base if self.base is not None else step_gcd((self.pneumatics, self.mechanics, ctrl, sens))
        return StepSizes(self.pneumatics, self.mechanics, ctrl, base, sens)


WIRING_EXCEPTIONS = {
    # the knee's acceleration at the end of its last step, not its feedthrough ddtheta: no algebraic loop
    "sensors.ddtheta": "knee.ddtheta_meas",
    # the controller sees the plant only through the 1 kHz sensing stage (D21)
    **{f"controller.{v}": f"sensors.{v}_meas" for v in ("theta", "dtheta", "ddtheta", "P_F", "P_E")},
}
"""The inputs not driven by the output of the same name."""


def wire_by_name(ports: dict[str, Sequence[Port]], exceptions: dict[str, str]) -> list[tuple[str, str]]:
    """Connections of components given by name -> ports: every input is driven by the
    one output of another component with the same name, or as ``exceptions`` says.

    An input whose name two other components give as an output must be listed in
    ``exceptions`` (it would be ambiguous); one no component gives stays unconnected.
    """
    outputs: dict[str, list[str]] = {}
    for comp, ps in ports.items():
        for p in ps:
            if p.causality == "output":
                outputs.setdefault(p.name, []).append(comp)
    wires = []
    for comp, ps in ports.items():
        for p in ps:
            if p.causality != "input":
                continue
            target = f"{comp}.{p.name}"
            if target in exceptions:
                wires.append((exceptions[target], target))
                continue
            sources = [c for c in outputs.get(p.name, ()) if c != comp]
            if len(sources) > 1:
                raise PmexoError(f"input {target} could be driven by {', '.join(f'{c}.{p.name}' for c in sources)}: "
                                 "list it in the wiring exceptions")
            if sources:
                wires.append((f"{sources[0]}.{p.name}", target))
    return wires


CONNECTIONS = wire_by_name({name: fmu_class(model).PORTS for name, model in COMPONENTS.items()}, WIRING_EXCEPTIONS)
"""The closed loop's connections, by port name (see :func:`wire_by_name`)."""

ASSESSMENT_WIRING = {
    # the set point comes from the assessment, not from GaitReference's fixed schedule (D24)
    "controller.P0_ref": "assessment.P0_ref", "controller.dP0_ref": "assessment.dP0_ref",
    # the assessment sees what the controller sees: the measured angle
    "assessment.theta": "sensors.theta_meas",
}
ASSESSMENT_CONNECTIONS = wire_by_name(
    {**{name: fmu_class(model).PORTS for name, model in COMPONENTS.items()},
     "assessment": fmu_class("GaitAssessment").PORTS}, {**WIRING_EXCEPTIONS, **ASSESSMENT_WIRING})
"""The connections of the closed loop with the GaitAssessment module (the ``assist`` scenario)."""


def fmu_path(fmu_dir: str, model: str) -> str:
    return os.path.join(fmu_dir, f"{model}.fmu")


def scenario_system(setup: ScenarioSetup, fmu_dir: str = "fmus", steps: StepSizes = StepSizes()) -> System:
    """The co-simulation system of a scenario (see :func:`pmexo_fmu.scenarios.build`)."""
    plant, cp = setup.plant, setup.controller
    st = steps.resolved(cp.period, setup.sensors.period)
    x0 = setup.initial_state

    def comp(name, *values):
        params = {}
        for v in values:
            params.update(v)
        model = controller_fmu(setup) if name == "controller" else COMPONENTS[name]  # python or c
        return Component(name, fmu_path(fmu_dir, model), getattr(st, STEP_GROUPS[name]), params)

    components = [
        comp("reference", P.REFERENCE.values(setup.reference), P.SCHEDULE.values(setup.schedule)),
        comp("human", P.HUMAN.values(setup.human)),
        comp("sensors", P.SENSORS.values(setup.sensors)),
        comp("controller", P.CONTROLLER.values(cp), P.model_values(cp.model)),
        comp("valve", P.GAS.values(plant.gas), P.VALVE_FLOW.values(plant.valve)),
        comp("muscle_pressure", P.GAS.values(plant.gas), P.GEOMETRY.values(plant.geometry),
             {"P_F_start": x0.P_F, "P_E_start": x0.P_E, "max_step": min(st.pneumatics, 1e-3)}),
        comp("muscle_force", P.GEOMETRY.values(plant.geometry), P.FORCE.values(plant.force)),
        comp("knee", P.LOAD.values(plant.load),
             {"theta_start": x0.theta, "dtheta_start": x0.dtheta, "max_step": min(st.mechanics, 1e-3)}),
    ]
    connections = CONNECTIONS
    if setup.assessment is not None:
        components.append(Component("assessment", fmu_path(fmu_dir, "GaitAssessment"), st.controller,
                                    P.ASSESSMENT.values(setup.assessment)))
        connections = ASSESSMENT_CONNECTIONS
    if setup.initial_modes != (True, True):
        raise PmexoError("the FMUs start in inflation mode on both sides; other initial modes are not exposed")
    connections = [Connection(s, t) for s, t in connections]
    stop = setup.stop_time
    return System(setup.name, components, connections, Experiment(0.0, stop, st.base))


def run_cosim(setup: ScenarioSetup, fmu_dir: str = "fmus", steps: StepSizes = StepSizes(),
              algorithm: str = "gauss-seidel", on_row=None, progress=None,
              events: Sequence[TimeEvent] = (), build: bool = True, max_ticks: int = MAX_TICKS) -> RunResult:
    """Co-simulate a scenario; record the monolithic engine's signals at the controller's rate."""
    if build:
        ensure_fmus(fmu_dir)
    system = scenario_system(setup, fmu_dir, steps)
    result, _ = run_system(system, algorithm, list(columns_for(setup)[1:]), setup.controller.period, on_row, progress, events,
                           max_ticks)
    return result
