"""The model's parameters as FMU parameter ports, each bound to the dataclass field it sets.

A :class:`Group` declares, once, which FMU parameter sets which field of one model
dataclass (with a unit, a range, a description and its source), and derives from
that one declaration the ports (start values: the dataclass defaults, TABLE I and
the decisions D1-D25 of docs/model.md), the object an FMU builds from its
parameters (:meth:`Group.build`), and the parameter values that give a host's
object (:meth:`Group.values`). A field whose FMU form differs says how both ways:
the choices ``ValveParams.model``, ``ForceParams.k_switch``,
``ControllerParams.acceleration``, ``ControllerParams.surface``, ``SensorParams.mode`` and ``HumanTorque.mode``
become Booleans, a set-point schedule becomes text; ``ControllerParams.saturation`` stays text.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Callable

from ..errors import ParameterError
from ..model.assessment import AssessmentParams
from ..model.common import P_GAUGE_MAX, GasParams, MuscleGeometry
from ..model.controller import ControllerParams
from ..model.force import ForceParams
from ..model.load import LoadParams
from ..model.plant import PlantParams
from ..model.sensors import SensorParams
from ..model.sources import HARMONICS, GaitReference, HumanTorque, PressureSchedule
from ..model.valve import ValveParams
from .base import Port


def _same(v):
    return v


@dataclass(frozen=True)
class Binding:
    """One FMU parameter bound to one field of a model dataclass."""

    port: Port
    field: str
    encode: Callable[[Any], Any] = _same
    """Field value -> FMU value."""
    decode: Callable[[Any], Any] = _same
    """FMU value -> field value."""


@dataclass(frozen=True)
class Group:
    """The FMU parameters of one model dataclass (see the module docstring)."""

    cls: type
    bindings: tuple[Binding, ...]
    factory: Callable[..., Any] | None = None
    """Builds the object from the decoded fields (default: ``cls`` itself)."""

    @property
    def ports(self) -> tuple[Port, ...]:
        return tuple(b.port for b in self.bindings)

    def build(self, slave, **extra):
        """The model object from a slave's parameter attributes (fields not bound keep their defaults)."""
        kw = {b.field: b.decode(getattr(slave, b.port.name)) for b in self.bindings}
        kw.update(extra)
        return (self.factory or self.cls)(**kw)

    def values(self, obj) -> dict[str, Any]:
        """The FMU parameter values that give ``obj``."""
        return {b.port.name: b.encode(getattr(obj, b.field)) for b in self.bindings}

    def __add__(self, other: "Group") -> "Group":
        """The same dataclass with more bound fields."""
        assert other.cls is self.cls
        return Group(self.cls, self.bindings + other.bindings, self.factory or other.factory)


def _defaults(cls) -> dict[str, Any]:
    obj = cls()
    return {f.name: getattr(obj, f.name) for f in fields(cls)}


def group(cls, *specs, factory=None, defaults=None) -> Group:
    """A :class:`Group` of ``cls`` from ``(field, unit, description, lo, hi)`` specs, or
    ``(field, unit, description, lo, hi, dict(port=, type=, encode=, decode=))``."""
    d = defaults if defaults is not None else _defaults(cls)
    out = []
    for spec in specs:
        name, unit, description, lo, hi, *rest = spec
        opt = rest[0] if rest else {}
        encode, decode = opt.get("encode", _same), opt.get("decode", _same)
        typ = opt.get("type", "Real")
        port = Port(opt.get("port", name), "parameter", unit if typ == "Real" else "", description,
                    encode(d[name]), lo, hi, typ)
        out.append(Binding(port, name, encode, decode))
    return Group(cls, tuple(out), factory)


def _choice(true_value: str, false_value: str) -> dict:
    """A two-way choice of a dataclass as a Boolean port."""
    return dict(type="Boolean", encode=lambda v: v == true_value,
                decode=lambda b: true_value if b else false_value)


_BOOL = dict(type="Boolean", encode=bool, decode=bool)
_INT = dict(type="Integer", encode=int, decode=int)

GAS = group(
    GasParams,
    ("gamma", "1", "ratio of specific heats of air (TABLE I)", 1.0, None),
    ("R", "J/(kg.K)", "specific gas constant of air (TABLE I)", 0.0, None),
    ("T", "K", "gas temperature (D8)", 0.0, None),
    ("P_atm", "Pa", "atmospheric pressure, absolute (TABLE I)", 0.0, None),
)
VALVE = group(
    ValveParams,
    ("A_max", "m2", "largest equivalent valve area (TABLE I)", 0.0, None),
    ("P_s", "Pa", "supply pressure, gauge (TABLE I, D7)", 0.0, P_GAUGE_MAX),
    ("C_f", "1", "discharge coefficient (D8)", 0.0, 1.0),
    ("C_r", "1", "critical pressure ratio, choked below (TABLE I)", 0.0, 1.0),
    ("laminar_ratio", "1", "pressure ratio above which the flow is linearised to zero (eq 11 regularised)", 0.0, 1.0),
)
"""The valve as the controller's model knows it: an ideal valve."""
VALVE_FLOW = VALVE + group(
    ValveParams,
    ("model", "", "valve opens by the voltage of eq 51 with a 4.745-5.255 V dead band (else: ideal area)", None, None,
     dict(port="deadband", **_choice("deadband", "ideal"))),
)
"""The plant's valve: ideal or with a dead band (D13)."""
GEOMETRY = group(
    MuscleGeometry,
    ("r", "m", "cable moment arm (TABLE I)", 0.0, None),
    ("theta_F0", "rad", "knee angle of zero flexor contraction (TABLE I)", None, None),
    ("theta_E0", "rad", "knee angle of zero extensor contraction (TABLE I)", None, None),
    ("a1", "m", "volume fit coefficient (eq 9, TABLE I)", None, None),
    ("a2", "m2", "volume fit coefficient (eq 9, TABLE I)", None, None),
    ("a3", "m3", "volume fit coefficient (eq 9, TABLE I)", 0.0, None),
    ("muscles_per_side", "", "muscles in parallel on each side", 1, None, _INT),
)
FORCE = group(
    ForceParams,
    ("F0", "N", "force law: force at zero contraction and pressure (eq 6)", None, None),
    ("F1", "N/bar", "force law: force per gauge bar (eq 6)", None, None),
    ("K0_low", "N/m", "force law: stiffness, low-pressure piece (eq 6)", None, None),
    ("K1_low", "N/(m.bar)", "force law: stiffness per bar, low-pressure piece (eq 6)", None, None),
    ("K0_high", "N/m", "force law: stiffness, high-pressure piece (eq 6)", None, None),
    ("K1_high", "N/(m.bar)", "force law: stiffness per bar, high-pressure piece (eq 6)", None, None),
    ("B0_inflation", "N.s/m", "force law: damping while inflating (eq 6)", None, None),
    ("B1_inflation", "N.s/(m.bar)", "force law: damping per bar while inflating (eq 6)", None, None),
    ("B0_deflation", "N.s/m", "force law: damping while deflating (eq 6)", None, None),
    ("B1_deflation", "N.s/(m.bar)", "force law: damping per bar while deflating (eq 6)", None, None),
    ("k_switch_bar", "bar", "gauge pressure of the K(P) switch as printed (eq 6)", None, None),
    ("k_switch", "", "switch K(P) where its pieces meet (~1.818 bar) instead of at k_switch_bar", None, None,
     dict(port="k_switch_continuous", **_choice("continuous", "paper"))),
    ("cable_slack", "", "clip each muscle's force at >= 0 (a cable cannot push)", None, None, _BOOL),
)
LOAD = group(
    LoadParams,
    ("J", "kg.m2", "moment of inertia about the knee (TABLE I: the mechanism)", 0.0, None),
    ("xi", "N.m.s/rad", "viscous friction (neglected in the paper)", 0.0, None),
    ("G", "N.m", "largest gravity torque (TABLE I, D6)", 0.0, None),
    ("theta_h", "rad", "thigh angle from the vertical (0 standing)", None, None),
    ("stop_extension", "rad", "end stop in extension (assumed: -5 deg, D20)", None, None),
    ("stop_flexion", "rad", "end stop in flexion (assumed: 110 deg, D20)", None, None),
    ("stop_stiffness", "N.m/rad", "stiffness of the end stops (assumed, D20)", 0.0, None),
    ("stop_damping", "N.m.s/rad", "damping of an engaged end stop (assumed, D20)", 0.0, None),
)
CONTROLLER = group(
    ControllerParams,
    ("lam", "1/s", "sliding-surface bandwidth lambda (TABLE I, D12)", 0.0, None),
    ("k1", "rad/s3", "robust gain of sigma1 (TABLE I)", 0.0, None),
    ("phi1", "rad/s2", "boundary layer of sigma1 (TABLE I)", 0.0, None),
    ("k2", "Pa/s", "robust gain of sigma2 (TABLE I, D12)", 0.0, None),
    ("phi2", "Pa", "boundary layer of sigma2 (TABLE I, D12)", 0.0, None),
    ("period", "s", "sampling period (100 Hz, section IV)", 0.0, None),
    ("acceleration", "", "use the input ddtheta (measured) in sigma1; false: the model acceleration (eq 21, D11)",
     None, None, dict(port="acceleration_measured", **_choice("measured", "model"))),
    ("surface", "", "integral sliding surface sigma1 = (d/dt + lam)^3 of the integral of e (D23); false: eq 31",
     None, None, dict(port="surface_integral", **_choice("integral", "standard"))),
    ("integral_limit", "rad.s", "anti-windup clamp of the integral of e (D23); 0: none", 0.0, None),
    ("robust_gain", "", "robust gain k1 times sqrt(J_plant_min J_plant_max)/J: eq 43-49 for the strapped legs "
     "(D27); false: k1 as printed (TABLE I)", None, None, dict(port="robust_gain_eq49", **_choice("eq49", "table"))),
    ("J_plant_min", "kg.m2", "lightest inertia about the knee the robust gain serves (D27: the mechanism)", 0.0, None),
    ("J_plant_max", "kg.m2", "heaviest inertia about the knee the robust gain serves (D27: with the heaviest "
     "subject's leg)", 0.0, None),
    ("saturation", "", "a command the valves cannot give: pressure (sigma2 kept first, then sigma1), "
     "scale (the flow vector scaled) or clip (each area clipped on its own) (D25)", None, None,
     dict(type="String")),
)
"""The controller's gains; its plant model comes from the model groups (:data:`MODEL`)."""
MODEL = {"gas": GAS, "valve": VALVE, "geometry": GEOMETRY, "force": FORCE, "load": LOAD}
"""The controller's plant model: each :class:`PlantParams` group by its attribute name."""
SENSORS = group(
    SensorParams,
    ("mode", "", "quantise, add noise and estimate by filtered differences (else: the plant's own values)",
     None, None, dict(port="realistic", **_choice("realistic", "ideal"))),
    ("period", "s", "sampling period (1 kHz, section IV)", 0.0, None),
    ("angle_quantum", "rad", "encoder resolution (assumed: 12 bits per turn, D21)", 0.0, None),
    ("pressure_noise", "Pa", "standard deviation of the pressure noise (assumed, D21)", 0.0, None),
    ("velocity_cutoff", "Hz", "cutoff of the velocity filter (assumed, D21)", 0.0, None),
    ("acceleration_cutoff", "Hz", "cutoff of the acceleration filter (assumed, D21)", 0.0, None),
    ("seed", "", "seed of the pressure noise", 0, None, _INT),
)
HUMAN = group(
    HumanTorque,
    ("mode", "", "obstruct the flexion in the window (else relaxed)", None, None,
     dict(port="obstruct", **_choice("obstruct", "relaxed"))),
    ("magnitude", "N.m", "resisting torque at full effort", 0.0, None),
    ("start", "1", "window start, fraction of the gait cycle", 0.0, 1.0, dict(port="window_start")),
    ("end", "1", "window end, fraction of the gait cycle", 0.0, 1.0, dict(port="window_end")),
    ("ramp", "1", "rise and fall, fraction of the gait cycle", 0.0, 0.5),
    ("frequency", "Hz", "gait-cycle frequency", 0.0, None, dict(port="gait_frequency")),
    ("active_gain", "1", "share of the leg's own torque along the reference at full activity (D24)", 0.0, 2.0),
    ("active_start", "s", "time the subject starts to become active", 0.0, None),
    ("active_end", "s", "time the subject reaches active_gain", 0.0, None),
    ("leg_inertia", "kg.m2", "the subject's shank and foot about the knee (D17)", 0.0, None),
    ("leg_gravity", "N.m", "their largest gravity torque (D17)", 0.0, None),
    ("theta_h", "rad", "thigh angle from the vertical (D6)", None, None),
    ("harmonics", "", "Fourier harmonics of the reference the subject follows", 1, 24, _INT),
)
ASSESSMENT = group(
    AssessmentParams,
    ("P_min", "Pa", "lowest set point, gauge (the paper's 180 kPa)", 0.0, P_GAUGE_MAX),
    ("P_max", "Pa", "highest set point, gauge (the paper's 360 kPa)", 0.0, P_GAUGE_MAX),
    ("P_start", "Pa", "set point before the first assessment, gauge", 0.0, P_GAUGE_MAX),
    ("tolerance", "rad", "per-cycle RMS tracking error that asks for no assistance (assumed 1 deg, D24)", 0.0, None),
    ("gain", "Pa/rad", "target rise per rad of RMS error above the tolerance (assumed, D24)", 0.0, None),
    ("forgetting", "1", "forgetting factor per gait cycle (assumed 0.9, D24)", 0.0, 1.0),
    ("rate_limit", "Pa/s", "largest slope of the set point (assumed k2/5, D24)", 0.0, None),
    ("frequency", "Hz", "gait-cycle frequency: the assessment window is one cycle", 0.0, None,
     dict(port="gait_frequency")),
    ("period", "s", "sampling period (the controller's 100 Hz)", 0.0, None),
)
"""The assist-as-needed law of the GaitAssessment FMU (D24)."""
REFERENCE = group(
    GaitReference,
    ("frequency", "Hz", "gait-cycle frequency (Fig 3: 0.2 Hz)", 0.0, None, dict(port="gait_frequency")),
    ("harmonics", "", "Fourier harmonics of the fit", 1, 24, _INT),
    factory=GaitReference.fit, defaults={"frequency": GaitReference().frequency, "harmonics": HARMONICS},
)
"""The gait reference, fitted in the FMU to the curve it carries (D15)."""
SCHEDULE = group(
    PressureSchedule,
    ("levels", "", "set points as TIME_S:PA pairs, comma separated", None, None,
     dict(port="p0_schedule", type="String", encode=PressureSchedule.levels_text,
          decode=PressureSchedule.parse_levels)),
    ("ramp", "s", "duration of each set-point change (0: a step)", 0.0, None, dict(port="p0_ramp")),
)


def require_positive(slave, name: str) -> None:
    """A step-like parameter must be a finite number > 0."""
    v = getattr(slave, name)
    if not (isinstance(v, (int, float)) and v > 0 and v != float("inf")):
        raise ParameterError(type(slave).__name__, name, v, "must be > 0")


def model_params(slave) -> PlantParams:
    """The controller's plant model from its parameters."""
    return PlantParams(**{name: g.build(slave) for name, g in MODEL.items()})


def model_values(model: PlantParams) -> dict[str, Any]:
    """The parameter values that give the controller the plant model ``model``."""
    out = {}
    for name, g in MODEL.items():
        out.update(g.values(getattr(model, name)))
    return out
