"""The fixed-step integrator the stage FMUs advance their states with: classical RK4.

Standard library only: this module travels inside the FMUs.
"""

from __future__ import annotations

import math

from ..errors import ModelDomainError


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
