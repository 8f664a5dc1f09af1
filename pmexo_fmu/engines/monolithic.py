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

from pmexo_fmu.system.controller_fmus import refuse_in_monolithic
from pmexo_fmu.errors import ModelDomainError, ScenarioError
from pmexo_fmu.system.assembly import AssembledPlant
from pmexo_fmu.components.sliding_mode_controller.model import Reference, smc_control
from pmexo_fmu.components.shared.integrate import NON_FINITE, solve_rk4
from pmexo_fmu.components.sensors.model import sense
from pmexo_fmu.system.scenarios import ScenarioSetup
from pmexo_fmu.system.loop import COLUMN_ORDER, PHASES, columns_for, connections, stages_for

INTEGRATORS = ("rk4", "solve_ivp")
SENSED = ("theta", "dtheta", "ddtheta", "P_F", "P_E")
"""The sensors' inputs, in the order :func:`pmexo_fmu.components.sensors.model.sense` takes them."""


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
    # An ideal sensor's intermediate samples change nothing: integrate whole controller periods
    # (unless a bus carries them: it sends a sample every sensing period, D28).
    if sp.mode == "ideal" and not setup.bus.active:
        n_sense = 1
    n_sub = _ticks(period / n_sense, step, "sensor period" if n_sense > 1 else "controller period",
                   "integration step") if integrator == "rk4" else 0
    return n_samples, n_sense, n_sub


@dataclass
class Sample:
    """What the monolithic engine knows at a controller sample, for the stages' ``extract``
    (:class:`pmexo_fmu.system.loop.Stage`): ``sense`` stages read ``t``, ``r``, ``P0``, ``dP0``, ``tau_h``
    and ``m`` (the sensors' reading); ``supervise`` stages ``supervised`` (their law's outputs by
    instance); ``act`` stages also ``u`` (the command), ``integral`` (the integral of e the command
    used) and ``values`` (the columns recorded so far). The plant rows' values are the assembled
    plant's under the command (``plant``, by column)."""

    t: float
    r: Any
    P0: float
    dP0: float
    tau_h: float
    m: Any
    values: dict[str, float] = field(default_factory=dict)
    supervised: dict[str, dict[str, float]] = field(default_factory=dict)
    u: Any = None
    plant: dict[str, float] = field(default_factory=dict)
    integral: float = 0.0


class _RunStages:
    """The stages of one run and how the engine feeds them: the recorded columns, the plant
    assembled from its rows, the supervising laws (their inputs from the loop's wiring), the
    sensors' inputs and the outputs that drive the controller's set point."""

    def __init__(self, setup: ScenarioSetup):
        stages = stages_for(setup)
        self.columns = columns_for(setup)
        self.by_phase = {ph: [s for s in stages if s.phase == ph and s.dynamics is None] for ph in PHASES}
        self.plant_rows = [s for s in stages if s.dynamics is not None]
        wires = connections(stages)
        self.plant = AssembledPlant(stages, wires, setup, COLUMN_ORDER)
        self.inputs = {s.instance: [(src, dst.partition(".")[2]) for src, dst in wires
                                    if dst.startswith(s.instance + ".")] for s in self.by_phase["supervise"]}
        drivers = dict((dst, src) for src, dst in wires)
        self.set_point = (drivers["controller.P0_ref"], drivers["controller.dP0_ref"])
        self.sensed = tuple(drivers[f"sensors.{v}"] for v in SENSED)
        self.params = {s.instance: s.law_params(setup) for s in self.by_phase["supervise"]}
        self.states: dict[str, Any] = {s.instance: None for s in self.by_phase["supervise"]}

    def record(self, sample: Sample, phase: str) -> None:
        """Record the stages of ``phase`` (the plant's rows apart: :meth:`record_plant`)."""
        for s in self.by_phase[phase]:
            for var, value in s.extract(sample).items():
                if var in s.signals:
                    sample.values[f"{s.instance}.{var}"] = value

    def record_plant(self, sample: Sample) -> None:
        """Record the plant's rows: the assembled plant's values under the command (``sample.plant``)."""
        for s in self.plant_rows:
            for var in s.signals:
                sample.values[f"{s.instance}.{var}"] = sample.plant[f"{s.instance}.{var}"]

    def supervise(self, sample: Sample, guard) -> None:
        """Run the supervising stages' laws on what the sensing stages recorded."""
        for s in self.by_phase["supervise"]:
            inputs = {port: sample.values[src] for src, port in self.inputs[s.instance]}
            sample.supervised[s.instance], self.states[s.instance] = guard(
                s.law, sample.t, self.states[s.instance], inputs, self.params[s.instance])
        self.record(sample, "supervise")

    def row(self, sample: Sample, first: bool) -> list[float]:
        values, columns = sample.values, self.columns
        if first and set(values) != set(columns):
            raise SimulationError("monolithic", "columns", sample.t, sorted(set(values) ^ set(columns)),
                                  "the recorded values do not match the signal table")
        row = [values[c] for c in columns]
        for c, v in zip(columns, row):
            if not math.isfinite(v):
                comp, _, var = c.partition(".")
                raise SimulationError(comp, var, sample.t, v, "is not finite")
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
    those of the scenario's loop (:func:`pmexo_fmu.system.loop.stages_for`).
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
    """The state of a monolithic run between samples: the plant state (its rows' discrete states
    are the assembled plant's), the controller's modes and integral, the sensors' state and the
    command held."""

    def __init__(self, setup: ScenarioSetup, n_sense: int, n_sub: int, integrator: str, rtol, atol):
        self.setup, self.loop = setup, _RunStages(setup)
        self.plant = self.loop.plant
        self.sensed = self.plant.reader(self.loop.sensed)  # the sensors' inputs
        self.n_sense, self.n_sub, self.integrator, self.rtol, self.atol = n_sense, n_sub, integrator, rtol, atol
        self.interval = setup.controller.period / n_sense
        self.measured = setup.controller.acceleration == "measured"
        self.x = self.plant.y0
        self.ctrl_modes = setup.initial_modes
        self.integral = 0.0  # the integral of e (integral surface, D23)
        self.plant.hold({col: 0.0 for col in self.plant.held_columns})
        self.sensor_state = None
        # the buses (D28): the Delay FMU's law on the sensing and the actuation connections
        self.sensing_bus, self.actuation_bus = setup.bus.line("sensing"), setup.bus.line("actuation")

    def _sense(self, t, state):
        # The sensors see the plant under the command held until t (the acceleration it gives).
        return sense(state, *self.sensed(t, self.x), self.setup.sensors)

    def sample(self, t: float) -> tuple[list[float], dict[str, float]]:
        """The row recorded at the sample ``t`` and the command held after it."""
        setup = self.setup
        _guard(self.plant.check, t, self.x, t)  # finite, then the plant's physical bounds (D26)
        r = setup.reference(t)
        P0, dP0 = setup.schedule(t)
        tau_h = setup.human(t)
        m, self.sensor_state = _guard(self._sense, t, t, self.sensor_state)
        point = Sample(t, r, P0, dP0, tau_h, m, {"time": t})
        if self.sensing_bus is not None:  # the controller reads what the bus delivers now
            m = type(m)(*self.sensing_bus.at(t, m))  # a SensorReading: what the controller receives
        self.loop.record(point, "sense")
        self.loop.supervise(point, _guard)
        p0_src, dp0_src = self.loop.set_point
        ref = Reference(r.theta, r.dtheta, r.ddtheta, r.dddtheta, point.values[p0_src], point.values[dp0_src])
        u = _guard(smc_control, t, m.theta, m.dtheta, m.P_F, m.P_E, ref, setup.controller, self.ctrl_modes,
                   m.ddtheta if self.measured else None, self.integral)
        self.ctrl_modes = (u.inflating_F, u.inflating_E)
        point.integral, self.integral = self.integral, u.integral
        point.u = u
        self.loop.record(point, "act")  # the controller's row: its command drives the plant
        held = {col: point.values[col] for col in self.plant.held_columns}
        self.plant.hold(self._delivered(t, held))  # from this sample on (zero-order hold)
        point.plant = _guard(self.plant.values, t, t, self.x)
        self.loop.record_plant(point)
        return self.loop.row(point, t == 0.0), held

    def _delivered(self, t: float, held: dict[str, float]) -> dict[str, float]:
        """The command the valves have at ``t``: ``held``, or what the actuation bus delivers of it."""
        if self.actuation_bus is None:
            return held
        return dict(zip(held, self.actuation_bus.at(t, held.values())))

    def advance(self, t: float, held: dict[str, float]) -> None:
        """Integrate the plant over one controller period under the command ``held``, sampling the
        sensors at their own period."""
        plant = self.plant
        plant.hold(self._delivered(t, held))
        f, commit = plant.derivative, plant.commit
        for j in range(self.n_sense):
            tj = t + j * self.interval
            if j:
                plant.hold(self._delivered(tj, held))
            if self.integrator == "rk4":
                out = _guard(solve_rk4, tj, f, tj, self.x, self.interval, self.n_sub, plant.state_names, commit)
            else:
                out = _guard(_ivp_interval, tj, f, tj, tj + self.interval, self.x, self.rtol,
                             plant.atol if self.atol is None else self.atol)
                if out.success:
                    _guard(commit, tj, tj + self.interval, out.y)
            if not out.success:
                if out.variable:  # a state turned non-finite
                    comp, _, var = out.variable.partition(".")
                    raise SimulationError(comp, var, tj, out.value, NON_FINITE)
                raise SimulationError("plant", "state", tj, out.value, out.message)
            self.x = tuple(out.y)
            if j < self.n_sense - 1:
                m, self.sensor_state = _guard(self._sense, tj + self.interval, tj + self.interval, self.sensor_state)
                if self.sensing_bus is not None:  # every sensing period sends a sample
                    self.sensing_bus.at(tj + self.interval, m)


def _ivp_interval(f, t0, t1, x, rtol, atol):
    """One hold interval with DOP853 (the discrete states held over it)."""
    sol = solve_ivp(f, (t0, t1), list(x), method="DOP853", rtol=rtol, atol=list(atol))
    if sol.success:
        sol.y = tuple(float(v) for v in sol.y[:, -1])
    else:
        sol.variable, sol.value, sol.message = None, list(x), f"solve_ivp failed: {sol.message}"
    return sol
