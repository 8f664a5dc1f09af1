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

from orchestration.master import TimeEvent
from orchestration.run import RunResult, run_system
from orchestration.system import Component, Connection, Experiment, System

from .errors import PmexoError
from .fmu_build import ensure_fmus
from .fmus import fmu_class
from .fmus.params import parameter_values, sensor_values
from .scenarios import ScenarioSetup
from .signals import COMPONENTS, SIGNALS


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
    """The master's tick; None: the smallest of the others."""
    sensors: float | None = None
    """Sensors; None: the sensing period (1 kHz)."""

    def resolved(self, period: float, sensor_period: float = 1.0e-3) -> "StepSizes":
        ctrl = self.controller if self.controller is not None else period
        sens = self.sensors if self.sensors is not None else sensor_period
        base = self.base if self.base is not None else min(self.pneumatics, self.mechanics, ctrl, sens)
        return StepSizes(self.pneumatics, self.mechanics, ctrl, base, sens)


GROUPS = {
    "reference": "controller", "controller": "controller", "sensors": "sensors",
    "valve": "pneumatics", "muscle_pressure": "pneumatics",
    "muscle_force": "mechanics", "knee": "mechanics", "human": "mechanics",
}

CONNECTIONS = [
    *[(f"reference.{v}", f"controller.{v}") for v in
      ("theta_ref", "dtheta_ref", "ddtheta_ref", "dddtheta_ref", "P0_ref", "dP0_ref")],
    *[(f"knee.{v}", f"{c}.{v}") for v in ("theta", "dtheta") for c in ("sensors", "muscle_pressure",
                                                                       "muscle_force")],
    ("knee.ddtheta_meas", "sensors.ddtheta"),
    *[(f"muscle_pressure.{v}", f"{c}.{v}") for v in ("P_F", "P_E") for c in ("sensors", "valve",
                                                                              "muscle_force")],
    # the controller sees the plant only through the 1 kHz sensing stage (D21)
    *[(f"sensors.{v}_meas", f"controller.{v}") for v in ("theta", "dtheta", "ddtheta", "P_F", "P_E")],
    ("controller.A_F", "valve.A_F"), ("controller.A_E", "valve.A_E"),
    *[(f"valve.{v}", f"{c}.{v}") for v in ("mdot_F", "mdot_E") for c in ("muscle_pressure", "muscle_force")],
    ("muscle_force.tau", "knee.tau"),
    ("human.tau_h", "knee.tau_h"),
]


def fmu_path(fmu_dir: str, model: str) -> str:
    return os.path.join(fmu_dir, f"{model}.fmu")


def scenario_system(setup: ScenarioSetup, fmu_dir: str = "fmus", steps: StepSizes = StepSizes(),
                    stop_time: float | None = None) -> System:
    """The co-simulation system of a scenario (see :func:`pmexo_fmu.scenarios.build`)."""
    plant, cp = setup.plant, setup.controller
    st = steps.resolved(cp.period, setup.sensors.period)
    x0 = setup.initial_state

    def comp(name, extra):
        model = COMPONENTS[name]
        cls = fmu_class(model)
        params = {} if name == "sensors" else parameter_values(
            cls.PORTS, plant if name != "controller" else cp.model, cp if name == "controller" else None)
        params.update(extra)
        return Component(name, fmu_path(fmu_dir, model), getattr(st, GROUPS[name]), params)

    h = setup.human
    components = [
        comp("reference", {
            "gait_frequency": setup.reference.frequency, "harmonics": len(setup.reference.a),
            "p0_schedule": setup.schedule.to_text(), "p0_ramp": setup.schedule.ramp}),
        comp("human", {
            "obstruct": h.mode == "obstruct", "magnitude": h.magnitude, "window_start": h.start,
            "window_end": h.end, "ramp": h.ramp, "gait_frequency": h.frequency}),
        comp("sensors", sensor_values(setup.sensors)),
        comp("controller", {}),
        comp("valve", {}),
        comp("muscle_pressure", {"P_F_start": x0.P_F, "P_E_start": x0.P_E, "max_step": min(st.pneumatics, 1e-3)}),
        comp("muscle_force", {}),
        comp("knee", {"theta_start": x0.theta, "dtheta_start": x0.dtheta, "max_step": min(st.mechanics, 1e-3)}),
    ]
    if setup.initial_modes != (True, True):
        raise PmexoError("the FMUs start in inflation mode on both sides; other initial modes are not exposed")
    connections = [Connection(s, t) for s, t in CONNECTIONS]
    stop = setup.stop_time if stop_time is None else stop_time
    return System(setup.name, components, connections, Experiment(0.0, stop, st.base))


def run_cosim(setup: ScenarioSetup, fmu_dir: str = "fmus", steps: StepSizes = StepSizes(),
              algorithm: str = "gauss-seidel", on_row=None, progress=None,
              events: Sequence[TimeEvent] = (), build: bool = True) -> RunResult:
    """Co-simulate a scenario; record the monolithic engine's signals at the controller's rate."""
    if build:
        ensure_fmus(fmu_dir)
    system = scenario_system(setup, fmu_dir, steps)
    result, _ = run_system(system, algorithm, list(SIGNALS), setup.controller.period, on_row, progress, events)
    return result
