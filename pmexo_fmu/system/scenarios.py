"""The paper's experiments as scenarios: named parameter sets that expand to a
complete closed loop (plant, controller, sources, initial state, stop time).

Every engine (the monolithic reference, the co-simulation) builds its run from a
:class:`ScenarioSetup`, so both engines run the same experiment.

- ``gait``: Fig 3. One subject, 0.2 Hz gait, average pressure 200 -> 320 -> 360 kPa.
- ``compliance``: Fig 4. A subject S1-S5 at one average pressure, relaxed or obstructing.
- ``bandwidth``: Fig 5. The Fig 3 subject at 360 kPa at one gait frequency.
- ``assist``: beyond the paper (D24). A training run in which the subject goes from passive
  to active, the average pressure set by the GaitAssessment module or held fixed.

Standard library only.
"""

from __future__ import annotations

import difflib
import math
import numbers
from dataclasses import dataclass, field
from typing import Any, Sequence

from pmexo_fmu.system.bus import PARAMETERS as BUS_PARAMETERS, BusParams, bus_params
from pmexo_fmu.system.controller_fmus import CONTROLLER_FMUS
from pmexo_fmu.system.controller_fmus import DEFAULT as CONTROLLER_DEFAULT
from pmexo_fmu.errors import ParameterError, ScenarioError
from pmexo_fmu.components.gait_assessment.model import AssessmentParams
from pmexo_fmu.components.shared.bounds import check_start_state
from pmexo_fmu.components.sliding_mode_controller.model import (
    ACCELERATION_SOURCES,
    ROBUST_GAINS,
    SATURATIONS,
    SURFACES,
    ControllerParams,
)
from pmexo_fmu.components.muscle_force.model import K_SWITCHES, ForceParams
from pmexo_fmu.components.shared.plant import PlantParams, PlantState, plant_signals
from pmexo_fmu.components.sensors.model import SENSOR_MODES, SensorParams
from pmexo_fmu.components.gait_reference.model import HARMONICS, GaitReference, PressureSchedule
from pmexo_fmu.components.human_torque.model import HUMAN_MODES, SUBJECTS, HumanTorque, leg_segment
from pmexo_fmu.components.valve_flow.model import VALVE_MODELS, ValveParams

SUBJECT_CHOICES = ("none",) + tuple(SUBJECTS)
CONTROLLER_LEGS = ("none", "subject")
"""What the controller's plant model holds (D27): TABLE I's mechanism alone, or the mechanism with
the subject's leg from their height and weight (Winter's proportions, D17)."""
LEG_INERTIA_UNCERTAINTY = 0.3
"""Relative uncertainty of a leg's inertia from anthropometric proportions (assumption, D27): with
``controller_leg=subject`` the robust gain serves the modelled leg's inertia within +-30 %."""
MIN_METRICS_WINDOW = 1.0
"""Shortest stretch after the settling cycles, s, that error metrics are computed over (100
controller samples); a run without settling is measured whole, however short."""
_SENSORS, _HUMAN, _CTRL, _VALVE, _FORCE = SensorParams(), HumanTorque(), ControllerParams(), ValveParams(), ForceParams()
_ASSESS = AssessmentParams()
"""Defaults of the model: the scenario parameters restate none of them."""


@dataclass(frozen=True)
class ParamSpec:
    """One scenario parameter: its default, how to read it from text, what it means."""

    name: str
    default: Any
    help: str
    kind: type = float
    choices: tuple = ()

    def parse(self, text: str, scenario: str) -> Any:
        if self.kind is str:
            value = text
        else:
            try:
                value = self.kind(text)
            except ValueError:
                raise ScenarioError(
                    f"scenario {scenario!r}: parameter {self.name!r} expects {self.kind.__name__}, got {text!r}"
                ) from None
        return self.check(value, scenario)

    def check(self, value: Any, scenario: str) -> Any:
        if self.kind is str and not isinstance(value, str):
            raise ScenarioError(f"scenario {scenario!r}: parameter {self.name!r} expects text, got {value!r}")
        if self.choices and value not in self.choices:
            hint = closest(str(value), [str(c) for c in self.choices])
            raise ScenarioError(
                f"scenario {scenario!r}: parameter {self.name!r} = {value!r} is not one of {list(self.choices)}"
                + (f" ({hint})" if hint.startswith("did you mean") else "")
            )
        if self.kind in (float, int):
            # a bool, a text or a list is not a number here, and a fraction is not an integer:
            # never coerced (True would run as 1.0, 6.5 harmonics as 6); a numpy scalar is a number
            # (numbers.Real: np.float32(8.0), np.int64(6)), a bool or a numpy bool is not
            real = isinstance(value, numbers.Real) and not isinstance(value, bool)  # np.bool_ is not numbers.Real
            integral = real and (isinstance(value, numbers.Integral) or float(value).is_integer())
            if not real or (self.kind is int and not integral):
                raise ScenarioError(
                    f"scenario {scenario!r}: parameter {self.name!r} expects {self.kind.__name__}, got {value!r}"
                )
            value = self.kind(value)
            if not math.isfinite(value):
                raise ScenarioError(f"scenario {scenario!r}: parameter {self.name!r} = {value!r} must be finite")
        return value


def _specs(*specs: ParamSpec) -> dict[str, ParamSpec]:
    return {s.name: s for s in specs}


COMMON = _specs(
    ParamSpec("gait_frequency_hz", GaitReference().frequency, "gait-cycle frequency, Hz (Fig 3: 0.2)"),
    ParamSpec("subject", "fig3", "subject whose leg is strapped to the joint (none: the mechanism alone)",
              str, SUBJECT_CHOICES),
    ParamSpec("human", _HUMAN.mode, "relaxed, or obstruct the flexion during a window of each cycle",
              str, HUMAN_MODES),
    ParamSpec("obstruct_torque_nm", _HUMAN.magnitude, "resisting torque at full effort, N m (assumed: the paper gives none)"),
    ParamSpec("obstruct_start", _HUMAN.start, "obstruction window start, fraction of the gait cycle (start of swing)"),
    ParamSpec("obstruct_end", _HUMAN.end, "obstruction window end, fraction of the gait cycle (maximum flexion)"),
    ParamSpec("obstruct_ramp", _HUMAN.ramp, "rise and fall of the obstruction, fraction of the gait cycle"),
    ParamSpec("valve", _VALVE.model, "plant valve: ideal area, or deadband (eq 51 through a 4.745-5.255 V dead band)",
              str, VALVE_MODELS),
    ParamSpec("acceleration", _CTRL.acceleration,
              "theta'' in sigma1: the measured acceleration (eq 31, D11) or the controller's model value (eq 21)",
              str, ACCELERATION_SOURCES),
    ParamSpec("sensors", _SENSORS.mode, "1 kHz sensing: ideal (the plant's own values) or realistic "
              "(quantised angle, noisy pressures, filtered differences; D21)", str, SENSOR_MODES),
    ParamSpec("angle_quantum_deg", round(math.degrees(_SENSORS.angle_quantum), 6),
              "realistic sensing: encoder resolution, deg (assumed 12 bits per turn)"),
    ParamSpec("pressure_noise_kpa", _SENSORS.pressure_noise / 1e3,
              "realistic sensing: standard deviation of the pressure noise, kPa (assumed)"),
    ParamSpec("velocity_cutoff_hz", _SENSORS.velocity_cutoff,
              "realistic sensing: cutoff of the velocity filter, Hz (assumed)"),
    ParamSpec("acceleration_cutoff_hz", _SENSORS.acceleration_cutoff,
              "realistic sensing: cutoff of the acceleration filter, Hz (assumed)"),
    ParamSpec("sensor_seed", _SENSORS.seed, "realistic sensing: seed of the pressure noise", int),
    ParamSpec("k_switch", _FORCE.k_switch, "K(P) piece switch: paper (2 bar, a jump) or continuous (~1.818 bar)",
              str, K_SWITCHES),
    ParamSpec("supply_kpa", _VALVE.P_s / 1e3, "supply pressure, kPa gauge (TABLE I, D7)"),
    ParamSpec("harmonics", HARMONICS, "Fourier harmonics of the gait reference fit", int),
    ParamSpec("lam", _CTRL.lam, "SMC sliding-surface bandwidth lambda, 1/s"),
    ParamSpec("k1", _CTRL.k1, "SMC robust gain of sigma1, rad/s^3"),
    ParamSpec("phi1", _CTRL.phi1, "SMC boundary layer of sigma1, rad/s^2"),
    ParamSpec("k2", _CTRL.k2, "SMC robust gain of sigma2, Pa/s"),
    ParamSpec("phi2", _CTRL.phi2, "SMC boundary layer of sigma2, Pa"),
    ParamSpec("controller_rate_hz", 1.0 / _CTRL.period, "controller sampling rate, Hz"),
    ParamSpec("surface", _CTRL.surface, "SMC sigma1: standard (eq 31) or integral, (d/dt + lambda)^3 of the "
              "integral of e (D23; the surface the paper rejects for safety)", str, SURFACES),
    ParamSpec("integral_limit_deg_s", math.degrees(_CTRL.integral_limit),
              "integral surface: anti-windup clamp of the integral of e, deg s (0: none)"),
    ParamSpec("controller", CONTROLLER_DEFAULT, "the controller FMU of a co-simulation: python (SlidingModeController) "
              "or c (SlidingModeControllerC, the same law in C with no Python)", str, tuple(CONTROLLER_FMUS)),
    ParamSpec("robust_gain", _CTRL.robust_gain, "SMC sigma1 robust gain: eq49 (k1 sized by eq 43-49 for the "
              "range of strapped legs, D27) or table (TABLE I's k1/phi1 as printed)", str, ROBUST_GAINS),
    ParamSpec("controller_leg", CONTROLLER_LEGS[0], "the SMC's plant model: none (TABLE I's mechanism) or "
              "subject (with the subject's leg from their height and weight, D27)", str, CONTROLLER_LEGS),
    ParamSpec("sensing_delay_ms", 0.0, "transport delay from the sensors to the controller, ms, a whole number of "
              "sensing periods (0: none; the co-simulation puts a Delay FMU on those connections)"),
    ParamSpec("actuation_delay_ms", 0.0, "transport delay from the controller to the valves, ms, a whole number of "
              "sensing periods (0: none)"),
    ParamSpec("jitter_ms", 0.0, "largest deviation of each sample's delay on a delayed bus, ms, uniform and at most "
              "its delay (samples stay in order)"),
    ParamSpec("bus_seed", 1, "seed of the buses' jitter (the sensing bus; the actuation bus takes seed + 1)", int),
    ParamSpec("saturation", _CTRL.saturation, "SMC command beyond the valves: pressure (sigma2 kept first, "
              "then sigma1; D25), scale (the flow vector scaled) or clip (each area clipped on its own)",
              str, SATURATIONS),
)


@dataclass(frozen=True)
class Scenario:
    """A named experiment: its own parameters on top of :data:`COMMON`."""

    name: str
    description: str
    own: dict[str, ParamSpec]
    overrides: dict[str, Any] = field(default_factory=dict)
    """Defaults of common parameters that differ in this scenario."""

    @property
    def specs(self) -> dict[str, ParamSpec]:
        specs = dict(COMMON)
        specs.update(self.own)
        return specs

    def defaults(self) -> dict[str, Any]:
        d = {k: s.default for k, s in self.specs.items()}
        d.update(self.overrides)
        return d


SCENARIOS = {
    "gait": Scenario(
        "gait",
        "Fig 3: gait tracking while the average-pressure set point steps 200 -> 320 -> 360 kPa",
        _specs(
            ParamSpec("p0_schedule_kpa", "0:200,10:320,20:360",
                      "average-pressure set points as TIME_S:KPA pairs", str),
            ParamSpec("p0_ramp_s", 0.0, "duration of each set-point change, s (0: a true step)"),
            ParamSpec("stop_time_s", 30.0, "simulated time, s"),
            ParamSpec("settle_cycles", 0.0, "gait cycles left out of the error metrics at the start"),
        ),
    ),
    "compliance": Scenario(
        "compliance",
        "Fig 4: one subject at one average pressure, relaxed or obstructing the flexion",
        _specs(
            ParamSpec("p0_kpa", 360.0, "average-pressure set point, kPa gauge (Fig 4: 360, 270, 180)"),
            ParamSpec("cycles", 3.0, "gait cycles simulated (rounded up to the controller period)"),
            ParamSpec("settle_cycles", 1.0, "gait cycles left out of the error metrics at the start"),
        ),
        overrides={"subject": "S1"},
    ),
    "assist": Scenario(
        "assist",
        "beyond the paper (D24): a training run, the subject passive then active; the average pressure set by "
        "the GaitAssessment module (assist-as-needed) or fixed",
        _specs(
            ParamSpec("assessment", "on", "on: GaitAssessment sets P0 from the tracking error; off: P0 fixed at "
                      "p0_kpa", str, ("on", "off")),
            ParamSpec("p0_kpa", _ASSESS.P_start / 1e3, "fixed set point, and the module's start, kPa gauge"),
            ParamSpec("p_min_kpa", _ASSESS.P_min / 1e3, "the module's lowest set point, kPa gauge"),
            ParamSpec("p_max_kpa", _ASSESS.P_max / 1e3, "the module's highest set point, kPa gauge"),
            ParamSpec("aan_tolerance_deg", round(math.degrees(_ASSESS.tolerance), 9),
                      "per-cycle RMS error that asks for no assistance, deg (assumed, D24)"),
            ParamSpec("aan_gain_kpa_per_deg", round(_ASSESS.gain * math.radians(1.0) / 1e3, 9),
                      "target rise per deg of RMS error above the tolerance, kPa (assumed, D24)"),
            ParamSpec("aan_forgetting", _ASSESS.forgetting, "forgetting factor per gait cycle (assumed, D24)"),
            ParamSpec("aan_rate_kpa_s", _ASSESS.rate_limit / 1e3, "largest slope of the set point, kPa/s (D24)"),
            ParamSpec("active_gain", 1.0, "share of their own leg's torque along the reference the subject gives "
                      "when fully active"),
            ParamSpec("active_start_cycles", 4.0, "gait cycle at which the subject starts to become active"),
            ParamSpec("active_end_cycles", 16.0, "gait cycle at which the subject is fully active"),
            ParamSpec("cycles", 24.0, "gait cycles of the training run"),
            ParamSpec("settle_cycles", 0.0, "gait cycles left out of the error metrics at the start"),
        ),
    ),
    "bandwidth": Scenario(
        "bandwidth",
        "Fig 5: the Fig 3 subject at 360 kPa, at one gait frequency (0.2-0.7 Hz)",
        _specs(
            ParamSpec("p0_kpa", 360.0, "average-pressure set point, kPa gauge"),
            ParamSpec("cycles", 3.0, "gait cycles simulated (rounded up to the controller period)"),
            ParamSpec("settle_cycles", 1.0, "gait cycles left out of the error metrics at the start"),
        ),
    ),
}


@dataclass(frozen=True)
class ScenarioSetup:
    """Everything an engine needs to run one experiment."""

    name: str
    values: dict[str, Any]
    plant: PlantParams
    controller: ControllerParams
    sensors: SensorParams
    reference: GaitReference
    schedule: PressureSchedule
    human: HumanTorque
    stop_time: float
    metrics_start: float
    """Time from which tracking metrics are computed, s."""
    initial_state: PlantState
    initial_modes: tuple[bool, bool] = (True, True)
    assessment: AssessmentParams | None = None
    """The GaitAssessment module that sets P0 (the ``assist`` scenario, D24); None: the schedule does."""
    bus: BusParams = BusParams()
    """Transport delay and jitter on the sensing and actuation connections (none by default)."""


def parse_schedule(text: str, scenario: str = "gait") -> tuple[tuple[float, float], ...]:
    """``"0:200,10:320"`` -> ((0.0, 200e3), (10.0, 320e3)): TIME_S:KPA pairs to (s, Pa)."""
    try:
        return PressureSchedule.parse_levels(text, 1.0e3)
    except ValueError as exc:
        raise ScenarioError(f"scenario {scenario!r}: p0_schedule_kpa: {exc}") from None


def resolve(name: str, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """A scenario's parameter values: defaults, then ``overrides`` (text or values)."""
    if not isinstance(name, str):
        raise ScenarioError(f"a scenario is named by text ({', '.join(SCENARIOS)}), not {name!r}")
    bad = [k for k in (overrides or {}) if not isinstance(k, str)]
    if bad:
        raise ScenarioError(f"scenario {name!r}: a parameter is named by text ('pmexo scenarios {name}' lists them), "
                            f"not {bad[0]!r}")
    if name not in SCENARIOS:
        raise ScenarioError(f"unknown scenario {name!r}; {closest(name, SCENARIOS)}")
    sc = SCENARIOS[name]
    specs = sc.specs
    values = sc.defaults()
    for key, value in (overrides or {}).items():
        if key not in specs:
            raise ScenarioError(f"scenario {name!r} has no parameter {key!r}; {closest(key, specs)} "
                                f"('pmexo scenarios {name}' lists them all)")
        spec = specs[key]
        values[key] = spec.parse(value, name) if isinstance(value, str) else spec.check(value, name)
    return values


def parse_grid(items: Sequence[str]) -> dict[str, list[str]]:
    """``["p0_kpa=180,270", "subject=S1,S2"]`` -> {"p0_kpa": ["180", "270"], ...}."""
    grid: dict[str, list[str]] = {}
    for item in items:
        key, sep, values = item.partition("=")
        vals = [v.strip() for v in values.split(",")]
        if not sep or not key.strip() or not all(vals):
            raise ScenarioError(f"--grid expects KEY=V1,V2,..., got {item!r}")
        if key.strip() in grid:
            raise ScenarioError(f"--grid {key.strip()!r} is given twice")
        grid[key.strip()] = vals
    return grid


def _positive(name: str, values: dict, key: str, strict: bool = True) -> float:
    v = values[key]
    if (strict and not v > 0) or (not strict and not v >= 0):
        raise ScenarioError(f"scenario {name!r}: parameter {key!r} = {v!r} must be {'>' if strict else '>='} 0")
    return v


def build(name: str, overrides: dict[str, Any] | None = None, stop_time: float | None = None) -> ScenarioSetup:
    """Expand a scenario into a :class:`ScenarioSetup`, checking every value.

    ``stop_time`` (s) overrides the scenario's own duration. What a scenario's loop holds
    follows from the parameters it declares, never from its name: ``p0_schedule_kpa`` gives a
    set-point schedule (else ``p0_kpa`` a constant set point), ``stop_time_s`` the duration (else
    ``cycles``), ``active_gain`` a subject who becomes active, ``assessment`` = on the GaitAssessment
    module (D24).
    """
    v = resolve(name, overrides)
    f = _positive(name, v, "gait_frequency_hz")
    rate = _positive(name, v, "controller_rate_hz")
    P_s = _positive(name, v, "supply_kpa") * 1.0e3
    try:
        plant, model, j_range = _plant(name, v, P_s)
        controller = ControllerParams(
            lam=v["lam"], k1=v["k1"], phi1=v["phi1"], k2=v["k2"], phi2=v["phi2"],
            period=1.0 / rate, acceleration=v["acceleration"], model=model, surface=v["surface"],
            integral_limit=math.radians(v["integral_limit_deg_s"]), saturation=v["saturation"],
            robust_gain=v["robust_gain"], J_plant_min=j_range[0], J_plant_max=j_range[1],
        )
        sensors = _sensors(name, v)
        for key in BUS_PARAMETERS:
            _positive(name, v, key, strict=False)
        bus = bus_params(name, v, sensors.period)
        reference = GaitReference.fit(f, v["harmonics"])
        active = _active(v, f, plant)
        assessment = _assessment(v, f, controller.period)
        human = HumanTorque(
            mode=v["human"], magnitude=v["obstruct_torque_nm"], start=v["obstruct_start"],
            end=v["obstruct_end"], ramp=v["obstruct_ramp"], frequency=f, **active,
        )
        schedule, duration = _schedule_and_duration(name, v, f, controller.period)
    except ParameterError as exc:
        named = _MODEL_FIELDS.get((exc.owner, exc.name))
        if named in v:
            raise ScenarioError(f"scenario {name!r}: parameter {named!r} = {v[named]!r} is invalid: "
                                f"{exc.requirement}") from None
        raise ScenarioError(f"scenario {name!r}: {exc}") from None
    _check_schedule(name, schedule, P_s, "p0_schedule_kpa" if "p0_schedule_kpa" in v else "p0_kpa")
    _check_sampling(name, v, f, rate)
    if stop_time is not None:
        duration = stop_time
    if not (math.isfinite(duration) and duration > 0.0):
        raise ScenarioError(f"scenario {name!r}: stop time {duration!r} s must be > 0")
    settle = _positive(name, v, "settle_cycles", strict=False) / f
    if settle > 0.0 and duration - settle < MIN_METRICS_WINDOW:
        raise ScenarioError(
            f"scenario {name!r}: settle_cycles = {v['settle_cycles']!r} leaves {max(duration - settle, 0.0):g} s of "
            f"the {duration:g} s run to measure; the error metrics need at least {MIN_METRICS_WINDOW:g} s after the "
            "settling (run longer, or --set settle_cycles=0)")
    x0 = equilibrium_state(plant, reference, schedule(0.0)[0], name)
    check_start_state(x0, plant, name, ("supply_kpa", "p0_schedule_kpa" if "p0_schedule_kpa" in v else "p0_kpa"))
    return ScenarioSetup(
        name=name, values=v, plant=plant, controller=controller, sensors=sensors, reference=reference,
        schedule=schedule, human=human, stop_time=duration, metrics_start=min(settle, duration),
        initial_state=x0, assessment=assessment, bus=bus,
    )


def _plant(name: str, v: dict, P_s: float) -> tuple[PlantParams, PlantParams, tuple[float, float]]:
    """The plant (with the subject's leg and the valve model), the controller's model of it, and
    the inertia range its robust gain serves (D27)."""
    base = PlantParams().with_changes(
        valve={"P_s": P_s},
        force={"k_switch": v["k_switch"]},
    )
    model = base  # by default the controller keeps TABLE I's plant (J, G), with the same reading
    plant = base
    j_range = (_CTRL.J_plant_min, _CTRL.J_plant_max)  # the mechanism alone up to the heaviest subject's leg
    leg = leg_segment(SUBJECTS[v["subject"]]) if v["subject"] != "none" else None
    if leg is not None:
        plant = plant.with_changes(load={"J": base.load.J + leg.inertia, "G": base.load.G + leg.gravity_torque})
    if v["controller_leg"] == "subject":
        if leg is None:
            raise ScenarioError(f"scenario {name!r}: parameter 'controller_leg' = 'subject' needs a subject's height "
                                "and weight, and 'subject' is 'none': choose a subject, or controller_leg=none")
        model = plant
        u = LEG_INERTIA_UNCERTAINTY
        j_range = (base.load.J + (1.0 - u) * leg.inertia, base.load.J + (1.0 + u) * leg.inertia)
    return plant.with_changes(valve={"model": v["valve"]}), model, j_range


def _sensors(name: str, v: dict) -> SensorParams:
    quantum = _positive(name, v, "angle_quantum_deg", strict=False)
    _positive(name, v, "pressure_noise_kpa", strict=False)
    nyquist = 0.5 / _SENSORS.period
    for key in ("velocity_cutoff_hz", "acceleration_cutoff_hz"):
        if not 0.0 < v[key] < nyquist:
            raise ScenarioError(f"scenario {name!r}: parameter {key!r} = {v[key]!r} must be > 0 and below the "
                                f"Nyquist rate {nyquist:g} Hz of the {1.0 / _SENSORS.period:g} Hz sensing")
    return SensorParams(
        mode=v["sensors"],
        # the default quantum is the encoder's exact 2*pi/counts, not its rounded degrees
        angle_quantum=_SENSORS.angle_quantum if quantum == COMMON["angle_quantum_deg"].default
        else math.radians(quantum),
        pressure_noise=v["pressure_noise_kpa"] * 1.0e3, velocity_cutoff=v["velocity_cutoff_hz"],
        acceleration_cutoff=v["acceleration_cutoff_hz"], seed=v["sensor_seed"],
    )


def _active(v: dict, f: float, plant: PlantParams) -> dict[str, Any]:
    """The subject's own torque along the reference, for a scenario with ``active_gain`` (D24)."""
    if "active_gain" not in v:
        return {}
    leg = leg_segment(SUBJECTS[v["subject"]]) if v["subject"] != "none" else None
    return dict(active_gain=v["active_gain"], active_start=v["active_start_cycles"] / f,
                active_end=v["active_end_cycles"] / f, leg_inertia=leg.inertia if leg else 0.0,
                leg_gravity=leg.gravity_torque if leg else 0.0, theta_h=plant.load.theta_h,
                harmonics=v["harmonics"])


def _assessment(v: dict, f: float, period: float) -> AssessmentParams | None:
    """The GaitAssessment module, for a scenario whose ``assessment`` is on (D24); None: the schedule
    sets the set point."""
    if v.get("assessment") != "on":
        return None
    return AssessmentParams(
        P_min=v["p_min_kpa"] * 1e3, P_max=v["p_max_kpa"] * 1e3, P_start=v["p0_kpa"] * 1e3,
        tolerance=math.radians(v["aan_tolerance_deg"]),
        gain=v["aan_gain_kpa_per_deg"] * 1e3 / math.radians(1.0), forgetting=v["aan_forgetting"],
        rate_limit=v["aan_rate_kpa_s"] * 1e3, frequency=f, period=period)


def _schedule_and_duration(name: str, v: dict, f: float, period: float) -> tuple[PressureSchedule, float]:
    """The set point (a schedule, or the constant ``p0_kpa``) and the duration (``stop_time_s``, or
    whole ``cycles`` rounded up to the controller's sampling period)."""
    if "p0_schedule_kpa" in v:
        schedule = PressureSchedule(parse_schedule(v["p0_schedule_kpa"], name), ramp=v["p0_ramp_s"])
    else:
        schedule = PressureSchedule.constant(v["p0_kpa"] * 1.0e3)
    if "stop_time_s" in v:
        return schedule, v["stop_time_s"]
    n = math.ceil(_positive(name, v, "cycles") / f / period - 1e-9)
    return schedule, n * period


_MODEL_FIELDS = {("PressureSchedule", "ramp"): "p0_ramp_s", ("PressureSchedule", "levels"): "p0_schedule_kpa",
                 ("GaitReference", "harmonics"): "harmonics", ("GaitReference", "frequency"): "gait_frequency_hz"}
"""The scenario parameter a model field comes from, to name it in a refusal."""


def _check_sampling(name: str, v: dict, f: float, rate: float) -> None:
    """What a controller sampled at ``rate`` can do (Nyquist): follow the reference's highest
    harmonic, realise a sliding surface of bandwidth ``lam``; and what the sensing can read."""
    sensing = 1.0 / _SENSORS.period
    n = rate and sensing / rate
    if rate > sensing or abs(n - round(n)) > 1e-9:
        raise ScenarioError(f"scenario {name!r}: parameter 'controller_rate_hz' = {rate:g} Hz must divide the "
                            f"{sensing:g} Hz sensing rate (the controller reads the latest sensor sample)")
    top = f * v["harmonics"]
    if not top < rate / 2:
        raise ScenarioError(f"scenario {name!r}: parameter 'gait_frequency_hz' = {f:g} Hz with 'harmonics' = "
                            f"{v['harmonics']} puts the reference's highest harmonic at {top:g} Hz, not below the "
                            f"Nyquist rate {rate / 2:g} Hz of the {rate:g} Hz controller")
    if not v["lam"] < math.pi * rate:
        raise ScenarioError(f"scenario {name!r}: parameter 'lam' = {v['lam']!r} 1/s is not below the controller's "
                            f"Nyquist frequency pi x controller_rate_hz = {math.pi * rate:g} rad/s: a sampled "
                            "controller cannot realise that sliding-surface bandwidth")
    if not v["pressure_noise_kpa"] < v["supply_kpa"]:
        raise ScenarioError(f"scenario {name!r}: parameter 'pressure_noise_kpa' = {v['pressure_noise_kpa']!r} must be "
                            f"below 'supply_kpa' = {v['supply_kpa']!r}: a sensor noisier than the whole range "
                            "measures nothing")
    if not v["angle_quantum_deg"] < 360.0:
        raise ScenarioError(f"scenario {name!r}: parameter 'angle_quantum_deg' = {v['angle_quantum_deg']!r} must be "
                            "below 360 deg: an encoder step of a whole turn measures nothing")


def _check_schedule(name: str, schedule: PressureSchedule, P_s: float, source: str = "p0_kpa") -> None:
    for t, p in schedule.levels:
        if p >= P_s:
            raise ScenarioError(
                f"scenario {name!r}: average-pressure set point {p / 1e3:g} kPa (at t = {t:g} s, parameter "
                f"{source!r}) is not below the supply pressure, parameter 'supply_kpa' = {P_s / 1e3:g} kPa"
            )
    if schedule.levels[0][0] > 0.0:
        raise ScenarioError(f"scenario {name!r}: the first set point must start at t <= 0 s")


def equilibrium_state(plant: PlantParams, reference: GaitReference, P0: float, name: str = "") -> PlantState:
    """Start on the reference: theta, theta' of the reference at t = 0, and the two
    pressures around ``P0`` whose torque gives the reference's acceleration there.

    Solved by bisection on the pressure difference (the torque rises with P_F - P_E).
    """
    r = reference(0.0)

    def residual(dp: float) -> float:
        x = PlantState(r.theta, r.dtheta, P0 + dp, P0 - dp)
        return plant_signals(x, 0.0, 0.0, 0.0, (True, True), plant).ddtheta - r.ddtheta

    lo, hi = -P0, P0
    f_lo, f_hi = residual(lo), residual(hi)
    if f_lo > 0.0 or f_hi < 0.0:
        raise ScenarioError(
            f"scenario {name!r}: the reference start ({math.degrees(r.theta):.2f} deg, accelerating at "
            f"{r.ddtheta:.3g} rad/s^2 at gait_frequency_hz = {reference.frequency:g} Hz) cannot be held at "
            f"{P0 / 1e3:g} kPa average pressure (no split of the pressures balances its torque): lower the "
            "parameter 'gait_frequency_hz' or change the set point"
        )
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if residual(mid) > 0.0:
            hi = mid
        else:
            lo = mid
    dp = 0.5 * (lo + hi)
    return PlantState(r.theta, r.dtheta, P0 + dp, P0 - dp)


def describe(name: str) -> str:
    """Text listing of one scenario and its parameters with defaults."""
    sc = SCENARIOS[name]
    d = sc.defaults()
    lines = [f"{name}: {sc.description}"]
    for key, spec in sorted(sc.specs.items()):
        choices = f" [{'|'.join(map(str, spec.choices))}]" if spec.choices else ""
        lines.append(f"  {key} = {d[key]!r}{choices}  {spec.help}")
    return "\n".join(lines)


def closest(name: str, names) -> str:
    """``did you mean 'x'?`` with the closest of ``names`` (difflib), else the choices."""
    names = list(names)
    tail = name.rpartition(".")[2]  # controller.lambda -> lambda
    same = [n for n in names if n.lower() == tail.lower()]  # C -> c
    starts = sorted((n for n in names if tail and n.startswith(tail)), key=len)  # p0 -> p0_kpa
    match = same[:1] or starts[:1] or difflib.get_close_matches(tail, names, n=1, cutoff=0.6)
    if match:
        return f"did you mean {match[0]!r}?"
    names = sorted(names)
    return f"choose one of: {', '.join(names)}" if len(names) <= 8 else f"none is close (of {len(names)})"


_UNITS = {"lam": "1/s", "k1": "rad/s^3", "phi1": "rad/s^2", "k2": "Pa/s", "phi2": "Pa",
          "p0_schedule_kpa": "s:kPa"}
_SUFFIX_UNITS = (("_kpa_per_deg", "kPa/deg"), ("_kpa_s", "kPa/s"), ("_deg_s", "deg s"), ("_kpa", "kPa"),
                 ("_hz", "Hz"), ("_nm", "N m"), ("_deg", "deg"), ("_s", "s"), ("cycles", "gait cycles"))


def parameter_unit(key: str) -> str | None:
    """A scenario parameter's unit, from its name (``p0_kpa`` -> kPa); None: a number or a choice."""
    if key in _UNITS:
        return _UNITS[key]
    return next((u for suffix, u in _SUFFIX_UNITS if key.endswith(suffix)), None)


def scenario_info(name: str) -> dict[str, Any]:
    """One scenario as data: its description and, per parameter, its default, unit,
    type, choices and description (what ``pmexo scenarios --json`` prints)."""
    if name not in SCENARIOS:
        raise ScenarioError(f"unknown scenario {name!r}; {closest(name, SCENARIOS)}")
    sc = SCENARIOS[name]
    d = sc.defaults()
    return {"description": sc.description, "parameters": {
        key: {"default": d[key], "unit": parameter_unit(key), "type": spec.kind.__name__,
              "choices": list(spec.choices) or None, "description": spec.help}
        for key, spec in sorted(sc.specs.items())}}
