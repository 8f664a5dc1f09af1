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

from pythonfmu import Fmi2Slave

from ... import __version__
from .integrate import MAX_SUBSTEPS, rk4, substeps
from .exchange import ExchangePlans, fast_paths
from .fmi_state import FmiState
from .ports import Port, PortRegistry, fmt_time


def _hand_to_loader(slave: "PmexoSlave") -> None:
    """Hand a slave under construction to the FMU's loader, if its binary is one (the
    Linux library ``pmexo build`` compiles, already loaded by the host that is
    instantiating this FMU). The slave then reports a misused call through the loader's
    ``pmexo_fmi_status``, which makes the call itself return fmi2Error; and the loader
    takes fmi2SetReal, fmi2GetReal and fmi2DoStep straight to this slave's methods instead
    of through pythonfmu's generic call machinery (if ``PMEXO_FAST_PATHS`` keeps
    ``loader``). The loader takes the slave only while it is instantiating (or resetting)
    an instance on this thread; anything else (pythonfmu's library alone, another
    platform, a slave made outside an FMU) leaves every call on pythonfmu's path."""
    resources = slave.resources
    if not (resources and sys.platform.startswith("linux")):
        return
    # realpath: the loader may hand pythonfmu the folder as /proc/self/fd/N (a name it would mangle)
    library = os.path.join(os.path.dirname(os.path.realpath(resources)), "binaries", "linux64",
                           type(slave).__name__ + ".so")
    try:
        loaded = ctypes.PyDLL(library, mode=os.RTLD_NOW | os.RTLD_NOLOAD)  # only the copy the host runs
    except OSError:
        return
    try:
        status = loaded.pmexo_fmi_status
        status.argtypes, status.restype = [ctypes.c_int], None
        slave._status_hook = status  # the host holds the library as long as the instance lives
        register = loaded.pmexo_fmi_register
        register.argtypes, register.restype = [ctypes.py_object], None
        register(slave)
    except AttributeError:  # pythonfmu's own library
        pass
    finally:
        _ctypes.dlclose(loaded._handle)  # the reference the lookup took


class PmexoSlave(ExchangePlans, FmiState, PortRegistry, Fmi2Slave):
    """Base of the pmexo FMUs; see the module docstring for the subclass contract.

    The roles, one module each: :class:`~.fmi_state.FmiState` (FMI state, time, faults,
    ``do_step``), :class:`~.ports.PortRegistry` (ports made variables, checked setters) and
    :class:`~.exchange.ExchangePlans` (the value exchange); the numerics are the model's
    (``pmexo_fmu/components/``, the integrator in :mod:`pmexo_fmu.components.shared.integrate`)."""

    author = "pmexo-fmu maintainers"
    license = "MIT"
    version = __version__
    copyright = "pmexo-fmu maintainers"

    DEFAULT_STEP: float = 1.0e-3
    """Communication step size for the default experiment, s."""
    DEFAULT_STOP: float = 10.0

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._init_state()
        self._register_ports()
        self._init_exchange("exchange" in fast_paths())  # a bad PMEXO_FAST_PATHS refuses the instance, by name
        _hand_to_loader(self)

    # -- subclass hooks -----------------------------------------------------------

    def configure(self) -> None:
        """Build the model's parameter objects from the parameter attributes."""

    def compute_outputs(self) -> None:
        """Set the output attributes from inputs and state at the current instant."""

    def advance(self, t: float, h: float) -> None:
        """Integrate the internal state over [t, t + h] with the inputs held."""


    # -- helpers for subclasses --------------------------------------------------------

    def to_xml(self, *args, **kwargs):
        """pythonfmu's model description, whose start values it reads through ``get_*`` on a slave
        no host has initialized: the one place those reads are not a misuse."""
        mode, self._mode = self._mode, "describing"
        try:
            return super().to_xml(*args, **kwargs)
        finally:
            self._mode = mode

    def integrate_states(self, f, t: float, h: float) -> None:
        """Advance :attr:`STATES` over [t, t + h] by RK4 substeps of at most ``max_step``;
        ``f(t, y)`` gives their derivatives in the order of :attr:`STATES`."""
        names = self._state_names
        d = self.__dict__
        n = h / self.max_step
        y = rk4(f, list(map(d.__getitem__, names)), t, h, 1 if n <= 1.0 + 1e-9 else substeps(h, self.max_step), names)
        d.update(zip(names, y))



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
        self._start = self._next_sample = self.time  # the start time, unless the call was refused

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

