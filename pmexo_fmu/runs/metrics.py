"""Metrics of a run: the tracking errors (knee angle, average pressure, per set-point level
with the pressure step's response), the error inside the obstruction window of each gait
cycle, and the phase lag of the knee behind its reference."""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from pmexo_fmu.system import loop as sig
from pmexo_fmu.components.valve_flow.model import ValveParams
from pmexo_fmu.system.scenarios import ScenarioSetup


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
    levels: Sequence[tuple[float, float]] = (), min_span: float = 0.0,
) -> dict[str, Any]:
    """Tracking metrics of a run from its recorded columns.

    Knee error ``theta - theta_ref`` and average-pressure error
    ``(P_F + P_E)/2 - P0_ref`` over ``t >= metrics_start``; per set-point level
    (``levels``: (time s, gauge Pa) of the schedule) the same over the level's
    span, with the pressure step's 10-90 % rise time and overshoot.

    Metrics are defined on what was recorded: a level recorded over less than ``min_span`` s (a
    controller period) or in fewer than two rows is ``"too_short"`` and has none, and its rows are
    left out of the whole run's (a run that ends on a set-point step does not count the step's
    first instant as an error); a run of fewer than two measured rows has none either.
    """
    t = column(columns, data, "time")
    err_deg = np.degrees(column(columns, data, sig.THETA) - column(columns, data, sig.THETA_REF))
    p_avg = 0.5 * (column(columns, data, sig.P_F) + column(columns, data, sig.P_E))
    p_ref = column(columns, data, sig.p0_column(columns))
    perr_kpa = (p_avg - p_ref) / 1e3
    m = t >= metrics_start - 1e-12
    segments = []
    for i, (t_i, p_i) in enumerate(levels):
        t_end = levels[i + 1][0] if i + 1 < len(levels) else math.inf
        s = (t >= max(t_i, metrics_start) - 1e-12) & (t < t_end - 1e-12)
        if not s.any():
            continue
        seg: dict[str, Any] = {"start_s": float(max(t_i, metrics_start)), "end_s": float(min(t_end, t[-1])),
                               "p0_kpa": p_i / 1e3}
        ts = t[s]
        if ts.size < 2 or ts[-1] - ts[0] < min_span - 1e-12:
            seg["too_short"] = True
            if i > 0:
                m &= ~s  # a step at the run's end: its first instant is no tracking error
            segments.append(seg)
            continue
        seg.update(rms_error_deg=_rms(err_deg[s]), max_error_deg=_maxabs(err_deg[s]),
                   rms_pressure_error_kpa=_rms(perr_kpa[s]))
        if i > 0:
            seg.update(step_response(t[s], p_avg[s], levels[i - 1][1], p_i))
        segments.append(seg)
    out: dict[str, Any] = {"metrics_start_s": float(metrics_start)}
    if np.count_nonzero(m) < 2:
        out["too_short"] = True
    else:
        out.update(rms_error_deg=_rms(err_deg[m]), max_error_deg=_maxabs(err_deg[m]),
                   rms_pressure_error_kpa=_rms(perr_kpa[m]), max_pressure_error_kpa=_maxabs(perr_kpa[m]))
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
    # within rounding of its ends: 3.6 s x 0.2 Hz is 0.7200000000000001, the window's last sample
    return (phase >= setup.human.start - 1e-9) & (phase <= setup.human.end + 1e-9)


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
    # the set point the controller received: the GaitAssessment module's where it sets it (D24)
    p0 = result[sig.p0_column(result.columns)] if hasattr(result, "columns") else result[sig.P0_REF]
    p_excess = (0.5 * (result["muscle_pressure.P_F"] + result["muscle_pressure.P_E"]) - p0) / 1e3
    # after the end of each cycle's window, whether or not the subject pushed: the relaxed run's
    # value is the baseline of an obstructed run's release overshoot (D27)
    fall = setup.human.ramp * period  # a release starts where the torque starts to fall
    starts = [(c + setup.human.end) * period - fall for c in range(int(t[-1] / period) + 1)]
    starts = [ts for ts in starts if setup.metrics_start - 1e-12 <= ts < t[-1]]
    after = [excursion_after(t, err, ts, 1.0, fall + POST_RELEASE_S) for ts in starts]
    return {
        "window_max_lag_deg": float(np.max(-err[w])) if w.any() else float("nan"),
        "window_end_overshoot_deg": max(after) if after else float("nan"),
        "window_rms_error_deg": float(np.sqrt(np.mean(err[w] ** 2))) if w.any() else float("nan"),
        "window_max_pressure_excess_kpa": float(np.max(p_excess[w])) if w.any() else float("nan"),
        "window_max_pressure_deviation_kpa": float(np.max(np.abs(p_excess[w]))) if w.any() else float("nan"),
        "window_max_error_deg": float(np.max(np.abs(err[w]))) if w.any() else float("nan"),
        "window_mean_error_deg": float(np.mean(err[w])) if w.any() else float("nan"),
        "phase_lag_s": lag,
        "phase_lag_pct": 100.0 * lag / period,
        "gait_frequency_hz": setup.reference.frequency,
    }


# -- safety (D27) ---------------------------------------------------------------------------

POST_RELEASE_S = 1.0
"""The span after a release in which the knee's excursion past the reference is measured, s."""
SAFE_OVERSHOOT_DEG = 5.0
"""The largest excursion past the reference after a release that a run may show, deg (D27)."""
VALVE_REVERSAL_BAND = 0.02
"""A valve reverses when its commanded area swings from beyond +2 % of A_max to beyond -2 % or
back: eq 51's linear band around the valve's null; sign changes inside it are not chatter."""
SAFE_VALVE_REVERSALS_PER_S = 10.0
"""The most reversals a second either valve may make (D27)."""
DTHETA_REF = "reference.dtheta_ref"
DTHETA = "knee.dtheta"
VALVE_AREAS = (("flexor", "controller.A_F"), ("extensor", "controller.A_E"))


SAFETY_METRICS = {
    "release_overshoot_deg": ("deg", "largest excursion past the reference from the start of a release of the "
                              f"subject's torque to {POST_RELEASE_S:g} s after it, worst over the releases (null: no "
                              "release)"),
    "release_excess_speed_deg_s": ("deg/s", "largest |knee speed - reference speed| while the knee is past the "
                                   "reference after a release"),
    "reference_peak_speed_deg_s": ("deg/s", "the reference's own largest speed: the speed limit"),
    "time_above_speed_limit_s": ("s", "time the knee moves faster than the reference's peak speed"),
    "flexor_valve_reversals_per_s": ("1/s", f"flexor valve command swinging from beyond +{100 * VALVE_REVERSAL_BAND:g} "
                                     f"% of A_max to beyond -{100 * VALVE_REVERSAL_BAND:g} % or back (eq 51's band), "
                                     "per second"),
    "extensor_valve_reversals_per_s": ("1/s", "the same for the extensor valve"),
    "valve_reversals_per_s": ("1/s", "the larger of the two"),
    "safety_warnings": (None, f"each safety bar the run goes beyond: {SAFE_OVERSHOOT_DEG:g} deg past the reference "
                        f"after a release, the reference's peak speed there, {SAFE_VALVE_REVERSALS_PER_S:g} valve "
                        "reversals a second"),
}
"""The safety metrics of a run's summary (:func:`safety_metrics`): unit and meaning."""


def releases(t: np.ndarray, tau: np.ndarray, metrics_start: float = 0.0) -> list[tuple[int, int, float]]:
    """Each release of the subject's torque in the recorded rows: ``(first, zero, direction)``,
    the row where |tau_h| starts to fall towards zero, the row where it is zero again, and the
    direction the release frees the knee in (+1: a push against flexion let go). Releases that
    start before ``metrics_start`` are left out."""
    scale = float(np.max(np.abs(tau))) if tau.size else 0.0
    if not scale > 0.0:
        return []
    off = np.abs(tau) <= 1e-9 * scale
    out = []
    for i in np.flatnonzero(off[1:] & ~off[:-1]) + 1:
        j = i - 1
        while j > 0 and not off[j - 1] and abs(tau[j - 1]) > abs(tau[j]):
            j -= 1
        if t[j] >= metrics_start - 1e-12:
            out.append((int(j), int(i), -float(np.sign(tau[i - 1]))))
    return out


def release_windows(t: np.ndarray, tau: np.ndarray, metrics_start: float = 0.0) -> list[tuple[np.ndarray, float]]:
    """For each release (:func:`releases`), the rows its safety is measured over, from where the
    torque starts to fall to :data:`POST_RELEASE_S` after it is zero, and its direction."""
    return [((t >= t[first] - 1e-12) & (t <= t[zero] + POST_RELEASE_S + 1e-12), d)
            for first, zero, d in releases(t, tau, metrics_start)]


def excursion_after(t: np.ndarray, err_deg: np.ndarray, start: float, direction: float,
                    post: float = POST_RELEASE_S) -> float:
    """The largest ``direction * err_deg`` from ``start`` to ``start + post`` s, deg: how far the
    knee goes past the reference in the direction a release frees it; nan if no row is there."""
    m = (t >= start - 1e-12) & (t <= start + post + 1e-12)
    return float(np.max(direction * err_deg[m])) if m.any() else float("nan")


def valve_reversals(t: np.ndarray, area: np.ndarray, a_max: float, band: float = VALVE_REVERSAL_BAND) -> float:
    """Reversals per second of one valve's commanded area beyond +-``band`` A_max (see
    :data:`VALVE_REVERSAL_BAND`); nan over less than two rows."""
    if t.size < 2 or not t[-1] > t[0]:
        return float("nan")
    side = np.where(area > band * a_max, 1, np.where(area < -band * a_max, -1, 0))
    side = side[side != 0]
    return float(np.count_nonzero(np.diff(side))) / float(t[-1] - t[0])


def safety_metrics(columns: Sequence[str], data: np.ndarray, metrics_start: float = 0.0,
                   a_max: float | None = None) -> dict[str, Any]:
    """What a run did to the subject's knee (D27), from its recorded columns over ``t >= metrics_start``:

    - ``release_overshoot_deg``: after each release of the subject's torque (from where it starts
      to fall to :data:`POST_RELEASE_S` after it is zero), the largest excursion past the reference
      in the direction the release frees the knee, worst over the releases (``None``: no release);
    - ``release_excess_speed_deg_s``: there, the largest |theta' - theta_ref'| while the knee is past
      the reference, against ``reference_peak_speed_deg_s`` (the reference's own largest |theta_ref'|):
      returning from behind at the surface's pace is the law at work, passing the reference fast is not;
    - ``time_above_speed_limit_s``: the time the knee moves faster than the reference's peak speed;
    - ``flexor_valve_reversals_per_s``, ``extensor_valve_reversals_per_s`` and their largest,
      ``valve_reversals_per_s`` (:func:`valve_reversals`);
    - ``safety_warnings``: each bar the run goes beyond (:data:`SAFE_OVERSHOOT_DEG`, the reference's peak
      speed, :data:`SAFE_VALVE_REVERSALS_PER_S`), said in words; empty when none is.
    """
    cols = list(columns)
    t = column(cols, data, "time")
    m = t >= metrics_start - 1e-12
    out: dict[str, Any] = {}
    warnings: list[str] = []
    a_max = ValveParams().A_max if a_max is None else a_max
    have_speed = DTHETA in cols and DTHETA_REF in cols
    if have_speed:
        v = np.degrees(column(cols, data, DTHETA))
        vr = np.degrees(column(cols, data, DTHETA_REF))
        peak = float(np.max(np.abs(vr[m]))) if m.any() else float("nan")
        out["reference_peak_speed_deg_s"] = peak
        if m.sum() >= 2:
            dt = np.diff(t[m])
            fast = (np.abs(v[m]) > peak)[1:]
            out["time_above_speed_limit_s"] = float(np.sum(dt[fast]))
    if sig.TAU_H in cols and sig.THETA in cols and sig.THETA_REF in cols:
        err = np.degrees(column(cols, data, sig.THETA) - column(cols, data, sig.THETA_REF))
        spans = release_windows(t, column(cols, data, sig.TAU_H), metrics_start)
        over = max((float(np.max(d * err[span])) for span, d in spans), default=None)
        out["releases"] = len(spans)
        out["release_overshoot_deg"] = over
        if over is not None and over > SAFE_OVERSHOOT_DEG:
            warnings.append(f"the knee went {over:.1f} deg past its reference after the subject's torque was "
                            f"released (the bar: {SAFE_OVERSHOOT_DEG:g} deg)")
        if have_speed:  # the speed relative to the reference while the knee is past it
            past = [span & (d * err > 0.0) for span, d in spans]
            excess = max((float(np.max(np.abs(v[w] - vr[w]))) if w.any() else 0.0 for w in past), default=None)
            out["release_excess_speed_deg_s"] = excess
            if excess is not None and excess > peak:
                warnings.append(f"past its reference after a release the knee moved {excess:.0f} deg/s faster than "
                                f"the reference, beyond the reference's own peak speed {peak:.0f} deg/s")
    rates = []
    for name, col in VALVE_AREAS:
        if col in cols:
            r = valve_reversals(t[m], column(cols, data, col)[m], a_max)
            out[f"{name}_valve_reversals_per_s"] = r
            rates.append(r)
            if r > SAFE_VALVE_REVERSALS_PER_S:
                warnings.append(f"the {name} valve reversed {r:.1f} times a second beyond eq 51's "
                                f"+-{100 * VALVE_REVERSAL_BAND:g} % band (chatter; the bar: "
                                f"{SAFE_VALVE_REVERSALS_PER_S:g})")
    if rates:
        out["valve_reversals_per_s"] = float(np.max(rates))  # nan if either is
    out["safety_warnings"] = warnings
    return out


def scenario_metrics(setup: ScenarioSetup, columns: Sequence[str], data: np.ndarray) -> dict[str, Any]:
    """What every run of a scenario reports, whichever command ran it: its tracking metrics (per
    set-point level, a controller period the shortest span measured) and its safety (D27)."""
    out = tracking_metrics(columns, data, setup.metrics_start, setup.schedule.levels, setup.controller.period)
    out.update(safety_metrics(columns, data, setup.metrics_start, setup.plant.valve.A_max))
    return out
