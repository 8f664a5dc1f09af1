"""Names of the recorded signals: ``component.variable``, as the FMUs will name them.

Both engines write these columns to ``results.csv`` (after ``time``), in SI units,
pressures gauge. Standard library only.
"""

from __future__ import annotations

COMPONENTS = {
    "reference": "GaitReference",
    "human": "HumanTorque",
    "sensors": "Sensors",
    "controller": "SlidingModeController",
    "valve": "ValveFlow",
    "muscle_pressure": "MusclePressure",
    "muscle_force": "MuscleForce",
    "knee": "KneeLoad",
}
"""Instance name -> FMU model name of each component of the closed loop."""

STEP_GROUPS = {
    "reference": "controller", "controller": "controller", "sensors": "sensors",
    "valve": "pneumatics", "muscle_pressure": "pneumatics",
    "muscle_force": "mechanics", "knee": "mechanics", "human": "mechanics",
}
"""Instance name -> the group whose communication step it takes (:class:`pmexo_fmu.cosim.StepSizes`)."""

SIGNALS = {
    "knee.theta": ("rad", "knee flexion angle"),
    "knee.dtheta": ("rad/s", "knee angular velocity"),
    "knee.ddtheta": ("rad/s2", "knee angular acceleration"),
    "knee.tau_stop": ("N.m", "torque of the joint's end stops, positive flexing"),
    "muscle_pressure.P_F": ("Pa", "flexor pressure, gauge"),
    "muscle_pressure.P_E": ("Pa", "extensor pressure, gauge"),
    "valve.mdot_F": ("kg/s", "mass flow into the flexors"),
    "valve.mdot_E": ("kg/s", "mass flow into the extensors"),
    "muscle_force.F_F": ("N", "cable force of one flexor muscle"),
    "muscle_force.F_E": ("N", "cable force of one extensor muscle"),
    "muscle_force.tau": ("N.m", "net muscle torque, positive flexing"),
    "sensors.theta_meas": ("rad", "knee angle as the controller receives it"),
    "sensors.dtheta_meas": ("rad/s", "knee velocity as the controller receives it"),
    "sensors.ddtheta_meas": ("rad/s2", "knee acceleration as the controller receives it"),
    "sensors.P_F_meas": ("Pa", "flexor pressure as the controller receives it, gauge"),
    "sensors.P_E_meas": ("Pa", "extensor pressure as the controller receives it, gauge"),
    "controller.A_F": ("m2", "flexor valve area command (> 0 fills, < 0 exhausts)"),
    "controller.A_E": ("m2", "extensor valve area command"),
    "controller.U_F": ("V", "flexor valve voltage (eq 51)"),
    "controller.U_E": ("V", "extensor valve voltage (eq 51)"),
    "controller.sigma1": ("rad/s2", "trajectory sliding variable (eq 31)"),
    "controller.sigma2": ("Pa", "average-pressure sliding variable (eq 32)"),
    "controller.e_integral": ("rad.s", "integral of the tracking error in sigma1 (integral surface; 0 otherwise)"),
    "reference.theta_ref": ("rad", "knee angle reference"),
    "reference.dtheta_ref": ("rad/s", "its first derivative"),
    "reference.ddtheta_ref": ("rad/s2", "its second derivative"),
    "reference.dddtheta_ref": ("rad/s3", "its third derivative"),
    "reference.P0_ref": ("Pa", "average-pressure set point, gauge"),
    "reference.dP0_ref": ("Pa/s", "its derivative"),
    "human.tau_h": ("N.m", "torque of the human on the knee, positive flexing"),
}
"""Recorded signal -> (unit, meaning)."""

COLUMNS = ("time",) + tuple(SIGNALS)

ASSESSMENT_SIGNALS = {
    "assessment.P0_ref": ("Pa", "average-pressure set point the GaitAssessment module sends, gauge"),
    "assessment.dP0_ref": ("Pa/s", "its derivative"),
    "assessment.P0_target": ("Pa", "the target the set point moves to, gauge"),
    "assessment.error_rms": ("rad", "RMS tracking error of the last completed gait cycle"),
}
"""Recorded in addition when the GaitAssessment module sets the set point (the ``assist`` scenario, D24)."""


def columns_for(setup) -> tuple[str, ...]:
    """The recorded columns of a scenario's run: :data:`COLUMNS`, with the assessment's if it has one."""
    return COLUMNS + (tuple(ASSESSMENT_SIGNALS) if getattr(setup, "assessment", None) is not None else ())


def p0_column(columns) -> str:
    """The column of the set point the controller received: the assessment's if recorded."""
    return "assessment.P0_ref" if "assessment.P0_ref" in columns else P0_REF


THETA = "knee.theta"
THETA_REF = "reference.theta_ref"
P_F = "muscle_pressure.P_F"
P_E = "muscle_pressure.P_E"
P0_REF = "reference.P0_ref"
TAU_H = "human.tau_h"
