"""Metrics of a run beyond the tracking errors: the error inside the obstruction
window of each gait cycle, and the phase lag of the knee behind its reference."""

from __future__ import annotations

import numpy as np

from .scenarios import ScenarioSetup


def window_mask(t: np.ndarray, setup: ScenarioSetup) -> np.ndarray:
    """Samples inside the human-torque window of each cycle (whether or not the human pushes)."""
    phase = (t * setup.human.frequency) % 1.0
    return (phase >= setup.human.start) & (phase <= setup.human.end)


def phase_lag(t: np.ndarray, y: np.ndarray, ref: np.ndarray, period: float, max_fraction: float = 0.2) -> float:
    """Delay (s, > 0: y behind ref) that best aligns ``y`` with ``ref``, by cross-correlation
    over whole samples within +-``max_fraction`` of the period, refined by a parabola."""
    dt = float(np.median(np.diff(t)))
    y = y - np.mean(y)
    ref = ref - np.mean(ref)
    n = len(y)
    # shifts keep at least half of the samples overlapping (a run shorter than the window)
    max_shift = max(1, min(int(round(max_fraction * period / dt)), n // 2))
    shifts = np.arange(-max_shift, max_shift + 1)
    corr = []
    for s in shifts:
        if s >= 0:
            a, b = y[s:], ref[: n - s]
        else:
            a, b = y[: n + s], ref[-s:]
        corr.append(float(np.dot(a, b) / max(len(a), 1)))
    corr = np.asarray(corr)
    k = int(np.argmax(corr))
    frac = 0.0
    if 0 < k < len(corr) - 1:
        c0, c1, c2 = corr[k - 1], corr[k], corr[k + 1]
        den = c0 - 2 * c1 + c2
        frac = 0.5 * (c0 - c2) / den if den != 0 else 0.0
    return float((shifts[k] + frac) * dt)


def run_metrics(setup: ScenarioSetup, result) -> dict:
    t = result["time"]
    m = t >= setup.metrics_start - 1e-12
    err = np.degrees(result["knee.theta"] - result["reference.theta_ref"])
    w = window_mask(t, setup) & m
    period = 1.0 / setup.reference.frequency
    lag = phase_lag(t[m], result["knee.theta"][m], result["reference.theta_ref"][m], period) \
        if np.count_nonzero(m) >= 20 else float("nan")
    p_excess = (0.5 * (result["muscle_pressure.P_F"] + result["muscle_pressure.P_E"]) - result["reference.P0_ref"]) / 1e3
    return {
        "window_rms_error_deg": float(np.sqrt(np.mean(err[w] ** 2))) if w.any() else float("nan"),
        "window_max_pressure_excess_kpa": float(np.max(p_excess[w])) if w.any() else float("nan"),
        "window_max_pressure_deviation_kpa": float(np.max(np.abs(p_excess[w]))) if w.any() else float("nan"),
        "window_max_error_deg": float(np.max(np.abs(err[w]))) if w.any() else float("nan"),
        "window_mean_error_deg": float(np.mean(err[w])) if w.any() else float("nan"),
        "phase_lag_s": lag,
        "phase_lag_pct": 100.0 * lag / period,
        "gait_frequency_hz": setup.reference.frequency,
    }
