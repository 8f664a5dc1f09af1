"""The shared base of every pmexo FMU: declared ports, safe FMI callbacks, faults.

Each FMU is a thin :class:`PmexoSlave` subclass over the pure model functions. It
declares its ports once (:attr:`PmexoSlave.PORTS`, name, causality, unit, range,
meaning) and which outputs depend directly on which inputs
(:attr:`PmexoSlave.DEPENDENCIES`); the build writes both into the model description.

Contract for subclasses:

1. ``configure()`` builds the model's parameter objects from the parameter
   attributes; it runs when initialization mode is left (and may raise
   :class:`~pmexo_fmu.errors.PmexoError` for a bad value).
2. ``compute_outputs()`` sets the output attributes from the inputs and the
   state at the current instant. It runs whenever an output it sets is read after
   an input changed, so that feedthrough outputs see the inputs of the same instant
   (pythonfmu's outputs would otherwise only change inside ``do_step``). Outputs
   that ``advance`` sets (:attr:`PmexoSlave.STEP_OUTPUTS`, by default the states)
   are read without it once the FMU has stepped.
3. ``advance(t, h)`` integrates the internal state from ``t`` to ``t + h`` with
   the inputs held, and commits discrete state. Unless
   :attr:`PmexoSlave.OUTPUTS_BEFORE_STEP` is false, the outputs of ``t`` are
   computed first if no read has computed them.

The FMI calls take a lean path: the value references are mapped to attributes
once per instance; ``fmi2GetReal``/``fmi2SetReal`` of a list of references run a
function written out for that list (:mod:`.exchange`, which says how
``PMEXO_FAST_PATHS`` switches it back to pythonfmu's own per-variable path); and
``fmi2DoStep`` computes nothing the step does not need. On Linux the FMU's binary is
pmexo's loader: a slave hands itself to it while it is constructed, and the loader
calls ``set_real``, ``get_real`` and ``do_step`` directly instead of through
pythonfmu's generic call machinery (docs/using-fmus.md).

No Python exception ever leaves an FMI callback: pythonfmu turns one into
``fmi2Fatal``, after which a host cannot even terminate the instance. Instead a
bad input, parameter or state is logged (status error, naming the FMU, the
instance, the variable, the time and the value) and the next ``fmi2DoStep``
returns ``fmi2Discard``. Messages reach the host only if it instantiated the FMU
with logging on.

Standard library (and pythonfmu, which every FMU carries) only.
"""

from __future__ import annotations

import _ctypes
import ctypes
import math
import os
import sys
from typing import NamedTuple

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability
from pythonfmu.enums import Fmi2Initial, Fmi2Status
from pythonfmu.variables import Boolean, Integer, Real, String

from .. import __version__
from ..errors import ModelDomainError
from .exchange import ExchangePlans, fast_paths


class Port(NamedTuple):
    """One FMI variable of a pmexo FMU."""

    name: str
    causality: str
    """``"input"``, ``"output"``, ``"parameter"`` or ``"local"``."""
    unit: str
    """Unit name as in the model description (``"1"`` for dimensionless); ``""`` for non-Real."""
    description: str
    start: object = None
    min: float | None = None
    max: float | None = None
    type: str = "Real"
    """``"Real"``, ``"Integer"``, ``"Boolean"`` or ``"String"``."""
    derivative: str | None = None
    """Name of the state this variable is the time derivative of."""


_CAUSALITY = {
    "input": Fmi2Causality.input,
    "output": Fmi2Causality.output,
    "parameter": Fmi2Causality.parameter,
    "local": Fmi2Causality.local,
}
_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}


def _hand_to_loader(slave: "PmexoSlave") -> None:
    """Hand a slave under construction to the FMU's loader, if its binary is one (the
    Linux library ``pmexo build`` compiles, already loaded by the host that is
    instantiating this FMU): the loader then takes fmi2SetReal, fmi2GetReal and
    fmi2DoStep straight to this slave's methods instead of through pythonfmu's generic
    call machinery. The loader takes the slave only while it is instantiating (or
    resetting) an instance on this thread; anything else (pythonfmu's library alone,
    another platform, a slave made outside an FMU) leaves every call on pythonfmu's path."""
    resources = slave.resources
    if not (resources and sys.platform.startswith("linux")):
        return
    library = os.path.join(os.path.dirname(os.path.abspath(resources)), "binaries", "linux64",
                           type(slave).__name__ + ".so")
    try:
        loaded = ctypes.PyDLL(library, mode=os.RTLD_NOW | os.RTLD_NOLOAD)  # only the copy the host runs
    except OSError:
        return
    try:
        register = loaded.pmexo_fmi_register
        register.argtypes, register.restype = [ctypes.py_object], None
        register(slave)
    except AttributeError:  # pythonfmu's own library
        pass
    finally:
        _ctypes.dlclose(loaded._handle)  # the reference the lookup took


def fmt_time(t: float) -> str:
    return f"{t:.6g}"


class PmexoSlave(ExchangePlans, Fmi2Slave):
    """Base of the pmexo FMUs; see the module docstring for the subclass contract."""

    author = "pmexo-fmu maintainers"
    license = "MIT"
    version = __version__
    copyright = "pmexo-fmu maintainers"

    PORTS: tuple[Port, ...] = ()
    DEPENDENCIES: dict[str, tuple[str, ...]] = {}
    """Output -> the inputs it depends on directly (feedthrough). Outputs not listed
    depend on no input (they are functions of state and time)."""
    STATES: dict[str, str] = {}
    """State variable -> the parameter that gives its start value. Until the first
    step the states follow their start parameters; :meth:`integrate_states` advances them."""
    STEP_OUTPUTS: tuple[str, ...] | None = None
    """Outputs (and locals) that :meth:`advance` sets, so that once the FMU has stepped
    reading them needs no :meth:`compute_outputs`; ``None``: the :attr:`STATES`."""
    OUTPUTS_BEFORE_STEP: bool = True
    """Whether :meth:`advance` needs the outputs of the instant computed first. False
    where it uses only the inputs and the state: a step then skips outputs nobody read
    (a fault in computing them still appears, from the step itself)."""
    DEFAULT_STEP: float = 1.0e-3
    """Communication step size for the default experiment, s."""
    DEFAULT_STOP: float = 10.0

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self._faults: dict[str, str] = {}
        self._warned: set[str] = set()
        self._dirty = True
        self._configured = False
        self._mode = "instantiated"
        """FMI state: instantiated, initialization, stepping, terminated."""
        self.stepped = False
        """True once a step has succeeded: the states no longer follow their start parameters."""
        for p in self.PORTS:  # a Real is a float from the start: fmi2GetReal returns the attributes as they are
            setattr(self, p.name, (0.0 if p.start is None else float(p.start)) if p.type == "Real"
                    else p.start)
        for p in self.PORTS:
            self._register(p)
        self._index_variables()
        self._init_exchange("exchange" in fast_paths())  # a bad PMEXO_FAST_PATHS refuses the instance, by name
        _hand_to_loader(self)

    def _index_variables(self) -> None:
        """The value reference -> attribute tables of the lean FMI path, made once."""
        held = set(self.STATES if self.STEP_OUTPUTS is None else self.STEP_OUTPUTS)
        self._real_names: dict[int, str] = {}
        """vr -> attribute of every Real variable."""
        self._real_inputs: dict[int, tuple] = {}
        """vr -> (attribute, lowest, highest, checked setter) of every Real input."""
        computed, computed_once = set(), set()
        for vr, var in self.vars.items():
            if not isinstance(var, Real):
                continue
            self._real_names[vr] = var.name
            p = self.port(var.name)
            if p.causality == "input":
                lo = -math.inf if p.min is None else float(p.min)
                hi = math.inf if p.max is None else float(p.max)
                self._real_inputs[vr] = (var.name, lo, hi, var.setter)
            elif p.causality in ("output", "local"):
                computed.add(vr)
                if var.name not in held:
                    computed_once.add(vr)
        self._refresh_vrs = frozenset(computed)
        """Reading one of these after an input changed computes the outputs (before the first step)."""
        self._refresh_vrs_stepped = frozenset(computed_once)
        """The same once the FMU has stepped: the outputs that advance does not set."""
        self._state_names = tuple(self.STATES)

    # -- registration -------------------------------------------------------------

    def _register(self, p: Port) -> None:
        kw = {"causality": _CAUSALITY[p.causality], "description": p.description}
        if p.causality == "parameter":
            kw["variability"] = Fmi2Variability.fixed
        elif p.type != "Real":
            kw["variability"] = Fmi2Variability.discrete
        else:
            kw["variability"] = Fmi2Variability.continuous
        if p.causality == "input":
            kw["setter"] = self._input_setter(p)
            kw["getter"] = (lambda name=p.name: getattr(self, name))
        elif p.causality in ("output", "local"):
            kw["getter"] = self._output_getter(p.name)
            kw["setter"] = None
            kw["initial"] = Fmi2Initial.calculated
        else:
            kw["setter"] = self._parameter_setter(p)
            kw["getter"] = (lambda name=p.name: getattr(self, name))
        var = _TYPES[p.type](p.name, **kw)
        self.register_variable(var, nested=False)

    def _input_setter(self, p: Port):
        def setter(value):
            try:
                value = float(value)
                if not math.isfinite(value):
                    self._fault(p.name, f"input {p.name} = {value!r} at t = {fmt_time(self.time)} s is not finite")
                    return
                lo, hi = p.min, p.max
                if (lo is not None and value < lo) or (hi is not None and value > hi):
                    bounds = f"[{lo if lo is not None else '-inf'}, {hi if hi is not None else 'inf'}] {p.unit}"
                    self._fault(p.name, f"input {p.name} = {value!r} at t = {fmt_time(self.time)} s is outside "
                                        f"the model's range {bounds}")
                    return
                self._faults.pop(p.name, None)
                setattr(self, p.name, value)
                self._dirty = True
            except Exception as exc:  # never let an exception reach pythonfmu
                self._fault(p.name, f"setting input {p.name} = {value!r} failed: {exc!r}")

        return setter

    def _parameter_setter(self, p: Port):
        def setter(value):
            try:
                if self._mode in ("stepping", "terminated"):
                    self._fault(p.name, f"parameter {p.name} is fixed: it can be set before initialization ends, "
                                        f"not at t = {fmt_time(self.time)} s (value {value!r} ignored)")
                    return
                if p.type == "Real":
                    value = float(value)
                    lo, hi = p.min, p.max
                    if not math.isfinite(value) or (lo is not None and value < lo) or (hi is not None and value > hi):
                        bounds = f"[{lo if lo is not None else '-inf'}, {hi if hi is not None else 'inf'}] {p.unit}"
                        self._fault(p.name, f"parameter {p.name} = {value!r} is outside its range {bounds}")
                        return
                elif p.type == "Integer":
                    value = int(value)
                elif p.type == "Boolean":
                    value = bool(value)
                else:
                    value = str(value)
                setattr(self, p.name, value)
                self._configured = False
                self._dirty = True
            except Exception as exc:
                self._fault(p.name, f"setting parameter {p.name} = {value!r} failed: {exc!r}")

        return setter

    def _output_getter(self, name: str):
        def getter():
            if self._dirty:
                self._refresh()
            return getattr(self, name)

        return getter

    # -- faults and logging -------------------------------------------------------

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

    # -- FMI callbacks --------------------------------------------------------------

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
        self.time = float(start_time)

    def enter_initialization_mode(self):
        self._mode = "initialization"

    def exit_initialization_mode(self):
        self._mode = "stepping"
        self._configure_safely()
        self._dirty = True

    def terminate(self):
        self._mode = "terminated"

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
        return None

    def do_step(self, current_time: float, step_size: float) -> bool:
        try:
            now = self.time
            if not (self._mode == "stepping" and step_size.__class__ is float and 0.0 < step_size < math.inf
                    and current_time.__class__ is float
                    and abs(current_time - now) <= 1e-9 * (now if now > 1.0 else -now if now < -1.0 else 1.0)):
                misuse = self._misuse(current_time, step_size)  # the full check, which says what is wrong
                if misuse:
                    self._log(Fmi2Status.error, misuse + ": step refused")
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

    # -- value references: an unknown one is a logged fault, never an exception ------------------

    def _checked(self, vrs, kind: str, typ, setting: bool = False) -> bool:
        for vr in vrs:
            var = self.vars.get(vr)
            settable = var is not None and var.causality in (Fmi2Causality.input, Fmi2Causality.parameter)
            if var is None or not isinstance(var, typ) or (setting and not settable):
                what = ("no variable" if var is None else f"variable {var.name!r} is not {kind}"
                        if not isinstance(var, typ) else f"{var.name!r} is an {var.causality.name}: it cannot be set")
                self._fault("value_reference", f"fmi2Get/Set{kind} with value reference {vr}: {what} "
                                               f"(at t = {fmt_time(self.time)} s)")
                return False
        return True

    def get_integer(self, vrs):
        return super().get_integer(vrs) if self._checked(vrs, "Integer", Integer) else [0] * len(vrs)

    def get_boolean(self, vrs):
        return super().get_boolean(vrs) if self._checked(vrs, "Boolean", Boolean) else [False] * len(vrs)

    def get_string(self, vrs):
        return super().get_string(vrs) if self._checked(vrs, "String", String) else [""] * len(vrs)

    def set_integer(self, vrs, values):
        if self._checked(vrs, "Integer", Integer, setting=True):
            super().set_integer(vrs, values)

    def set_boolean(self, vrs, values):
        if self._checked(vrs, "Boolean", Boolean, setting=True):
            super().set_boolean(vrs, values)

    def set_string(self, vrs, values):
        if self._checked(vrs, "String", String, setting=True):
            super().set_string(vrs, values)

    # -- subclass hooks -----------------------------------------------------------

    def configure(self) -> None:
        """Build the model's parameter objects from the parameter attributes."""

    def compute_outputs(self) -> None:
        """Set the output attributes from inputs and state at the current instant."""

    def advance(self, t: float, h: float) -> None:
        """Integrate the internal state over [t, t + h] with the inputs held."""


    # -- helpers for subclasses --------------------------------------------------------

    def integrate_states(self, f, t: float, h: float) -> None:
        """Advance :attr:`STATES` over [t, t + h] by RK4 substeps of at most ``max_step``;
        ``f(t, y)`` gives their derivatives in the order of :attr:`STATES`."""
        names = self._state_names
        d = self.__dict__
        n = h / self.max_step
        y = rk4(f, list(map(d.__getitem__, names)), t, h, 1 if n <= 1.0 + 1e-9 else substeps(h, self.max_step), names)
        d.update(zip(names, y))

    @classmethod
    def port(cls, name: str) -> Port:
        for p in cls.PORTS:
            if p.name == name:
                return p
        raise KeyError(name)


class SampledSlave(PmexoSlave):
    """A discrete-time stage sampled every :meth:`sample_period` s from the start time.

    Sample instants are ``start + k * period``. A sample is taken at the first
    communication point at or after each sample instant: exactly on it when the
    host's step divides the period (the usual case), otherwise up to one host step
    late, with one warning at the first step that gives the resulting rate. At a
    sample the outputs are computed from the inputs of that instant (direct
    feedthrough: a master that orders the exchange sees no extra delay), those that
    depend on the state alone even before the host sets the inputs of that instant;
    between samples they hold (zero-order hold). The state the sample produced is committed
    when the step from that instant is taken, so reading the outputs several times
    never advances it. Subclasses implement:

    1. ``sample_period()``: the period, s, from the configured parameters;
    2. ``sample()``: set the outputs from the inputs and the committed state, and
       return the state after this sample (anything; ``None`` if there is none);
    3. ``commit(pending)``: make that state the committed one.
    """

    def __init__(self, **kwargs):
        self._start = 0.0
        self._next_sample = 0.0
        self._computed_at = None
        self._pending = None
        self._rate_checked = False
        self._period = math.nan
        super().__init__(**kwargs)

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        super().setup_experiment(start_time, stop_time, tolerance)
        self._start = self._next_sample = float(start_time)

    def sample_period(self) -> float:
        raise NotImplementedError

    def sample(self):
        raise NotImplementedError

    def commit(self, pending) -> None:
        """Make the state of the last sample the committed one."""

    def _configure_safely(self) -> None:
        super()._configure_safely()
        if self._configured:
            self._period = self.sample_period()  # the period of the parameters just configured

    def _at_sample(self) -> bool:
        return self.time >= self._next_sample - 1e-6 * self._period

    def compute_outputs(self):
        if not self._at_sample():
            return  # zero-order hold between samples
        self._pending = self.sample()
        self._computed_at = self.time

    def advance(self, t, h):
        if self._at_sample():
            if self._computed_at != self.time:
                self.compute_outputs()  # a sample whose inputs the host did not set again
            self.commit(self._pending)
            period = self._period
            k = math.floor((self.time - self._start) / period + 1e-6) + 1
            self._next_sample = self._start + k * period

    def do_step(self, current_time, step_size):
        if not self._rate_checked and self._configured and self._mode == "stepping":
            self._rate_checked = True
            period = self.sample_period()
            n = period / step_size if step_size > 0 else 0.0
            if n > 0 and abs(n - round(n)) > 1e-6 and step_size < period:
                steps = math.ceil(n - 1e-6)
                self._warn_once("rate", (
                    f"communication step {step_size:g} s does not divide the sampling period {period:g} s: "
                    f"each sample is taken at the first communication point at or after its instant, up to "
                    f"{step_size:g} s late ({steps - 1} or {steps} steps apart; {1.0 / period:g} Hz on average)"))
            elif step_size > period * (1 + 1e-6):
                self._warn_once("rate", (
                    f"communication step {step_size:g} s is longer than the sampling period {period:g} s: "
                    f"this instance samples once per step, at {1.0 / step_size:g} Hz instead of {1.0 / period:g} Hz"))
        ok = super().do_step(current_time, step_size)
        # Between samples the outputs hold what the last sample computed. At a sample instant a
        # read takes the sample from the inputs as they stand (setting one after takes it again:
        # a sample never advances the committed state), so an output that depends on the state
        # alone is this instant's even when a host reads it before it sets the inputs.
        self._dirty = self._at_sample()
        return ok


def _finite(v, names: tuple[str, ...]):
    """``v``, or :class:`~pmexo_fmu.errors.ModelDomainError` naming its first value that is not finite."""
    for i, x in enumerate(v):
        if not math.isfinite(x):
            raise ModelDomainError(names[i] if i < len(names) else f"y[{i}]", x,
                                   "became non-finite during the step", "state")
    return v


def rk4(f, y: list[float], t: float, h: float, n: int, names: tuple[str, ...] = ()) -> list[float]:
    """``n`` classical RK4 steps of ``y' = f(t, y)`` over [t, t + h].

    Every stage is checked: a state that turns non-finite raises
    :class:`~pmexo_fmu.errors.ModelDomainError` naming it (from ``names``).
    """
    dt = h / n
    half, sixth = 0.5 * dt, dt / 6.0  # the same products as 0.5 * dt * b and dt / 6.0 * (...)
    if len(y) == 2:  # the stages' two states, unrolled: the same operations in the same order
        y0, y1 = y
        for j in range(n):
            tj = t + j * dt
            b0, b1 = f(tj, (y0, y1))
            u0, u1 = y0 + half * b0, y1 + half * b1
            if u0 - u0 != 0.0 or u1 - u1 != 0.0:  # nan or inf
                _finite((u0, u1), names)
            c0, c1 = f(tj + half, (u0, u1))
            u0, u1 = y0 + half * c0, y1 + half * c1
            if u0 - u0 != 0.0 or u1 - u1 != 0.0:
                _finite((u0, u1), names)
            d0, d1 = f(tj + half, (u0, u1))
            u0, u1 = y0 + dt * d0, y1 + dt * d1
            if u0 - u0 != 0.0 or u1 - u1 != 0.0:
                _finite((u0, u1), names)
            e0, e1 = f(tj + dt, (u0, u1))
            y0 = y0 + sixth * (b0 + 2.0 * c0 + 2.0 * d0 + e0)
            y1 = y1 + sixth * (b1 + 2.0 * c1 + 2.0 * d1 + e1)
            if y0 - y0 != 0.0 or y1 - y1 != 0.0:
                _finite((y0, y1), names)
        return [y0, y1]
    for j in range(n):
        tj = t + j * dt
        k1 = f(tj, y)
        k2 = f(tj + half, _finite([a + half * b for a, b in zip(y, k1)], names))
        k3 = f(tj + half, _finite([a + half * b for a, b in zip(y, k2)], names))
        k4 = f(tj + dt, _finite([a + dt * b for a, b in zip(y, k3)], names))
        y = _finite([a + sixth * (b + 2.0 * c + 2.0 * d + e) for a, b, c, d, e in zip(y, k1, k2, k3, k4)], names)
    return y


MAX_SUBSTEPS = 1_000_000
"""The most RK4 substeps one doStep may take: a step that needs more is refused."""


def substeps(h: float, max_step: float) -> int:
    """Number of equal substeps of at most ``max_step`` in ``h`` (at most :data:`MAX_SUBSTEPS`)."""
    n = h / max_step
    if not n <= MAX_SUBSTEPS:
        raise ModelDomainError("max_step", max_step, f"a step of {h!r} s would take {n:.3g} RK4 substeps, more than "
                               f"{MAX_SUBSTEPS}: take shorter communication steps or a larger max_step", "step")
    return max(1, int(math.ceil(n - 1e-9)))
