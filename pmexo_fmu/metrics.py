"""Metrics of a run: the tracking errors (knee angle, average pressure, per set-point level
with the pressure step's response), the error inside the obstruction window of each gait
cycle, and the phase lag of the knee behind its reference."""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from . import loop as sig
from .scenarios import ScenarioSetup


def column(columns: Sequence[str], data: np.ndarray, name: str) -> np.ndarray:
    """The column ``name``, or else the one whose variable part matches (``*.theta``)."""
    columns = list(columns)
    if name in columns:
        return data[:, columns.index(name)]
    var = "." + name.split(".")[-1]
    for i, c in enumerate(columns):
        if c.endswith(var):
            return data[:, i]
    raise KeyError(f"no column {name!r} (or ending in {var!r}) among {columns}")


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")


def _maxabs(x: np.ndarray) -> float:
    return float(np.max(np.abs(x))) if x.size else float("nan")


def tracking_metrics(
    columns: Sequence[str], data: np.ndarray, metrics_start: float = 0.0,
    levels: Sequence[tuple[float, float]] = (),
) -> dict[str, Any]:
    """Tracking metrics of a run from its recorded columns.

    Knee error ``theta - theta_ref`` and average-pressure error
    ``(P_F + P_E)/2 - P0_ref`` over ``t >= metrics_start``; per set-point level
    (``levels``: (time s, gauge Pa) of the schedule) the same over the level's
    span, with the pressure step's 10-90 % rise time and overshoot.
    """
    t = column(columns, data, "time")
    err_deg = np.degrees(column(columns, data, sig.THETA) - column(columns, data, sig.THETA_REF))
    p_avg = 0.5 * (column(columns, data, sig.P_F) + column(columns, data, sig.P_E))
    p_ref = column(columns, data, sig.p0_column(columns))
    perr_kpa = (p_avg - p_ref) / 1e3
    m = t >= metrics_start - 1e-12
    out: dict[str, Any] = {
        "metrics_start_s": float(metrics_start),
        "rms_error_deg": _rms(err_deg[m]),
        "max_error_deg": _maxabs(err_deg[m]),
        "rms_pressure_error_kpa": _rms(perr_kpa[m]),
        "max_pressure_error_kpa": _maxabs(perr_kpa[m]),
    }
    segments = []
    for i, (t_i, p_i) in enumerate(levels):
        t_end = levels[i + 1][0] if i + 1 < len(levels) else math.inf
        s = (t >= max(t_i, metrics_start) - 1e-12) & (t < t_end - 1e-12)
        if not s.any():
            continue
        seg: dict[str, Any] = {
            "start_s": float(max(t_i, metrics_start)), "end_s": float(min(t_end, t[-1])), "p0_kpa": p_i / 1e3,
            "rms_error_deg": _rms(err_deg[s]), "max_error_deg": _maxabs(err_deg[s]),
            "rms_pressure_error_kpa": _rms(perr_kpa[s]),
        }
        if i > 0:
            seg.update(step_response(t[s], p_avg[s], levels[i - 1][1], p_i))
        segments.append(seg)
    if segments:
        out["segments"] = segments
    return out


def step_response(t: np.ndarray, y: np.ndarray, y0: float, y1: float) -> dict[str, float]:
    """10-90 % rise time (s) and overshoot (kPa, >= 0) of a pressure step y0 -> y1 (Pa)."""
    span = y1 - y0
    if span == 0.0 or t.size == 0:
        return {}
    u = (y - y0) / span
    t10 = t[np.argmax(u >= 0.1)] if (u >= 0.1).any() else math.nan
    t90 = t[np.argmax(u >= 0.9)] if (u >= 0.9).any() else math.nan
    over = float(max(0.0, np.max((y - y1) * np.sign(span)))) / 1e3
    return {"rise_time_s": float(t90 - t10), "overshoot_kpa": over}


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
