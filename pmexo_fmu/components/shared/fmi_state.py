"""The FMI state and the faults of a pmexo slave.

The FMI state machine (instantiated, initialization, stepping, terminated), the
experiment's time, and the faults: no Python exception ever leaves an FMI callback
(pythonfmu turns one into ``fmi2Fatal``, after which a host cannot even terminate the
instance). Instead a bad input, parameter or state is logged (status error, naming the
FMU, the instance, the variable, the time and the value) and the next ``fmi2DoStep``
returns ``fmi2Discard``. Messages reach the host only if it instantiated the FMU with
logging on.

Standard library (and pythonfmu) only: this module travels inside every FMU.
"""

from __future__ import annotations

import math

from pythonfmu.enums import Fmi2Status

from .ports import fmt_time


class FmiState:
    """FMI state, time and faults of a pmexo slave (mixed into :class:`~.base.PmexoSlave`,
    which provides ``configure``, ``compute_outputs``, ``advance`` and the ports)."""

    OUTPUTS_BEFORE_STEP: bool = True
    """Whether ``advance`` needs the outputs of the instant computed first. False
    where it uses only the inputs and the state: a step then skips outputs nobody read
    (a fault in computing them still appears, from the step itself)."""

    def _init_state(self) -> None:
        self.time = 0.0
        self._faults: dict[str, str] = {}
        self._warned: set[str] = set()
        self._dirty = True
        self._configured = False
        self._mode = "instantiated"
        """FMI state: instantiated, initialization, stepping, terminated."""
        self._stop_time: float | None = None
        """The stop time fmi2SetupExperiment gave, if it gave one: no step may end after it."""
        self.stepped = False
        """True once a step has succeeded: the states no longer follow their start parameters."""

    _status_hook = None
    """The loader's ``pmexo_fmi_status`` (set by ``_hand_to_loader``), or None without the loader."""

    def _refuse_call(self, message: str | None = None) -> None:
        """A misused FMI call (FMI 2.0 says fmi2Error): logged (unless ``message`` is None: a
        fault said it already), and through the loader the call itself returns fmi2Error
        (pythonfmu's library alone can only answer fmi2OK)."""
        if message is not None:
            self._log(Fmi2Status.error, message)
        if self._status_hook is not None:
            self._status_hook(3)

    def _log(self, status: Fmi2Status, message: str) -> None:
        self.log(f"{type(self).__name__} '{self.instance_name}': {message}", status)

    def _warn_once(self, key: str, message: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self._log(Fmi2Status.warning, message + " (reported once)")

    def _fault(self, key: str, message: str) -> None:
        self._faults[key] = message
        self._log(Fmi2Status.error, message)

    @property
    def faults(self) -> dict[str, str]:
        """Pending faults (variable -> message); while any is pending, doStep discards."""
        return dict(self._faults)

    def _refresh(self) -> None:
        try:
            if not self._configured:
                self._configure_safely()
            if self._configured:
                self.compute_outputs()
            self._faults.pop("outputs", None)
        except Exception as exc:
            self._fault("outputs", f"computing outputs at t = {fmt_time(self.time)} s failed: {exc}")
        self._dirty = False

    def _configure_safely(self) -> None:
        try:
            self.configure()
            if not self.stepped:
                for state, start in self.STATES.items():
                    setattr(self, state, getattr(self, start))
            self._configured = True
            self._faults.pop("parameters", None)
        except Exception as exc:
            self._fault("parameters", f"invalid parameters: {exc}")

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        if self._mode != "instantiated":
            return self._refuse_call(f"fmi2SetupExperiment in {self._mode} mode: it comes before "
                                     "fmi2EnterInitializationMode (call ignored)")
        start = float(start_time)
        if not math.isfinite(start):
            return self._refuse_call(f"fmi2SetupExperiment: start time {start_time!r} s is not finite (call ignored)")
        if stop_time is not None and not (float(stop_time) >= start and math.isfinite(stop_time)):
            return self._refuse_call(f"fmi2SetupExperiment: stop time {stop_time!r} s is not a finite time at or "
                                     f"after the start time {start_time!r} s (call ignored)")
        if tolerance is not None and not (float(tolerance) >= 0.0 and math.isfinite(tolerance)):
            return self._refuse_call(f"fmi2SetupExperiment: tolerance {tolerance!r} is not a finite number >= 0 "
                                     "(call ignored)")
        self.time = start
        self._stop_time = None if stop_time is None else float(stop_time)

    def enter_initialization_mode(self):
        if self._mode != "instantiated":
            what = "twice" if self._mode == "initialization" else f"in {self._mode} mode"
            return self._refuse_call(f"fmi2EnterInitializationMode called {what}: it is allowed once, after "
                                     "fmi2Instantiate (call ignored)")
        self._mode = "initialization"

    def exit_initialization_mode(self):
        if self._mode != "initialization":
            what = "without fmi2EnterInitializationMode" if self._mode == "instantiated" else f"in {self._mode} mode"
            return self._refuse_call(f"fmi2ExitInitializationMode called {what} (call ignored)")
        self._mode = "stepping"
        self._configure_safely()
        self._dirty = True

    def terminate(self):
        if self._mode == "terminated":
            return self._refuse_call("fmi2Terminate called twice (call ignored)")
        if self._mode != "stepping":
            return self._refuse_call(f"fmi2Terminate in {self._mode} mode: it ends a simulation that "
                                     "fmi2ExitInitializationMode started (call ignored)")
        self._mode = "terminated"

    def _refuse_get(self, kind: str) -> None:
        """fmi2Get<kind> before fmi2EnterInitializationMode: FMI 2.0 has no values to read yet."""
        self._refuse_call(f"fmi2Get{kind} in instantiated mode: values are read from fmi2EnterInitializationMode "
                          "on (call ignored)")

    def _misuse(self, current_time, step_size) -> str | None:
        """Why a doStep cannot be taken, or None."""
        if self._mode != "stepping":
            return (f"fmi2DoStep called {'after fmi2Terminate' if self._mode == 'terminated' else 'before'} "
                    f"{'' if self._mode == 'terminated' else 'fmi2ExitInitializationMode'}").strip()
        if not (isinstance(step_size, (int, float)) and math.isfinite(step_size) and step_size > 0.0):
            return f"communication step {step_size!r} s at t = {fmt_time(current_time)} s must be a finite number > 0"
        if not (math.isfinite(current_time) and abs(current_time - self.time) <= 1e-9 * max(1.0, abs(self.time))):
            return (f"doStep from t = {current_time!r} s, but this instance is at t = {self.time!r} s "
                    "(a co-simulation FMU cannot jump in time)")
        stop = self._stop_time
        if stop is not None and current_time + step_size > stop + 1e-9 * max(1.0, abs(stop)):
            return (f"communication step {step_size!r} s from t = {fmt_time(current_time)} s ends at "
                    f"{fmt_time(current_time + step_size)} s, after the stop time {stop!r} s that fmi2SetupExperiment "
                    "gave")
        return None

    def do_step(self, current_time: float, step_size: float) -> bool:
        try:
            now, stop = self.time, self._stop_time
            if not (self._mode == "stepping" and step_size.__class__ is float and 0.0 < step_size < math.inf
                    and current_time.__class__ is float
                    and abs(current_time - now) <= 1e-9 * (now if now > 1.0 else -now if now < -1.0 else 1.0)
                    and (stop is None or current_time + step_size <= stop)):
                misuse = self._misuse(current_time, step_size)  # the full check, which says what is wrong
                if misuse:
                    self._refuse_call(misuse + ": step refused")
                    return False
            if self._dirty and (self.OUTPUTS_BEFORE_STEP or not self._configured or "outputs" in self._faults):
                self._refresh()
            if self._faults:
                self._log(Fmi2Status.discard,
                          f"step at t = {fmt_time(current_time)} s discarded: " + "; ".join(self._faults.values()))
                return False
            self.advance(current_time, step_size)
            self.stepped = True
            self.time = current_time + step_size
            self._dirty = True
            return True
        except Exception as exc:
            self._fault("step", f"step at t = {fmt_time(current_time)} s failed: {exc}")
            return False

