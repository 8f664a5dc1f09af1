"""The model's parameters as FMU parameter ports, with units, ranges and sources.

Start values are the parameter dataclasses' defaults (TABLE I and the decisions D1-D22 of docs/model.md),
so the FMUs and the pure model share one set of values. Two string/choice
fields become Booleans at the FMU boundary: ``ForceParams.k_switch`` is
``k_switch_continuous`` and ``ValveParams.model`` is ``deadband``.
"""

from __future__ import annotations

from dataclasses import fields, replace

from ..errors import ParameterError
from ..model.common import GasParams, MuscleGeometry
from ..model.controller import ControllerParams
from ..model.force import ForceParams
from ..model.load import LoadParams
from ..model.plant import PlantParams
from ..model.sensors import SensorParams
from ..model.valve import ValveParams
from .base import Port

_G, _V, _M, _F, _L, _C = GasParams(), ValveParams(), MuscleGeometry(), ForceParams(), LoadParams(), ControllerParams()
_S = SensorParams()


def _p(name, unit, description, default, lo=None, hi=None, type_="Real"):
    return Port(name, "parameter", unit if type_ == "Real" else "", description, default, lo, hi, type_)


GAS = (
    _p("gamma", "1", "ratio of specific heats of air (TABLE I)", _G.gamma, 1.0),
    _p("R", "J/(kg.K)", "specific gas constant of air (TABLE I)", _G.R, 0.0),
    _p("T", "K", "gas temperature (D8)", _G.T, 0.0),
    _p("P_atm", "Pa", "atmospheric pressure, absolute (TABLE I)", _G.P_atm, 0.0),
)
VALVE = (
    _p("A_max", "m2", "largest equivalent valve area (TABLE I)", _V.A_max, 0.0),
    _p("P_s", "Pa", "supply pressure, gauge (TABLE I, D7)", _V.P_s, 0.0),
    _p("C_f", "1", "discharge coefficient (D8)", _V.C_f, 0.0, 1.0),
    _p("C_r", "1", "critical pressure ratio, choked below (TABLE I)", _V.C_r, 0.0, 1.0),
    _p("laminar_ratio", "1", "pressure ratio above which the flow is linearised to zero (eq 11 regularised)",
       _V.laminar_ratio, 0.0, 1.0),
)
VALVE_MODEL = (
    _p("deadband", "", "valve opens by the voltage of eq 51 with a 4.745-5.255 V dead band (else: ideal area)",
       _V.model == "deadband", type_="Boolean"),
)
GEOMETRY = (
    _p("r", "m", "cable moment arm (TABLE I)", _M.r, 0.0),
    _p("theta_F0", "rad", "knee angle of zero flexor contraction (TABLE I)", _M.theta_F0),
    _p("theta_E0", "rad", "knee angle of zero extensor contraction (TABLE I)", _M.theta_E0),
    _p("a1", "m", "volume fit coefficient (eq 9, TABLE I)", _M.a1),
    _p("a2", "m2", "volume fit coefficient (eq 9, TABLE I)", _M.a2),
    _p("a3", "m3", "volume fit coefficient (eq 9, TABLE I)", _M.a3, 0.0),
    _p("muscles_per_side", "", "muscles in parallel on each side", _M.muscles_per_side, 1, None, "Integer"),
)
FORCE = (
    _p("F0", "N", "force law: force at zero contraction and pressure (eq 6)", _F.F0),
    _p("F1", "N/bar", "force law: force per gauge bar (eq 6)", _F.F1),
    _p("K0_low", "N/m", "force law: stiffness, low-pressure piece (eq 6)", _F.K0_low),
    _p("K1_low", "N/(m.bar)", "force law: stiffness per bar, low-pressure piece (eq 6)", _F.K1_low),
    _p("K0_high", "N/m", "force law: stiffness, high-pressure piece (eq 6)", _F.K0_high),
    _p("K1_high", "N/(m.bar)", "force law: stiffness per bar, high-pressure piece (eq 6)", _F.K1_high),
    _p("B0_inflation", "N.s/m", "force law: damping while inflating (eq 6)", _F.B0_inflation),
    _p("B1_inflation", "N.s/(m.bar)", "force law: damping per bar while inflating (eq 6)", _F.B1_inflation),
    _p("B0_deflation", "N.s/m", "force law: damping while deflating (eq 6)", _F.B0_deflation),
    _p("B1_deflation", "N.s/(m.bar)", "force law: damping per bar while deflating (eq 6)", _F.B1_deflation),
    _p("k_switch_bar", "bar", "gauge pressure of the K(P) switch as printed (eq 6)", _F.k_switch_bar),
    _p("k_switch_continuous", "", "switch K(P) where its pieces meet (~1.818 bar) instead of at k_switch_bar",
       _F.k_switch == "continuous", type_="Boolean"),
    _p("cable_slack", "", "clip each muscle's force at >= 0 (a cable cannot push)", _F.cable_slack, type_="Boolean"),
)
LOAD = (
    _p("J", "kg.m2", "moment of inertia about the knee (TABLE I: the mechanism)", _L.J, 0.0),
    _p("xi", "N.m.s/rad", "viscous friction (neglected in the paper)", _L.xi, 0.0),
    _p("G", "N.m", "largest gravity torque (TABLE I, D6)", _L.G, 0.0),
    _p("theta_h", "rad", "thigh angle from the vertical (0 standing)", _L.theta_h),
    _p("stop_extension", "rad", "end stop in extension (assumed: -5 deg, D20)", _L.stop_extension),
    _p("stop_flexion", "rad", "end stop in flexion (assumed: 110 deg, D20)", _L.stop_flexion),
    _p("stop_stiffness", "N.m/rad", "stiffness of the end stops (assumed, D20)", _L.stop_stiffness, 0.0),
    _p("stop_damping", "N.m.s/rad", "damping of an engaged end stop (assumed, D20)", _L.stop_damping, 0.0),
)
CONTROLLER = (
    _p("lam", "1/s", "sliding-surface bandwidth lambda (TABLE I, D12)", _C.lam, 0.0),
    _p("k1", "rad/s3", "robust gain of sigma1 (TABLE I)", _C.k1, 0.0),
    _p("phi1", "rad/s2", "boundary layer of sigma1 (TABLE I)", _C.phi1, 0.0),
    _p("k2", "Pa/s", "robust gain of sigma2 (TABLE I, D12)", _C.k2, 0.0),
    _p("phi2", "Pa", "boundary layer of sigma2 (TABLE I, D12)", _C.phi2, 0.0),
    _p("period", "s", "sampling period (100 Hz, section IV)", _C.period, 0.0),
    _p("acceleration_measured", "", "use the input ddtheta (measured) in sigma1; false: the model acceleration "
       "(eq 21, D11)", _C.acceleration == "measured", type_="Boolean"),
)
SENSORS = (
    _p("realistic", "", "quantise, add noise and estimate by filtered differences (else: the plant's own values)",
       _S.mode == "realistic", type_="Boolean"),
    _p("period", "s", "sampling period (1 kHz, section IV)", _S.period, 0.0),
    _p("angle_quantum", "rad", "encoder resolution (assumed: 12 bits per turn, D21)", _S.angle_quantum, 0.0),
    _p("pressure_noise", "Pa", "standard deviation of the pressure noise (assumed, D21)", _S.pressure_noise, 0.0),
    _p("velocity_cutoff", "Hz", "cutoff of the velocity filter (assumed, D21)", _S.velocity_cutoff, 0.0),
    _p("acceleration_cutoff", "Hz", "cutoff of the acceleration filter (assumed, D21)", _S.acceleration_cutoff,
       0.0),
    _p("seed", "", "seed of the pressure noise", _S.seed, 0, None, "Integer"),
)


def require_positive(slave, name: str) -> None:
    """A step-like parameter must be a finite number > 0."""
    v = getattr(slave, name)
    if not (isinstance(v, (int, float)) and v > 0 and v != float("inf")):
        raise ParameterError(type(slave).__name__, name, v, "must be > 0")


def _build(cls, slave):
    """``cls`` from the slave's attributes named as its fields (absent ones keep their defaults)."""
    return cls(**{f.name: getattr(slave, f.name) for f in fields(cls) if hasattr(slave, f.name)})


def gas_params(slave) -> GasParams:
    return _build(GasParams, slave)


def valve_params(slave) -> ValveParams:
    v = _build(ValveParams, slave)
    return replace(v, model="deadband") if getattr(slave, "deadband", False) else v


def geometry_params(slave) -> MuscleGeometry:
    return _build(MuscleGeometry, slave)


def force_params(slave) -> ForceParams:
    f = _build(ForceParams, slave)
    return replace(f, k_switch="continuous" if slave.k_switch_continuous else "paper")


def load_params(slave) -> LoadParams:
    return _build(LoadParams, slave)


def sensor_params(slave) -> SensorParams:
    return SensorParams(
        mode="realistic" if slave.realistic else "ideal", period=slave.period, angle_quantum=slave.angle_quantum,
        pressure_noise=slave.pressure_noise, velocity_cutoff=slave.velocity_cutoff,
        acceleration_cutoff=slave.acceleration_cutoff, seed=int(slave.seed),
    )


def plant_params(slave) -> PlantParams:
    return PlantParams(gas_params(slave), valve_params(slave), geometry_params(slave),
                       force_params(slave), load_params(slave))


def controller_params(slave) -> ControllerParams:
    return ControllerParams(
        lam=slave.lam, k1=slave.k1, phi1=slave.phi1, k2=slave.k2, phi2=slave.phi2, period=slave.period,
        acceleration="measured" if slave.acceleration_measured else "model", model=plant_params(slave),
    )


def sensor_values(sensors: SensorParams) -> dict:
    """Values of the Sensors FMU's parameters for ``sensors`` (the inverse of :func:`sensor_params`)."""
    return {"realistic": sensors.mode == "realistic", "period": sensors.period,
            "angle_quantum": sensors.angle_quantum, "pressure_noise": sensors.pressure_noise,
            "velocity_cutoff": sensors.velocity_cutoff, "acceleration_cutoff": sensors.acceleration_cutoff,
            "seed": sensors.seed}


def parameter_values(ports, plant: PlantParams, controller: ControllerParams | None = None) -> dict:
    """Values of an FMU's model parameters (by port name) for given parameter objects.

    The inverse of the ``*_params(slave)`` builders: every parameter port that is a
    field of one of the plant's (or the controller's) dataclasses gets that field's
    value; the three Booleans follow their string fields.
    """
    sources = [plant.gas, plant.valve, plant.geometry, plant.force, plant.load]
    if controller is not None:
        sources.insert(0, controller)
    out = {}
    for p in ports:
        if p.causality != "parameter":
            continue
        if p.name == "deadband":
            out[p.name] = plant.valve.model == "deadband"
        elif p.name == "k_switch_continuous":
            out[p.name] = plant.force.k_switch == "continuous"
        elif p.name == "acceleration_measured" and controller is not None:
            out[p.name] = controller.acceleration == "measured"
        else:
            for src in sources:
                if p.name in {f.name for f in fields(src)}:
                    out[p.name] = getattr(src, p.name)
                    break
    return out
