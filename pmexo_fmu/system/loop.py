"""The closed loop as one table: a row per component, and what follows from it.

Each :class:`Stage` row says, once, everything the engines and the documents need of
one component of the loop: its instance name, the FMU model identifiers that can fill
its role (the first is the default), the group whose communication step it takes, its
parameter values in a scenario, the signals recorded of it, whether it is optional,
the inputs that are not driven by the output of the same name, how the monolithic
engine obtains its recorded values, and its FMU page (equations and reference run).

From :data:`LOOP` follow the co-simulation system (:func:`pmexo_fmu.engines.cosim.scenario_system`),
the SSP export (the same system), the columns both engines record (:func:`columns_for`),
the monolithic engine's record (:func:`pmexo_fmu.engines.monolithic.run_monolithic`), the FMU pages
(:mod:`pmexo_fmu.docgen.fmu_pages`) and the connections (:func:`connections`, by port name).
How to add a stage: docs/architecture.md.

Recorded signals are ``component.variable``, as the FMUs name them, in SI units (the unit of
the FMU's port), pressures gauge.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from pmexo_fmu.system.assembly import Dynamics
from pmexo_fmu.system.controller_fmus import CONTROLLER_FMUS, controller_fmu
from pmexo_fmu.errors import PmexoError
from pmexo_fmu.components import fmu_class
from pmexo_fmu.components import params as P
from pmexo_fmu.components.shared.base import Port
from pmexo_fmu.components.gait_assessment.model import assess
from pmexo_fmu.components.shared.bounds import DTHETA_MAX, angle_range, check_knee, check_pressures
from pmexo_fmu.components.muscle_force.model import flow_mode, joint_torque, muscle_forces
from pmexo_fmu.components.knee_load.model import knee_acceleration, stop_torque
from pmexo_fmu.components.shared.plant import plant_signals
from pmexo_fmu.components.muscle_pressure.model import pressure_rates
from pmexo_fmu.components.valve_flow.model import effective_area, valve_mass_flow

PHASES = ("sense", "supervise", "act")
"""When the monolithic engine records a stage within a controller sample: ``sense`` (the
sources and the sensing, known at the sample instant), ``supervise`` (a sampled law between
the sensing and the controller, run through the row's ``law``), ``act`` (the controller's
decision and the plant under it)."""


@dataclass(frozen=True)
class Page:
    """The FMU page of a stage (in its FMU's folder): its equations (Markdown) and its reference run
    (``inputs`` name -> function of time, ``outputs``, ``stop``, ``step`` s, ``start`` values)."""

    equations: str
    reference: dict[str, Any]


@dataclass(frozen=True)
class Stage:
    """One component of the closed loop (see the module docstring)."""

    instance: str
    """Its instance name: the first part of its recorded columns."""
    models: tuple[str, ...]
    """FMU model identifiers that can fill this role, with the same ports; the first is the default."""
    step_group: str
    """The field of :class:`pmexo_fmu.engines.cosim.StepSizes` whose communication step it takes."""
    parameters: Callable[[Any, Any], dict[str, Any]]
    """(scenario setup, resolved step sizes) -> its parameter values, in the order they are set."""
    signals: dict[str, str]
    """Recorded output -> meaning (its unit is the FMU port's)."""
    extract: Callable[[Any], dict[str, float]] | None
    """How the monolithic engine takes the values of ``signals`` from what it knows at a sample (see
    :class:`pmexo_fmu.engines.monolithic.Sample`); None for a plant row (``dynamics``), whose values are the
    assembled plant's."""
    wiring: dict[str, str] = field(default_factory=dict)
    """Input ``component.variable`` -> the output that drives it, where that is not the one output
    of the same name. A row may name another component's input: the wiring holds while it is present."""
    present: Callable[[Any], bool] | None = None
    """Scenario setup -> whether the stage is in the loop; None: always (not optional)."""
    phase: str = "act"
    """See :data:`PHASES`."""
    law: Callable[[Any, dict[str, float], Any], tuple[dict[str, float], Any]] | None = None
    """A ``supervise`` stage's sampled law for the monolithic engine: (state, inputs by port name,
    params) -> (outputs by port name, state); the state starts at None."""
    law_params: Callable[[Any], Any] | None = None
    """Scenario setup -> the params its ``law`` takes."""
    page: Page | None = None
    choose: Callable[[Any], str] | None = None
    """Scenario setup -> which of ``models`` the scenario asks for; None: the first."""
    dynamics: Dynamics | None = None
    """A plant row's model, from which the monolithic engine assembles the plant's ODE
    (:mod:`pmexo_fmu.system.assembly`): its states, inputs and outputs by port name and pure functions."""
    signal: Callable[[Any], Callable[[float], dict[str, float]]] | None = None
    """A source's outputs as a function of time (scenario setup -> t -> outputs by port name), for
    the plant's inputs it drives between samples; a plant input driven by a row without one is held
    from the last sample (the controller's command)."""

    @property
    def model(self) -> str:
        """The default FMU model of the role."""
        return self.models[0]

    @property
    def optional(self) -> bool:
        return self.present is not None

    def ports(self) -> tuple[Port, ...]:
        """The role's ports: the default model's, which every model of the row has."""
        return fmu_class(self.model).PORTS

    def model_for(self, setup) -> str:
        """The FMU model a scenario's setup asks for."""
        return self.choose(setup) if self.choose is not None else self.model

    def in_loop(self, setup) -> bool:
        return self.present is None or bool(self.present(setup))


def _assessed(out, state):
    return {"P0_ref": out.P0, "dP0_ref": out.dP0, "P0_target": out.target, "error_rms": out.rms}, state


def _assess_law(state, inputs, params):
    """The GaitAssessment FMU's law (D24) on its inputs by port name."""
    return _assessed(*assess(state, inputs["theta"], inputs["theta_ref"], params))


# The plant rows' models (eq 2-11, D5-D8, D20, D26), over the same functions as their FMUs.

def _valve(x, u, p, d):
    gas, valve = p
    A_F, A_E = effective_area(u[0], valve), effective_area(u[1], valve)
    return valve_mass_flow(A_F, u[2], gas, valve), valve_mass_flow(A_E, u[3], gas, valve), A_F, A_E


VALVE = Dynamics(("A_F", "A_E", "P_F", "P_E"), ("mdot_F", "mdot_E", "A_F_eff", "A_E_eff"),
                 lambda s: (s.plant.gas, s.plant.valve), _valve)

MUSCLE_PRESSURE = Dynamics(
    ("mdot_F", "mdot_E", "theta", "dtheta"), ("dP_F", "dP_E"), lambda s: s.plant,
    lambda x, u, p, d: pressure_rates(x[0], x[1], u[0], u[1], u[2], u[3], p.geometry, p.gas),
    states=("P_F", "P_E"), start=lambda s: (s.initial_state.P_F, s.initial_state.P_E),
    derivative=("dP_F", "dP_E"), atol=(1e-4, 1e-4),
    # at least vacuum, at most the supply compressed to the side's volume (D26)
    bounds=lambda inst, x, u, p, t: check_pressures(inst, x[0], x[1], u[2], p, t))


def _force(x, u, p, d):
    geo, fp = p
    L_F, L_E = muscle_forces(u[0], u[1], u[2], u[3], flow_mode(u[4], d[0]), flow_mode(u[5], d[1]), geo, fp)
    return L_F, L_E, joint_torque(L_F, L_E, geo)


MUSCLE_FORCE = Dynamics(
    ("P_F", "P_E", "theta", "dtheta", "mdot_F", "mdot_E"), ("F_F", "F_E", "tau"),
    lambda s: (s.plant.geometry, s.plant.force), _force,
    # the hysteresis modes (D5): inflating or not by the sign of each side's flow, kept while it is zero
    discrete=lambda s: s.initial_modes, update=lambda x, u, p, d: (flow_mode(u[4], d[0]), flow_mode(u[5], d[1])))


def _knee(x, u, p, d):
    acc = knee_acceleration(x[0], x[1], u[0], u[1], p[0])
    return acc, acc, stop_torque(x[0], x[1], p[0])


def _knee_guard(inst, x, p):
    # the knee's bounds (D26) on every state evaluated, before the pressure stage's volume fit sees an
    # angle beyond them: a knee driven through its stops is named as the cause
    lo, hi = p[1]
    if not (lo <= x[0] <= hi and -DTHETA_MAX <= x[1] <= DTHETA_MAX):
        check_knee(inst, x[0], x[1], p[0])


KNEE = Dynamics(
    ("tau", "tau_h"), ("ddtheta", "ddtheta_meas", "tau_stop"),
    lambda s: (s.plant.load, angle_range(s.plant.load)), _knee, states=("theta", "dtheta"),
    start=lambda s: (s.initial_state.theta, s.initial_state.dtheta),
    derivative=("dtheta", "ddtheta"), atol=(1e-12, 1e-10),
    guard=_knee_guard, bounds=lambda inst, x, u, p, t: check_knee(inst, x[0], x[1], p[0], t))


def start_acceleration(setup) -> float:
    """The knee's acceleration at the start under the start's torque (no command yet: the valves
    closed, the muscles in their start modes), rad/s^2: what its acceleration sensor reads before
    the first step in both engines (the monolithic engine's sensors read the plant under the command
    held before t = 0, which is none)."""
    x = setup.initial_state
    return plant_signals(x, 0.0, 0.0, setup.human(0.0), setup.initial_modes, setup.plant).ddtheta


LOOP: list[Stage] = [
    Stage(
        "reference", ("GaitReference",), "controller",
        lambda s, steps: {**P.REFERENCE.values(s.reference), **P.SCHEDULE.values(s.schedule)},
        {"theta_ref": "knee angle reference", "dtheta_ref": "its first derivative",
         "ddtheta_ref": "its second derivative", "dddtheta_ref": "its third derivative",
         "P0_ref": "average-pressure set point, gauge", "dP0_ref": "its derivative"},
        lambda sample: {"theta_ref": sample.r.theta, "dtheta_ref": sample.r.dtheta, "ddtheta_ref": sample.r.ddtheta,
                   "dddtheta_ref": sample.r.dddtheta, "P0_ref": sample.P0, "dP0_ref": sample.dP0},
        phase="sense", page=Page("""\
- θ_ref(t) = c₀ + Σₖ aₖ cos(kωt) + bₖ sin(kωt), ω = 2π·`gait_frequency`: a least-squares
  Fourier fit with `harmonics` terms of the normative knee-flexion curve carried in the FMU
  (Schwartz et al. 2008); analytic derivatives to the third.
- P0_ref(t) from `p0_schedule` (`TIME_S:PA,...`): steps, or cosine ramps of `p0_ramp` s.""", dict(
        inputs={}, outputs=["theta_ref", "dtheta_ref", "ddtheta_ref", "dddtheta_ref", "P0_ref", "dP0_ref"],
        stop=5.0, step=0.01, start={"p0_schedule": "0:200000,2:320000", "p0_ramp": 1.0}))),
    Stage(
        "human", ("HumanTorque",), "mechanics", lambda s, steps: P.HUMAN.values(s.human),
        {"tau_h": "torque of the human on the knee, positive flexing"},
        lambda sample: {"tau_h": sample.tau_h}, signal=lambda s: lambda t: {"tau_h": s.human(t)},
        phase="sense", page=Page("""\
- relaxed: τ_h = 0
- `obstruct`: τ_h = −`magnitude`·w(phase), w = 1 inside [`window_start`, `window_end`] of
  each gait cycle with cosine ramps of `ramp` (fractions of the cycle), 0 outside.
- plus, if `active_gain` > 0 (D24): g(t)·(`leg_inertia`·θ̈_ref + `leg_gravity`·sin(θ_ref − `theta_h`)),
  g rising from 0 at `active_start` to `active_gain` at `active_end` (cosine blend), θ_ref the
  FMU's own fit of the reference with `harmonics` terms.""", dict(
        inputs={}, outputs=["tau_h"], stop=5.0, step=0.01, start={"obstruct": True}))),
    Stage(
        "sensors", ("Sensors",), "sensors", lambda s, steps: P.SENSORS.values(s.sensors),
        {"theta_meas": "knee angle as the controller receives it",
         "dtheta_meas": "knee velocity as the controller receives it",
         "ddtheta_meas": "knee acceleration as the controller receives it",
         "P_F_meas": "flexor pressure as the controller receives it, gauge",
         "P_E_meas": "extensor pressure as the controller receives it, gauge"},
        lambda sample: {"theta_meas": sample.m.theta, "dtheta_meas": sample.m.dtheta, "ddtheta_meas": sample.m.ddtheta,
                   "P_F_meas": sample.m.P_F, "P_E_meas": sample.m.P_E},
        # the knee's acceleration at the end of its last step, not its feedthrough ddtheta: no algebraic loop
        wiring={"sensors.ddtheta": "knee.ddtheta_meas"},
        phase="sense", page=Page("""\
Sampled every `period` (1 kHz) with zero-order hold (section IV, D21):

- ideal (`realistic` = false, the default): every output is its input at the sample.
- realistic: θ_q = `angle_quantum`·round(θ/`angle_quantum`); P_meas = P + `pressure_noise`·n,
  n standard normal, a pure function of (`seed`, sample, channel);
  v_raw = (θ_q[k] − θ_q[k−1])/T, v = LP(v_raw; `velocity_cutoff`);
  a_raw = (v[k] − v[k−1])/T, a = LP(a_raw; `acceleration_cutoff`), LP a second-order
  Butterworth low-pass (bilinear, pre-warped). The first sample starts the filters settled
  on the inputs `dtheta` and `ddtheta`.

Direct feedthrough at a sample: a master that orders the exchange passes the reading to
the controller at the same instant.""", dict(
        inputs={"theta": lambda t: 0.6 + 0.5 * np.sin(2 * np.pi * t), "dtheta": lambda t: np.pi * np.cos(2 * np.pi * t),
                "ddtheta": lambda t: -2 * np.pi ** 2 * np.sin(2 * np.pi * t),
                "P_F": lambda t: 300e3 + 0 * t, "P_E": lambda t: 250e3 + 0 * t},
        outputs=["theta_meas", "dtheta_meas", "ddtheta_meas", "P_F_meas", "P_E_meas"], stop=1.0, step=1e-3,
        start={"realistic": True}))),
    Stage(
        "controller", tuple(CONTROLLER_FMUS.values()), "controller",
        lambda s, steps: {**P.CONTROLLER.values(s.controller), **P.model_values(s.controller.model)},
        {"A_F": "flexor valve area command (> 0 fills, < 0 exhausts)", "A_E": "extensor valve area command",
         "U_F": "flexor valve voltage (eq 51)", "U_E": "extensor valve voltage (eq 51)",
         "sigma1": "trajectory sliding variable (eq 31)", "sigma2": "average-pressure sliding variable (eq 32)",
         "e_integral": "integral of the tracking error in sigma1 (integral surface; 0 otherwise)"},
        lambda sample: {"A_F": sample.u.A_F, "A_E": sample.u.A_E, "U_F": sample.u.U_F, "U_E": sample.u.U_E, "sigma1": sample.u.sigma1,
                   "sigma2": sample.u.sigma2, "e_integral": sample.integral},
        # the controller sees the plant only through the 1 kHz sensing stage (D21)
        wiring={f"controller.{v}": f"sensors.{v}_meas" for v in ("theta", "dtheta", "ddtheta", "P_F", "P_E")},
        choose=controller_fmu,  # the scenario parameter controller: python or c
        page=Page("""\
Sampled every `period` (100 Hz) with zero-order hold (eq 31-51; derivation in
[docs/model.md](../model.md)):

- σ₁ = λ²e + 2λė + (θ̈ − θ̈_ref), e = θ − θ_ref, with θ̈ the input `ddtheta` (the measured
  acceleration, `acceleration_measured` = true, the default: D11) or the model's
  acceleration (`acceleration_measured` = false); σ₂ = (P_F + P_E)/2 − P0_ref
- `surface_integral` = true (off by default, D23): σ₁ = ë + 3λė + 3λ²e + λ³z with z the integral
  of e (forward Euler at `period`, clamped at ±`integral_limit` if that is > 0; output `e_integral`)
- mass flows ṁ = Q⁻¹(−H − S − [f·k₁ sat(σ₁/φ₁), k₂ sat(σ₂/φ₂)]), the flow directions resolved
  explicitly; areas A = ṁ/Λ saturated at ±A_max; voltages by eq 51, clipped to 0-10 V.
- f = √(`J_plant_min`·`J_plant_max`)/`J` with `robust_gain_eq49` = true (the default, D27): k₁ sized
  by eq 43-49 for every plant from the mechanism alone to the heaviest strapped leg (1/ζ₁ at the
  range's geometric centre, 2.10 with the defaults); f = 1 with false (TABLE I's k₁/φ₁ as printed).
  A range with `J_plant_min` ≤ 0 or `J_plant_max` < `J_plant_min` is refused.
- a command the valves cannot give (beyond ±A_max through the flow function at the present
  pressures) is brought into their reach by `saturation` (D25): `pressure` (the default) meets
  σ₂'s equation first, so the average pressure stays on its set point, then σ₁'s as closely as
  the valves allow; `scale` scales both flows alike; `clip` clips each area on its own. Any other
  value is refused: the first step discards with a message that names the three.

Its outputs are direct feedthrough of its inputs at a sample instant: a master that
orders the exchange by the declared dependencies applies the command without delay.""", dict(
        inputs={"theta": lambda t: 0.3 + 0.1 * t, "dtheta": lambda t: 0.1 + 0 * t,
                "P_F": lambda t: 320e3 + 0 * t, "P_E": lambda t: 300e3 + 0 * t,
                "theta_ref": lambda t: 0.3 + 0.2 * np.sin(2 * np.pi * t),
                "dtheta_ref": lambda t: 0.4 * np.pi * np.cos(2 * np.pi * t),
                "ddtheta_ref": lambda t: -0.8 * np.pi ** 2 * np.sin(2 * np.pi * t),
                "dddtheta_ref": lambda t: -1.6 * np.pi ** 3 * np.cos(2 * np.pi * t),
                "P0_ref": lambda t: 300e3 + 0 * t, "dP0_ref": lambda t: 0 * t, "ddtheta": lambda t: 0 * t},
        outputs=["A_F", "A_E", "U_F", "U_E", "sigma1", "sigma2"], stop=1.0, step=0.01, start={}))),
    Stage(
        "valve", ("ValveFlow",), "pneumatics",
        lambda s, steps: {**P.GAS.values(s.plant.gas), **P.VALVE_FLOW.values(s.plant.valve)},
        {"mdot_F": "mass flow into the flexors", "mdot_E": "mass flow into the extensors"},
        None, dynamics=VALVE,
        page=Page("""\
Per side, with the area saturated at ±A_max (eq 10-11, D8):

- A > 0 connects the muscles to the supply, A < 0 to the atmosphere; the flow runs from
  the higher to the lower absolute pressure: ṁ = |A|·Λ(P_u, P_d), signed into the muscles.
- choked (P_d/P_u ≤ C_r): Λ = C_f P_u √(γ/(RT)) (2/(γ+1))^((γ+1)/(2(γ−1)))
- unchoked: Λ = C_f P_u √(2γ/(RT(γ−1))) √((P_d/P_u)^(2/γ) − (P_d/P_u)^((γ+1)/γ)),
  linear to zero above P_d/P_u = `laminar_ratio`.
- with `deadband`, the area opened is that of the voltage of eq 51 through its outer
  branches, zero between 4.745 and 5.255 V.""", dict(
        inputs={"A_F": lambda t: 2.84e-5 * np.sin(2 * np.pi * t), "A_E": lambda t: -2.84e-5 * np.sin(2 * np.pi * t),
                "P_F": lambda t: 300e3 + 250e3 * np.sin(np.pi * t), "P_E": lambda t: 300e3 - 250e3 * np.sin(np.pi * t)},
        outputs=["mdot_F", "mdot_E"], stop=1.0, step=1e-3, start={}))),
    Stage(
        "muscle_pressure", ("MusclePressure",), "pneumatics",
        lambda s, steps: {**P.GAS.values(s.plant.gas), **P.GEOMETRY.values(s.plant.geometry),
                       "P_F_start": s.initial_state.P_F, "P_E_start": s.initial_state.P_E,
                       "max_step": min(steps.pneumatics, 1e-3)},
        {"P_F": "flexor pressure, gauge", "P_E": "extensor pressure, gauge"},
        None, dynamics=MUSCLE_PRESSURE,
        page=Page("""\
States P_F, P_E (gauge), inputs held over each step (eq 2, 8, 9):

- x_F = r(θ − θ_F0), x_E = r(θ_E0 − θ); V = n(a₁x² + a₂x + a₃), V̇ = n(2a₁x + a₂)ẋ
- Ṗ = γ(RT·ṁ − P_abs·V̇)/V

Integrated with RK4 substeps of at most `max_step`.""", dict(
        inputs={"mdot_F": lambda t: 2e-3 * np.sin(2 * np.pi * t), "mdot_E": lambda t: -2e-3 * np.sin(2 * np.pi * t),
                "theta": lambda t: 0.6 + 0.5 * np.sin(2 * np.pi * t), "dtheta": lambda t: np.pi * np.cos(2 * np.pi * t)},
        outputs=["P_F", "P_E"], stop=1.0, step=1e-3, start={"P_F_start": 300e3, "P_E_start": 300e3}))),
    Stage(
        "muscle_force", ("MuscleForce",), "mechanics",
        lambda s, steps: {**P.GEOMETRY.values(s.plant.geometry), **P.FORCE.values(s.plant.force)},
        {"F_F": "cable force of one flexor muscle", "F_E": "cable force of one extensor muscle",
         "tau": "net muscle torque, positive flexing"},
        None, dynamics=MUSCLE_FORCE,
        page=Page("""\
Per muscle, P in gauge bar (eq 4-6, D2-D5):

- L = F(P) + B(P)ẋ + K(P)x, L ≥ 0 if `cable_slack`
- F = F0 + F1·P; K piecewise at `k_switch_bar` (or where the pieces meet, with
  `k_switch_continuous`); B with the inflation or deflation coefficients by the sign of
  the side's mass flow, the last mode kept while the flow is zero
- τ = n·r·(L_F − L_E) (eq 7)""", dict(
        inputs={"P_F": lambda t: 100e3 + 400e3 * t, "P_E": lambda t: 500e3 - 400e3 * t,
                "theta": lambda t: 0.1 + 0.9 * t, "dtheta": lambda t: 0.9 + 0 * t,
                "mdot_F": lambda t: 1e-3 + 0 * t, "mdot_E": lambda t: -1e-3 + 0 * t},
        outputs=["F_F", "F_E", "tau"], stop=1.0, step=1e-3, start={}))),
    Stage(
        "knee", ("KneeLoad",), "mechanics",
        lambda s, steps: {**P.LOAD.values(s.plant.load), "theta_start": s.initial_state.theta,
                       "dtheta_start": s.initial_state.dtheta, "ddtheta_start": start_acceleration(s),
                       "max_step": min(steps.mechanics, 1e-3)},
        {"theta": "knee flexion angle", "dtheta": "knee angular velocity", "ddtheta": "knee angular acceleration",
         "tau_stop": "torque of the joint's end stops, positive flexing"},
        None, dynamics=KNEE,
        page=Page("""\
States θ, θ̇, torques held over each step (eq 3, D6):

- J θ̈ = τ + τ_h − ξθ̇ − G sin(θ − θ_h) + τ_stop
- end stops (D20): τ_stop = max(0, k_s(θ_ext − θ) − c_s θ̇) below `stop_extension`,
  min(0, −k_s(θ − θ_flex) − c_s θ̇) above `stop_flexion`, 0 between (output `tau_stop`)
- the acceleration sensor `ddtheta_meas`: θ̈ at the end of the last step under the torques held
  over it; before the first step `ddtheta_start` (no step has ended; the scenarios give it the
  acceleration under the start's torque), never the inputs of the instant: it has no feedthrough

Integrated with RK4 substeps of at most `max_step`.""", dict(
        inputs={"tau": lambda t: 10.0 * np.sin(2 * np.pi * t), "tau_h": lambda t: 0 * t},
        outputs=["theta", "dtheta", "ddtheta"], stop=1.0, step=1e-3, start={"theta_start": 0.3}))),
    Stage(
        "assessment", ("GaitAssessment",), "controller", lambda s, steps: P.ASSESSMENT.values(s.assessment),
        {"P0_ref": "average-pressure set point the GaitAssessment module sends, gauge",
         "dP0_ref": "its derivative", "P0_target": "the target the set point moves to, gauge",
         "error_rms": "RMS tracking error of the last completed gait cycle"},
        lambda sample: sample.supervised["assessment"],
        wiring={
            # the set point comes from the assessment, not from GaitReference's fixed schedule (D24)
            "controller.P0_ref": "assessment.P0_ref", "controller.dP0_ref": "assessment.dP0_ref",
            # the assessment sees what the controller sees: the measured angle
            "assessment.theta": "sensors.theta_meas"},
        # the assist scenario's module that sets the set point (D24), when its setup has one
        present=lambda s: getattr(s, "assessment", None) is not None,
        phase="supervise", law=_assess_law, law_params=lambda s: s.assessment,
        page=Page("""\
Sampled every `period` (100 Hz) with zero-order hold (D24). Over each gait cycle (1/`gait_frequency`)
it takes e_rms, the RMS of θ − θ_ref, and at the cycle's last sample updates its target
T ← clamp(`P_min` + `forgetting`·(T − `P_min`) + `gain`·max(0, e_rms − `tolerance`), `P_min`, `P_max`)
(an error-based assist-as-needed law with a forgetting factor, Emken et al. 2005). The set point
P0_ref starts at `P_start` and moves towards T by at most `rate_limit`·`period` per sample;
dP0_ref is its slope to the next sample. Outputs depend on the state only (no direct feedthrough).""", dict(
        inputs={"theta": lambda t: 0.5 + 0.03 * (t > 5.0), "theta_ref": lambda t: 0.5 + 0 * t},
        outputs=["P0_ref", "dP0_ref", "P0_target", "error_rms"], stop=20.0, step=0.01, start={"P_start": 270e3}))),
]
"""The closed loop, in the order of the co-simulation system's components (and of an SSP's)."""

COLUMN_ORDER = ("knee", "muscle_pressure", "valve", "muscle_force", "sensors", "controller", "reference", "human")
"""The stages whose signals lead ``results.csv``, in this order (the columns' order since the first
release); the other stages' follow in :data:`LOOP`'s order."""


def stage(instance: str) -> Stage:
    """The row of an instance."""
    for s in LOOP:
        if s.instance == instance:
            return s
    raise PmexoError(f"no stage {instance!r} in the loop; the stages are {[s.instance for s in LOOP]}")


def stages_for(setup) -> list[Stage]:
    """The stages in a scenario's loop: every row that is not optional, and the optional ones it has."""
    return [s for s in LOOP if s.in_loop(setup)]


def _column_order(stages: Sequence[Stage]) -> list[Stage]:
    lead = [s for name in COLUMN_ORDER for s in stages if s.instance == name]
    return lead + [s for s in stages if s.instance not in COLUMN_ORDER]


def signal_table(stages: Sequence[Stage]) -> dict[str, tuple[str, str]]:
    """Recorded column -> (unit, meaning) of ``stages``, in the columns' order; the unit is the
    FMU port's (an FMU's model description carries the same)."""
    out = {}
    for s in _column_order(stages):
        ports = {p.name: p for p in s.ports() if p.causality == "output"}
        for var, meaning in s.signals.items():
            if var not in ports:
                raise PmexoError(f"stage {s.instance!r} records {var!r}, which is no output of {s.model}")
            out[f"{s.instance}.{var}"] = (ports[var].unit, meaning)
    return out


SIGNALS = signal_table([s for s in LOOP if not s.optional])
"""Recorded signal -> (unit, meaning) of the stages every scenario has."""
ALL_SIGNALS = signal_table(LOOP)
"""Recorded signal -> (unit, meaning) of every stage, the optional ones included."""
COMPONENTS = {s.instance: s.model for s in LOOP if not s.optional}
"""Instance name -> FMU model name of each component every scenario has."""


def columns_for(setup) -> tuple[str, ...]:
    """The recorded columns of a scenario's run: ``time``, then the signals of its stages."""
    return ("time",) + tuple(signal_table(stages_for(setup)))


def optional_columns() -> tuple[str, ...]:
    """The columns only a run with an optional stage records."""
    return tuple(c for c in ALL_SIGNALS if c not in SIGNALS)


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


def wiring_exceptions(stages: Sequence[Stage]) -> dict[str, str]:
    """The wiring exceptions of ``stages``, merged in the loop's order."""
    out: dict[str, str] = {}
    for s in stages:
        out.update(s.wiring)
    return out


def connections(stages: Sequence[Stage]) -> list[tuple[str, str]]:
    """The connections (source, target) of a loop of ``stages``, by port name (see
    :func:`wire_by_name`); the same whichever of its models fills a role."""
    return wire_by_name({s.instance: s.ports() for s in stages}, wiring_exceptions(stages))


def driver(columns: Sequence[str], target: str) -> str:
    """The column of the output that drives the input ``target`` in the loop that recorded ``columns``
    (the stages not optional, and the optional ones whose signals were recorded)."""
    recorded = set(columns)
    stages = [s for s in LOOP if not s.optional or any(f"{s.instance}.{v}" in recorded for v in s.signals)]
    for source, t in connections(stages):
        if t == target:
            return source
    raise PmexoError(f"no output drives {target} in the loop")


def p0_column(columns) -> str:
    """The column of the set point the controller received (from the wiring of the recorded loop)."""
    return driver(columns, "controller.P0_ref")


THETA = "knee.theta"
THETA_REF = "reference.theta_ref"
P_F = "muscle_pressure.P_F"
P_E = "muscle_pressure.P_E"
P0_REF = "reference.P0_ref"
TAU_H = "human.tau_h"
