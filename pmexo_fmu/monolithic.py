"""The monolithic reference engine: the whole closed loop as one model.

The plant (all four stages) is integrated as one ODE, with fixed-step RK4 or with
``scipy.integrate.solve_ivp``; the controller is sampled every ``period`` with a
zero-order hold, as on the hardware (100 Hz). This is the yardstick for the
co-simulation: it has no coupling error, only integration error, and that can
be made as small as wanted (``integrator="solve_ivp"`` with a tight ``rtol``).

Timing: sample ``k`` is at ``t_k = k * period`` (an integer count, never an
accumulated float). At ``t_k`` the controller reads the plant state, its command
is held over ``[t_k, t_k+1)``, and one row is recorded: the state at ``t_k``, the
reference, and the plant's signals under the new command.
"""

from __future__ import annotations

import math
import time as _time
from typing import Callable

import numpy as np
from scipy.integrate import solve_ivp

from orchestration.errors import SimulationError
from orchestration.run import RunResult

from .controller_fmus import refuse_in_monolithic
from .errors import ModelDomainError, ScenarioError
from .model.assessment import assess
from .model.bounds import check_plant_state
from .model.controller import Reference, smc_control
from .model.plant import PlantState, plant_signals
from .model.sensors import sense
from .scenarios import ScenarioSetup
from .signals import columns_for

INTEGRATORS = ("rk4", "solve_ivp")
_STATE_COMPONENT = (("knee", "theta"), ("knee", "dtheta"), ("muscle_pressure", "P_F"), ("muscle_pressure", "P_E"))


def _ticks(duration: float, unit: float, what: str, unit_name: str) -> int:
    n = int(round(duration / unit))
    if n < 1 or abs(n * unit - duration) > 1e-9 * max(1.0, duration):
        raise ScenarioError(f"{what} = {duration!r} s is not a whole multiple of the {unit_name} {unit!r} s")
    return n


MAX_STEPS = 100_000_000
"""The most integration steps a monolithic run may take: a longer one is refused before it starts."""


def check_monolithic(setup: ScenarioSetup, integrator: str = "rk4", step: float = 1.0e-3) -> tuple[int, int, int]:
    """Check a monolithic run before it starts; return (controller samples, sensor samples
    per controller period, RK4 steps per sensor sample)."""
    if integrator not in INTEGRATORS:
        raise ScenarioError(f"unknown integrator {integrator!r}; choose one of {INTEGRATORS}")
    refuse_in_monolithic(setup)  # controller=c is an FMU
    period = setup.controller.period
    sp = setup.sensors
    if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0.0):
        raise ScenarioError(f"integration step {step!r} s must be > 0")
    n = setup.stop_time / (step if integrator == "rk4" else sp.period)
    if not n <= MAX_STEPS:
        raise ScenarioError(f"stop time {setup.stop_time:g} s is {n:.3g} integration steps, more than the limit of "
                            f"{MAX_STEPS:.3g}: shorten the run")
    n_samples = _ticks(setup.stop_time, period, "stop time", "controller period")
    n_sense = _ticks(period, sp.period, "controller period", "sensor period")
    # An ideal sensor's intermediate samples change nothing: integrate whole controller periods.
    if sp.mode == "ideal":
        n_sense = 1
    n_sub = _ticks(period / n_sense, step, "sensor period" if n_sense > 1 else "controller period",
                   "integration step") if integrator == "rk4" else 0
    return n_samples, n_sense, n_sub


def run_monolithic(
    setup: ScenarioSetup,
    integrator: str = "rk4",
    step: float = 1.0e-3,
    rtol: float = 1.0e-10,
    atol: float | None = None,
    on_row: Callable[[list[float]], None] | None = None,
    progress: Callable[[float], None] | None = None,
) -> RunResult:
    """Simulate ``setup`` and return the recorded rows.

    ``integrator``: ``"rk4"`` (fixed step ``step``, s, a divisor of the controller
    period, and of the sensing period with realistic sensors) or ``"solve_ivp"`` (DOP853 with ``rtol`` and ``atol`` restarted at
    every sample). ``on_row`` receives every recorded row as it is made (a
    streaming recorder), ``progress`` the simulated time after every sample.

    The sensing stage (D21) samples the plant every ``setup.sensors.period``; the
    controller reads its latest reading. The acceleration a sensor sees at an
    instant is the plant's under the command held over the interval that ends there.
    """
    n_samples, n_sense, n_sub = check_monolithic(setup, integrator, step)
    period = setup.controller.period
    sp = setup.sensors
    interval = period / n_sense

    plant, cp, ref_fn, sched, human = setup.plant, setup.controller, setup.reference, setup.schedule, setup.human
    measured = cp.acceleration == "measured"
    x = tuple(setup.initial_state)
    plant_modes = setup.initial_modes
    ctrl_modes = setup.initial_modes
    integral = 0.0  # the integral of e (integral surface, D23)
    assessment, assess_state = setup.assessment, None
    COLUMNS = columns_for(setup)
    held = (0.0, 0.0)
    sensor_state = None
    rows: list[list[float]] = []
    t0 = _time.perf_counter()

    def deriv(t, y, A_F, A_E, modes):
        tau_h = human(t)
        if not math.isfinite(tau_h):
            raise SimulationError("human", "tau_h", t, tau_h, "input is not finite")
        s = plant_signals(PlantState(*y), A_F, A_E, tau_h, modes, plant)
        return y[1], s.ddtheta, s.dP_F, s.dP_E, s

    def sample(t, state):
        # The sensors see the state and the acceleration under the command held until t.
        acc = plant_signals(PlantState(*x), held[0], held[1], human(t), plant_modes, plant).ddtheta
        return sense(state, x[0], x[1], acc, x[2], x[3], sp)

    def guard(fn, t, *args):
        try:
            return fn(*args)
        except ModelDomainError as exc:
            raise SimulationError(exc.component, exc.variable, t, exc.value, exc.requirement) from exc

    for k in range(n_samples + 1):
        t = k * period
        for i, value in enumerate(x):
            if not math.isfinite(value):
                comp, var = _STATE_COMPONENT[i]
                raise SimulationError(comp, var, t, value, "state is not finite")
        guard(check_plant_state, t, x, plant)  # the plant's physical bounds (D26)
        r = ref_fn(t)
        P0, dP0 = sched(t)
        tau_h = human(t)
        m, sensor_state = guard(sample, t, t, sensor_state)
        extra = {}
        if assessment is not None:  # the set point from the GaitAssessment module (D24)
            a, assess_state = guard(assess, t, assess_state, m.theta, r.theta, assessment)
            extra = {"assessment.P0_ref": a.P0, "assessment.dP0_ref": a.dP0, "assessment.P0_target": a.target,
                     "assessment.error_rms": a.rms}
        ref = Reference(r.theta, r.dtheta, r.ddtheta, r.dddtheta, *((a.P0, a.dP0) if extra else (P0, dP0)))
        u = guard(smc_control, t, m.theta, m.dtheta, m.P_F, m.P_E, ref, cp, ctrl_modes,
                  m.ddtheta if measured else None, integral)
        ctrl_modes = (u.inflating_F, u.inflating_E)
        used_integral, integral = integral, u.integral
        s = guard(plant_signals, t, PlantState(*x), u.A_F, u.A_E, tau_h, plant_modes, plant)
        values = {
            "time": t, "knee.theta": x[0], "knee.dtheta": x[1], "knee.ddtheta": s.ddtheta,
            "knee.tau_stop": s.tau_stop, "muscle_pressure.P_F": x[2], "muscle_pressure.P_E": x[3],
            "valve.mdot_F": s.mdot_F, "valve.mdot_E": s.mdot_E,
            "muscle_force.F_F": s.L_F, "muscle_force.F_E": s.L_E, "muscle_force.tau": s.tau,
            "sensors.theta_meas": m.theta, "sensors.dtheta_meas": m.dtheta, "sensors.ddtheta_meas": m.ddtheta,
            "sensors.P_F_meas": m.P_F, "sensors.P_E_meas": m.P_E,
            "controller.A_F": u.A_F, "controller.A_E": u.A_E, "controller.U_F": u.U_F, "controller.U_E": u.U_E,
            "controller.sigma1": u.sigma1, "controller.sigma2": u.sigma2,
            "controller.e_integral": used_integral,
            "reference.theta_ref": r.theta, "reference.dtheta_ref": r.dtheta, "reference.ddtheta_ref": r.ddtheta,
            "reference.dddtheta_ref": r.dddtheta, "reference.P0_ref": P0, "reference.dP0_ref": dP0,
            "human.tau_h": tau_h, **extra,
        }
        if k == 0 and set(values) != set(COLUMNS):
            raise SimulationError("monolithic", "columns", t, sorted(set(values) ^ set(COLUMNS)),
                                  "the recorded values do not match the signal table")
        row = [values[c] for c in COLUMNS]
        for c, v in zip(COLUMNS, row):
            if not math.isfinite(v):
                comp, _, var = c.partition(".")
                raise SimulationError(comp, var, t, v, "is not finite")
        rows.append(row)
        if on_row is not None:
            on_row(row)
        if progress is not None:
            progress(t)
        if k == n_samples:
            break
        held = (u.A_F, u.A_E)
        for j in range(n_sense):
            tj = t + j * interval
            if integrator == "rk4":
                x, plant_modes = guard(_rk4_interval, tj, deriv, tj, x, held[0], held[1], plant_modes,
                                       interval / n_sub, n_sub)
            else:
                x, plant_modes = guard(_ivp_interval, tj, deriv, tj, tj + interval, x, held[0], held[1],
                                       plant_modes, rtol, atol)
            if j < n_sense - 1:
                _, sensor_state = guard(sample, tj + interval, tj + interval, sensor_state)
    wall = _time.perf_counter() - t0
    return RunResult(COLUMNS, np.asarray(rows, dtype=float), wall)


def _rk4_interval(deriv, t, x, A_F, A_E, modes, h, n):
    """``n`` classical RK4 steps of size ``h`` from ``t``; modes updated after each step."""
    th, dth, pf, pe = x
    for j in range(n):
        tj = t + j * h
        k1 = deriv(tj, (th, dth, pf, pe), A_F, A_E, modes)
        y2 = (th + 0.5 * h * k1[0], dth + 0.5 * h * k1[1], pf + 0.5 * h * k1[2], pe + 0.5 * h * k1[3])
        k2 = deriv(tj + 0.5 * h, y2, A_F, A_E, modes)
        y3 = (th + 0.5 * h * k2[0], dth + 0.5 * h * k2[1], pf + 0.5 * h * k2[2], pe + 0.5 * h * k2[3])
        k3 = deriv(tj + 0.5 * h, y3, A_F, A_E, modes)
        y4 = (th + h * k3[0], dth + h * k3[1], pf + h * k3[2], pe + h * k3[3])
        k4 = deriv(tj + h, y4, A_F, A_E, modes)
        c = h / 6.0
        th += c * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
        dth += c * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
        pf += c * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
        pe += c * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])
        s = deriv(t + (j + 1) * h, (th, dth, pf, pe), A_F, A_E, modes)[4]
        modes = (s.inflating_F, s.inflating_E)
    return (th, dth, pf, pe), modes


def _ivp_interval(deriv, t0, t1, x, A_F, A_E, modes, rtol, atol):
    """One hold interval with DOP853; the modes are those of the interval's flows."""
    if atol is None:
        atol = [1e-12, 1e-10, 1e-4, 1e-4]
    sol = solve_ivp(
        lambda t, y: deriv(t, y, A_F, A_E, modes)[:4],
        (t0, t1), list(x), method="DOP853", rtol=rtol, atol=atol,
    )
    if not sol.success:
        raise ModelDomainError("state", list(x), f"solve_ivp failed: {sol.message}", "plant")
    y = tuple(float(v) for v in sol.y[:, -1])
    s = deriv(t1, y, A_F, A_E, modes)[4]
    return y, (s.inflating_F, s.inflating_E)
