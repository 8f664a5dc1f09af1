"""What the plant stages' FMU classes share: their port helpers and the ranges of the knee's ports."""

from __future__ import annotations

from .base import Port
from .bounds import DTHETA_MAX
from .common import P_GAUGE_MAX, P_GAUGE_MIN

PA_MIN, PA_MAX = P_GAUGE_MIN, P_GAUGE_MAX

THETA_LIMIT = 3.0
"""rad: the range of every knee-angle port, here and in the controller's FMUs (beyond +-172 deg the
geometry of eq 2/9 is meaningless)."""

DTHETA_LIMIT = DTHETA_MAX
"""rad/s: the range of every knee-velocity port (D26)."""

def in_port(name, unit, description, lo=None, hi=None, start=0.0):
    return Port(name, "input", unit, description, start, lo, hi)

def out_port(name, unit, description, derivative=None):
    return Port(name, "output", unit, description, 0.0, derivative=derivative)

def local_port(name, unit, description, derivative=None):
    return Port(name, "local", unit, description, 0.0, derivative=derivative)

def max_step_port(default):
    return Port("max_step", "parameter", "s", "largest internal RK4 substep", default, 0.0)
