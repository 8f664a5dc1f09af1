"""The one fixed-step integrator of pmexo: classical RK4.

The stage FMUs advance their states with it (:func:`rk4`), and the monolithic engine the
whole plant's ODE assembled from the loop's rows (:func:`solve_rk4`, which reports its
outcome as scipy's solvers do: a status and a message).

Standard library only: this module travels inside the FMUs.
"""

from __future__ import annotations

import math

from ...errors import ModelDomainError


NON_FINITE = "became non-finite during the step"


class NonFiniteState(ModelDomainError):
    """A state turned non-finite during an RK4 step."""


def _finite(v, names: tuple[str, ...]):
    """``v``, or :class:`NonFiniteState` naming its first value that is not finite."""
    for i, x in enumerate(v):
        if not math.isfinite(x):
            raise NonFiniteState(names[i] if i < len(names) else f"y[{i}]", x, NON_FINITE, "state")
    return v


class Rk4Result:
    """What :func:`solve_rk4` gives back, as scipy's ``OdeResult``: ``t`` and ``y`` (where it
    ended), ``status`` (0: reached the end; -1: a state turned non-finite), ``message`` and
    ``success``, and on failure ``variable`` and ``value``
    (the state that turned non-finite, by its name)."""

    __slots__ = ("t", "y", "status", "message", "variable", "value")

    def __init__(self, t, y, status, message, variable=None, value=None):
        self.t, self.y, self.status, self.message = t, y, status, message
        self.variable, self.value = variable, value

    @property
    def success(self) -> bool:
        return self.status == 0


def solve_rk4(f, t: float, y, h: float, n: int, names: tuple[str, ...] = (), on_step=None) -> Rk4Result:
    """``n`` classical RK4 steps of ``y' = f(t, y)`` over [t, t + h], ``y`` any number of states.

    ``on_step(t, y)``, if given, runs after each step with the step's end (a discrete state is
    committed there). A state that turns non-finite at any stage stops the integration with
    status -1 and a message naming it (from ``names``); an exception raised by ``f`` passes through.
    """
    try:
        y = rk4(f, list(y), t, h, n, names, on_step)
    except NonFiniteState as exc:
        return Rk4Result(t, None, -1, f"{exc.variable} = {exc.value!r} {exc.requirement}", exc.variable, exc.value)
    return Rk4Result(t + h, y, 0, "The solver successfully reached the end of the integration interval.")


def rk4(f, y: list[float], t: float, h: float, n: int, names: tuple[str, ...] = (), on_step=None) -> list[float]:
    """``n`` classical RK4 steps of ``y' = f(t, y)`` over [t, t + h]; ``f`` receives the states as a tuple.

    Every stage is checked: a state that turns non-finite raises :class:`NonFiniteState` (a
    :class:`~pmexo_fmu.errors.ModelDomainError`) naming it (from ``names``). ``on_step``: as
    :func:`solve_rk4`'s.
    """
    dt = h / n
    half, sixth = 0.5 * dt, dt / 6.0  # the same products as 0.5 * dt * b and dt / 6.0 * (...)
    steps = _STEPS.get(len(y)) or _steps(len(y))
    return steps(f, y, t, dt, half, sixth, n, names, on_step)


_STEPS: dict = {}


def _steps(m: int):
    """The RK4 loop for ``m`` states, written out (a loop over the states would cost as much as
    the stages' physics): every state's stage updated by the same operations in the same order."""
    if m < 1:
        raise ValueError("RK4 needs at least one state")
    ix = range(m)

    def vec(p):
        return ", ".join(f"{p}{i}" for i in ix) + ("," if m == 1 else "")

    def upd(k, w):
        return f"{vec('u')} = " + ", ".join(f"y{i} + {w} * {k}{i}" for i in ix) + ("," if m == 1 else "")

    def bad(p):
        return " or ".join(f"{p}{i} - {p}{i} != 0.0" for i in ix)  # nan or inf

    src = f"""def steps(f, y, t, dt, half, sixth, n, names, on_step):
    {vec('y')} = y
    for j in range(n):
        tj = t + j * dt
        {vec('b')} = f(tj, ({vec('y')}))
        {upd('b', 'half')}
        if {bad('u')}:
            _finite(({vec('u')}), names)
        {vec('c')} = f(tj + half, ({vec('u')}))
        {upd('c', 'half')}
        if {bad('u')}:
            _finite(({vec('u')}), names)
        {vec('d')} = f(tj + half, ({vec('u')}))
        {upd('d', 'dt')}
        if {bad('u')}:
            _finite(({vec('u')}), names)
        {vec('e')} = f(tj + dt, ({vec('u')}))
        {vec('y')} = {", ".join(f"y{i} + sixth * (b{i} + 2.0 * c{i} + 2.0 * d{i} + e{i})" for i in ix)}{"," if m == 1 else ""}
        if {bad('y')}:
            _finite(({vec('y')}), names)
        if on_step is not None:
            on_step(t + (j + 1) * dt, ({vec('y')}))
    return [{vec('y')}]
"""
    ns = {"_finite": _finite}
    exec(compile(src, f"<rk4 of {m} states>", "exec"), ns)
    _STEPS[m] = ns["steps"]
    return ns["steps"]


MAX_SUBSTEPS = 1_000_000
"""The most RK4 substeps one doStep may take: a step that needs more is refused."""


def substeps(h: float, max_step: float) -> int:
    """Number of equal substeps of at most ``max_step`` in ``h`` (at most :data:`MAX_SUBSTEPS`)."""
    n = h / max_step
    if not n <= MAX_SUBSTEPS:
        raise ModelDomainError("max_step", max_step, f"a step of {h!r} s would take {n:.3g} RK4 substeps, more than "
                               f"{MAX_SUBSTEPS}: take shorter communication steps or a larger max_step", "step")
    return max(1, int(math.ceil(n - 1e-9)))
