"""The SlidingModeController FMU's parameters: each bound once to a field of its model dataclass (see ``shared/params.py``)."""

from __future__ import annotations

from typing import Any

from ..knee_load.params import LOAD
from ..muscle_force.params import FORCE
from ..shared.params import GAS, GEOMETRY, choice, group
from ..shared.plant import PlantParams
from ..valve_flow.params import VALVE
from .model import ControllerParams

CONTROLLER = group(
    ControllerParams,
    ("lam", "1/s", "sliding-surface bandwidth lambda (TABLE I, D12)", 0.0, None),
    ("k1", "rad/s3", "robust gain of sigma1 (TABLE I)", 0.0, None),
    ("phi1", "rad/s2", "boundary layer of sigma1 (TABLE I)", 0.0, None),
    ("k2", "Pa/s", "robust gain of sigma2 (TABLE I, D12)", 0.0, None),
    ("phi2", "Pa", "boundary layer of sigma2 (TABLE I, D12)", 0.0, None),
    ("period", "s", "sampling period (100 Hz, section IV)", 0.0, None),
    ("acceleration", "", "use the input ddtheta (measured) in sigma1; false: the model acceleration (eq 21, D11)",
     None, None, dict(port="acceleration_measured", **choice("measured", "model"))),
    ("surface", "", "integral sliding surface sigma1 = (d/dt + lam)^3 of the integral of e (D23); false: eq 31",
     None, None, dict(port="surface_integral", **choice("integral", "standard"))),
    ("integral_limit", "rad.s", "anti-windup clamp of the integral of e (D23); 0: none", 0.0, None),
    ("robust_gain", "", "robust gain k1 times sqrt(J_plant_min J_plant_max)/J: eq 43-49 for the strapped legs "
     "(D27); false: k1 as printed (TABLE I)", None, None, dict(port="robust_gain_eq49", **choice("eq49", "table"))),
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

def model_params(slave) -> PlantParams:
    """The controller's plant model from its parameters."""
    return PlantParams(**{name: g.build(slave) for name, g in MODEL.items()})

def model_values(model: PlantParams) -> dict[str, Any]:
    """The parameter values that give the controller the plant model ``model``."""
    out = {}
    for name, g in MODEL.items():
        out.update(g.values(getattr(model, name)))
    return out
