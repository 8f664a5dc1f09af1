"""An SSP system's plant start state checked against the plant's physical bounds (D26).

A scenario's start state is checked when the scenario is built. An SSP system is anyone's:
its start values are spread over the plant's FMUs (the supply pressure on the valve, the
muscle pressures on the pressure stage, the knee on the load), and no single FMU can judge
them. Where a system holds exactly one component of each of these roles (by the FMU model
of the loop table, :data:`pmexo_fmu.system.loop.LOOP`), this module gathers their values (the
model description's start values, then the system's) and checks the start state as the
scenarios do, naming the component variables it follows from.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

from fmpy import read_model_description

from orchestration.system import parse_value

from pmexo_fmu.errors import ModelDomainError, PmexoError
from pmexo_fmu.system.loop import stage
from pmexo_fmu.components.shared.bounds import check_plant_state
from pmexo_fmu.components.shared.plant import PlantParams
from pmexo_fmu.components import params as P

ROLES = ("valve", "muscle_pressure", "knee")
"""The stages whose values the plant's start state follows from."""
START = {"muscle_pressure": ("P_F_start", "P_E_start"), "knee": ("theta_start", "dtheta_start"),
         "valve": ("P_s",)}
"""Per role, the variables named when the start state is outside the bounds."""


def _roles(system) -> dict[str, tuple[Any, dict[str, Any]]] | None:
    """role -> (component, its values) when the system has exactly one component per role; else None."""
    found: dict[str, list] = {r: [] for r in ROLES}
    models = {r: stage(r).models for r in ROLES}
    for c in system.components:
        try:
            md = read_model_description(c.fmu)
            identifier = md.coSimulation.modelIdentifier if md.coSimulation is not None else None
            role = next((r for r in ROLES if identifier in models[r]), None)
            if role is None:
                continue
            values = {v.name: parse_value(v.type, v.start) for v in md.modelVariables
                      if v.causality == "parameter" and v.start is not None}
        except Exception:  # an FMU or start value that cannot be read is the system check's or the FMU's to report
            continue
        found[role].append((c, {**values, **c.parameters}))
    if any(len(v) != 1 for v in found.values()):
        return None
    return {r: v[0] for r, v in found.items()}


def check_plant_start(system, where: str) -> None:
    """Refuse a system whose plant starts outside the bounds (D26); say nothing of one that is not
    this plant. ``where`` names the system in the message (the SSP's path)."""
    roles = _roles(system)
    if roles is None:
        return
    ns = {r: SimpleNamespace(**values) for r, (_, values) in roles.items()}
    try:
        plant = PlantParams(gas=P.GAS.build(ns["muscle_pressure"]), valve=P.VALVE_FLOW.build(ns["valve"]),
                            geometry=P.GEOMETRY.build(ns["muscle_pressure"]), load=P.LOAD.build(ns["knee"]))
        x0 = (ns["knee"].theta_start, ns["knee"].dtheta_start, ns["muscle_pressure"].P_F_start,
              ns["muscle_pressure"].P_E_start)
    except (AttributeError, TypeError, ValueError):  # a value the FMUs themselves refuse, by name
        return
    try:
        check_plant_state(x0, plant, 0.0)
    except ModelDomainError as exc:
        names = ", ".join(f"{roles[r][0].name}.{v} = {getattr(ns[r], v)!r}" for r in ROLES for v in START[r])
        raise PmexoError(f"{where}: the plant's start state is outside its bounds: {exc}; it follows from "
                         f"{names}: change them") from None
