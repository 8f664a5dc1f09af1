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
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from scipy.integrate import solve_ivp

from orchestration.errors import SimulationError
from orchestration.run import RunResult

from .controller_fmus import refuse_in_monolithic
from .errors import ModelDomainError, ScenarioError
from .model.bounds import DTHETA_MAX, angle_range, check_knee, check_plant_state
from .model.controller import Reference, smc_control
from .model.plant import PlantState, plant_signals
from .model.sensors import sense
from .scenarios import ScenarioSetup
from .loop import PHASES, columns_for, connections, stages_for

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


@dataclass
class Sample:
    """What the monolithic engine knows at a controller sample, for the stages' ``record``
    (:class:`pmexo_fmu.loop.Stage`): ``sense`` stages read ``t``, ``x``, ``r``, ``P0``, ``dP0``,
    ``tau_h`` and ``m``; ``supervise`` stages ``supervised`` (their law's outputs by instance); ``act``
    stages also ``u`` (the command), ``s`` (the plant's signals under it), ``integral`` (the integral of
    e the command used) and ``values`` (the columns recorded so far)."""

    t: float
    x: tuple
    r: Any
    P0: float
    dP0: float
    tau_h: float
    m: Any
    values: dict[str, float] = field(default_factory=dict)
    supervised: dict[str, dict[str, float]] = field(default_factory=dict)
    u: Any = None
    s: Any = None
    integral: float = 0.0


class _Loop:
    """The stages of one run and how the engine feeds them: the recorded columns, the supervising
    laws (their inputs from the loop's wiring) and the outputs that drive the controller's set point."""

    def __init__(self, setup: ScenarioSetup):
        stages = stages_for(setup)
        self.columns = columns_for(setup)
        self.by_phase = {ph: [s for s in stages if s.phase == ph] for ph in PHASES}
        wires = connections(stages)
        self.inputs = {s.instance: [(src, dst.partition(".")[2]) for src, dst in wires
                                    if dst.startswith(s.instance + ".")] for s in self.by_phase["supervise"]}
        drivers = dict((dst, src) for src, dst in wires)
        self.set_point = (drivers["controller.P0_ref"], drivers["controller.dP0_ref"])
        self.params = {s.instance: s.law_params(setup) for s in self.by_phase["supervise"]}
        self.states: dict[str, Any] = {s.instance: None for s in self.by_phase["supervise"]}

    def record(self, q: Sample, phase: str) -> None:
        for s in self.by_phase[phase]:
            for var, value in s.record(q).items():
                if var in s.signals:
                    q.values[f"{s.instance}.{var}"] = value

    def supervise(self, q: Sample, guard) -> None:
        """Run the supervising stages' laws on what the sensing stages recorded."""
        for s in self.by_phase["supervise"]:
            inputs = {port: q.values[src] for src, port in self.inputs[s.instance]}
            q.supervised[s.instance], self.states[s.instance] = guard(
                s.law, q.t, self.states[s.instance], inputs, self.params[s.instance])
        self.record(q, "supervise")

    def row(self, q: Sample, first: bool) -> list[float]:
        values, columns = q.values, self.columns
        if first and set(values) != set(columns):
            raise SimulationError("monolithic", "columns", q.t, sorted(set(values) ^ set(columns)),
                                  "the recorded values do not match the signal table")
        row = [values[c] for c in columns]
        for c, v in zip(columns, row):
            if not math.isfinite(v):
                comp, _, var = c.partition(".")
                raise SimulationError(comp, var, q.t, v, "is not finite")
        return row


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
    The recorded columns and the supervising stages (the GaitAssessment module, D24) are
    those of the scenario's loop (:func:`pmexo_fmu.loop.stages_for`).
    """
    n_samples, n_sense, n_sub = check_monolithic(setup, integrator, step)
    engine = _Engine(setup, n_sense, n_sub, integrator, rtol, atol)
    rows: list[list[float]] = []
    t0 = _time.perf_counter()
    for k in range(n_samples + 1):
        t = k * setup.controller.period
        row, held = engine.sample(t)
        rows.append(row)
        if on_row is not None:
            on_row(row)
        if progress is not None:
            progress(t)
        if k == n_samples:
            break
        engine.advance(t, held)
    wall = _time.perf_counter() - t0
    return RunResult(engine.loop.columns, np.asarray(rows, dtype=float), wall)


def _guard(fn, t, *args):
    try:
        return fn(*args)
    except ModelDomainError as exc:
        raise SimulationError(exc.component, exc.variable, t, exc.value, exc.requirement) from exc


class _Engine:
    """The state of a monolithic run between samples: the plant state and modes, the controller's
    modes and integral, the sensors' state and the command held."""

    def __init__(self, setup: ScenarioSetup, n_sense: int, n_sub: int, integrator: str, rtol, atol):
        self.setup, self.loop = setup, _Loop(setup)
        self.n_sense, self.n_sub, self.integrator, self.rtol, self.atol = n_sense, n_sub, integrator, rtol, atol
        self.interval = setup.controller.period / n_sense
        self.h = self.interval / n_sub if n_sub else 0.0  # the RK4 step
        self.measured = setup.controller.acceleration == "measured"
        self.x = tuple(setup.initial_state)
        self.plant_modes = self.ctrl_modes = setup.initial_modes
        self.integral = 0.0  # the integral of e (integral surface, D23)
        self.held = (0.0, 0.0)
        self.sensor_state = None
        self._theta_lo, self._theta_hi = angle_range(setup.plant.load)

    def deriv(self, t, y, A_F, A_E, modes):
        if not (self._theta_lo <= y[0] <= self._theta_hi and -DTHETA_MAX <= y[1] <= DTHETA_MAX):
            # the knee's bounds (D26) on every state the integrator evaluates, before the pressure stage's
            # volume fit sees an angle beyond them: a knee driven through its stops is named as the cause
            _guard(check_knee, t, "knee", y[0], y[1], self.setup.plant.load)
        tau_h = self.setup.human(t)
        if not math.isfinite(tau_h):
            raise SimulationError("human", "tau_h", t, tau_h, "input is not finite")
        s = plant_signals(PlantState(*y), A_F, A_E, tau_h, modes, self.setup.plant)
        return y[1], s.ddtheta, s.dP_F, s.dP_E, s

    def _sense(self, t, state):
        # The sensors see the state and the acceleration under the command held until t.
        x, setup = self.x, self.setup
        acc = plant_signals(PlantState(*x), self.held[0], self.held[1], setup.human(t), self.plant_modes,
                            setup.plant).ddtheta
        return sense(state, x[0], x[1], acc, x[2], x[3], setup.sensors)

    def sample(self, t: float) -> tuple[list[float], tuple[float, float]]:
        """The row recorded at the sample ``t`` and the command held after it."""
        setup, x = self.setup, self.x
        for i, value in enumerate(x):
            if not math.isfinite(value):
                comp, var = _STATE_COMPONENT[i]
                raise SimulationError(comp, var, t, value, "state is not finite")
        _guard(check_plant_state, t, x, setup.plant)  # the plant's physical bounds (D26)
        r = setup.reference(t)
        P0, dP0 = setup.schedule(t)
        tau_h = setup.human(t)
        m, self.sensor_state = _guard(self._sense, t, t, self.sensor_state)
        q = Sample(t, x, r, P0, dP0, tau_h, m, {"time": t})
        self.loop.record(q, "sense")
        self.loop.supervise(q, _guard)
        p0_src, dp0_src = self.loop.set_point
        ref = Reference(r.theta, r.dtheta, r.ddtheta, r.dddtheta, q.values[p0_src], q.values[dp0_src])
        u = _guard(smc_control, t, m.theta, m.dtheta, m.P_F, m.P_E, ref, setup.controller, self.ctrl_modes,
                   m.ddtheta if self.measured else None, self.integral)
        self.ctrl_modes = (u.inflating_F, u.inflating_E)
        q.integral, self.integral = self.integral, u.integral
        q.u = u
        q.s = _guard(plant_signals, t, PlantState(*x), u.A_F, u.A_E, tau_h, self.plant_modes, setup.plant)
        self.loop.record(q, "act")
        return self.loop.row(q, t == 0.0), (u.A_F, u.A_E)

    def advance(self, t: float, held: tuple[float, float]) -> None:
        """Integrate the plant over one controller period under the command ``held``, sampling the
        sensors at their own period."""
        self.held = held
        for j in range(self.n_sense):
            tj = t + j * self.interval
            if self.integrator == "rk4":
                self.x, self.plant_modes = _guard(_rk4_interval, tj, self.deriv, tj, self.x, held[0], held[1],
                                                  self.plant_modes, self.h, self.n_sub)
            else:
                self.x, self.plant_modes = _guard(_ivp_interval, tj, self.deriv, tj, tj + self.interval, self.x,
                                                  held[0], held[1], self.plant_modes, self.rtol, self.atol)
            if j < self.n_sense - 1:
                _, self.sensor_state = _guard(self._sense, tj + self.interval, tj + self.interval, self.sensor_state)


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
