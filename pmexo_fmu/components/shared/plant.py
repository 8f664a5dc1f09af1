"""The four stages in series: valve flow -> muscle pressure -> muscle force -> knee load.

The state is ``x = (theta, dtheta, P_F, P_E)`` (rad, rad/s, gauge Pa), as eq 12;
the inputs are the commanded valve areas ``(A_F, A_E)`` (m^2, eq 13) and the
human's torque ``tau_h`` (N m). The hysteresis modes (inflating or not, per side)
are a discrete state carried between steps (D5).

Standard library only: this module travels inside the FMUs.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import NamedTuple

from .common import GasParams, MuscleGeometry
from ..muscle_force.model import ForceParams, flow_mode, joint_torque, muscle_forces

from ..knee_load.model import LoadParams, gravity_torque, knee_acceleration, stop_torque
from ..muscle_pressure.model import pressure_rates
from ..valve_flow.model import ValveParams, effective_area, valve_mass_flow


@dataclass(frozen=True)
class PlantParams:
    """All constants of the plant, grouped by stage."""

    gas: GasParams = field(default_factory=GasParams)
    valve: ValveParams = field(default_factory=ValveParams)
    geometry: MuscleGeometry = field(default_factory=MuscleGeometry)
    force: ForceParams = field(default_factory=ForceParams)
    load: LoadParams = field(default_factory=LoadParams)

    def with_changes(self, **groups) -> "PlantParams":
        """A copy with fields of some groups replaced, e.g. ``load={"J": 0.5}``."""
        return replace(self, **{k: replace(getattr(self, k), **v) for k, v in groups.items()})


class PlantState(NamedTuple):
    """Continuous state of the plant (eq 12)."""

    theta: float
    """Knee flexion angle, rad."""
    dtheta: float
    """Knee angular velocity, rad/s."""
    P_F: float
    """Flexor pressure, gauge Pa."""
    P_E: float
    """Extensor pressure, gauge Pa."""


class PlantSignals(NamedTuple):
    """Every intermediate signal of the plant at one instant."""

    A_F: float
    """Effective flexor valve area, m^2."""
    A_E: float
    """Effective extensor valve area, m^2."""
    mdot_F: float
    """Mass flow into the flexors, kg/s."""
    mdot_E: float
    """Mass flow into the extensors, kg/s."""
    dP_F: float
    """dP_F/dt, Pa/s."""
    dP_E: float
    """dP_E/dt, Pa/s."""
    L_F: float
    """Cable force of one flexor muscle, N."""
    L_E: float
    """Cable force of one extensor muscle, N."""
    tau: float
    """Net muscle torque, N m."""
    tau_stop: float
    """Torque of the joint's end stops, N m (D20)."""
    ddtheta: float
    """Knee angular acceleration, rad/s^2."""
    inflating_F: bool
    """Hysteresis mode of the flexors."""
    inflating_E: bool
    """Hysteresis mode of the extensors."""


def plant_signals(
    x: PlantState, A_F: float, A_E: float, tau_h: float,
    modes: tuple[bool, bool], p: PlantParams,
) -> PlantSignals:
    """All plant signals at state ``x`` for commanded areas and human torque.

    ``modes`` are the hysteresis modes before this instant; the returned ones
    follow from the mass flows computed here.
    """
    theta, dtheta, P_F, P_E = x
    A_F = effective_area(A_F, p.valve)
    A_E = effective_area(A_E, p.valve)
    mdot_F = valve_mass_flow(A_F, P_F, p.gas, p.valve)
    mdot_E = valve_mass_flow(A_E, P_E, p.gas, p.valve)
    dP_F, dP_E = pressure_rates(P_F, P_E, mdot_F, mdot_E, theta, dtheta, p.geometry, p.gas)
    inf_F = flow_mode(mdot_F, modes[0])
    inf_E = flow_mode(mdot_E, modes[1])
    L_F, L_E = muscle_forces(P_F, P_E, theta, dtheta, inf_F, inf_E, p.geometry, p.force)
    tau = joint_torque(L_F, L_E, p.geometry)
    ddtheta = knee_acceleration(theta, dtheta, tau, tau_h, p.load)
    return PlantSignals(A_F, A_E, mdot_F, mdot_E, dP_F, dP_E, L_F, L_E, tau, stop_torque(theta, dtheta, p.load),
                        ddtheta, inf_F, inf_E)


def plant_derivatives(
    x: PlantState, A_F: float, A_E: float, tau_h: float,
    modes: tuple[bool, bool], p: PlantParams,
) -> tuple[float, float, float, float]:
    """dx/dt of the plant (eq 3, 8, 10): (dtheta, ddtheta, dP_F, dP_E)."""
    s = plant_signals(x, A_F, A_E, tau_h, modes, p)
    return x[1], s.ddtheta, s.dP_F, s.dP_E


def torque_authority(theta: float, dtheta: float, ddtheta: float, P0: float, p: PlantParams,
                     splits: int = 64) -> float:
    """Flexion torque the muscles can give beyond what the motion needs, N m (D18).

    At average pressure ``P0`` (gauge Pa) the split P_F = P0 + d, P_E = P0 - d is
    bounded by 0 <= P_E (the extensors exhaust to the atmosphere) and P_F <= P_s
    (the flexors fill from the supply): d <= min(P0, P_s - P0). The largest net
    muscle torque over that range (flexors inflating, extensors deflating, searched
    on ``splits`` points, since K(P) is not monotone across its switch) minus the
    torque that follows (theta, dtheta, ddtheta) against inertia, friction and
    gravity is what is left to resist an obstruction of the flexion.
    """
    d_max = max(0.0, min(P0, p.valve.P_s - P0))
    best = -float("inf")
    for i in range(splits + 1):
        d = d_max * i / splits
        L_F, L_E = muscle_forces(P0 + d, P0 - d, theta, dtheta, True, False, p.geometry, p.force)
        best = max(best, joint_torque(L_F, L_E, p.geometry))
    lp = p.load
    needed = lp.J * ddtheta + lp.xi * dtheta - gravity_torque(theta, lp)
    return best - needed
