"""The paper's experiments (section IV) as co-simulations, with figures, a report and
every trend judged from the metrics, over the conditions the paper leaves open.

- Fig 3: the 178 cm / 75 kg subject, 5 s gait cycle, set point 200 -> 320 -> 360 kPa.
- Fig 4: subjects S1-S5 at 360, 270, 180 kPa, relaxed and obstructing from the start of
  swing to maximum flexion (at 30 N m for the figure, a push beyond what 180 kPa can hold).
- The compliance map: the obstruction torque, which the paper does not give, swept from
  0 to 50 N m at each pressure for S1-S5 (D20), with the torque authority each pressure
  leaves (D18).
- Fig 5: the Fig 3 subject at 360 kPa, gait frequency 0.2 to 0.7 Hz.
- The same experiments under each other reading the model offers (the two other
  saturation readings, model acceleration, dead-band valve, realistic sensing, continuous
  K), so that every trend is judged under
  every reading and one that does not appear can be traced to its cause. No parameter is
  tuned.

Every verdict in the report is computed from the metrics by :func:`trends`.
"""

from __future__ import annotations

import json
import math
import os
import time
from typing import Sequence

import numpy as np
from matplotlib.figure import Figure

from .errors import PmexoError
from .model.plant import torque_authority
from .metrics import SAFE_OVERSHOOT_DEG, SAFE_VALVE_REVERSALS_PER_S
from .model.sources import SUBJECTS, HumanTorque
from .results import save_figure
from .folders import StudyFolder
from .scenarios import build
from .sweep import Outcome, Task, json_safe, run_batch, shortened, trace_array, write_table

_HUMAN = HumanTorque()
PRESSURES = (360, 270, 180)
FIG4_SUBJECTS = ("S1", "S2", "S3", "S4", "S5")
FREQUENCIES = (0.2, 0.3, 0.4, 0.5, 0.6, 0.7)
FIG4_TORQUE = 30.0
"""Obstruction torque of Fig 4's runs, N m (an assumption, D20): beyond the torque 180 kPa
can hold against (D18), so that the figure shows what the set point does to the compliance."""
FIG4_TORQUES = (15.0, FIG4_TORQUE)
"""The pushes Fig 4 is drawn at, N m: one 180 kPa can hold against and one it cannot (D18)."""
MAP_TORQUES = (0.0, 5.0, 10.0, 15.0, 20.0, 30.0, 40.0, 50.0)
"""Obstruction torques of the compliance map, N m (0: the relaxed run)."""
READING_MAP_TORQUES = (0.0, 10.0, 30.0, 50.0)
"""The map under the other readings: fewer torques (to bound the run time)."""
SATURATION_READINGS = ("scale", "clip")
"""The readings of infeasible commands beside the default (D25): their maps keep S1-S5."""
READINGS = {
    "default": ({}, "sigma2 kept first where the valves cannot give the command, measured acceleration, "
                    "ideal 1 kHz sensing (the default)"),
    "scale": ({"saturation": "scale"}, "an infeasible command's flow vector scaled until both valves fit (D25)"),
    "clip": ({"saturation": "clip"}, "each valve area clipped at A_max on its own (D25)"),
    "model": ({"acceleration": "model"}, "model acceleration in sigma1 (eq 21)"),
    "deadband": ({"valve": "deadband"}, "dead-band valve (eq 51 through 4.745-5.255 V)"),
    "realistic": ({"sensors": "realistic"}, "realistic 1 kHz sensing (quantised angle, noisy pressures, "
                                             "filtered differences)"),
    "continuous": ({"k_switch": "continuous"}, "K(P) switched where its pieces meet (~1.818 bar)"),
    "table": ({"robust_gain": "table"}, "TABLE I's robust gain k1/phi1 as printed, not sized for the strapped "
                                         "legs (D27)"),
    "leg": ({"controller_leg": "subject"}, "the controller's model with the subject's leg from their height and "
                                            "weight (D27)"),
}
"""Reading -> (scenario parameters, what it is)."""


def prefix(reading: str) -> str:
    """Run-name prefix of a reading: none for the default, ``"model:"`` ..."""
    return "" if reading == "default" else f"{reading}:"


def obstruct_name(pre: str, subject: str, p: int, torque: float) -> str:
    """Name of the run of the compliance map at (subject, kPa, N m) under a reading's prefix."""
    if torque == 0.0:
        return f"{pre}fig4-{subject}-{p}-relaxed"
    if torque == FIG4_TORQUE and pre == "":
        return f"fig4-{subject}-{p}-obstruct"
    return f"{pre}map-{subject}-{p}-{torque:g}"


def map_layout(reading: str) -> tuple[tuple[str, ...], tuple[float, ...]]:
    """Subjects and torques of a reading's compliance map: every subject and torque by default,
    every subject at fewer torques under the other saturation readings, S1 under the rest."""
    if reading == "default":
        return FIG4_SUBJECTS, MAP_TORQUES
    return (FIG4_SUBJECTS if reading in SATURATION_READINGS else ("S1",)), READING_MAP_TORQUES


def experiments(stop_time: float | None = None, readings: Sequence[str] = tuple(READINGS)) -> list[Task]:
    """Every run of ``pmexo reproduce``: ``fig3``, ``fig4-S1-360-relaxed``, ``map-S1-360-30``,
    ``fig5-0.2`` for the default reading, the same prefixed ``model:`` ... for the others."""
    tasks = []
    for reading in readings:
        ov, _ = READINGS[reading]
        pre = prefix(reading)
        tasks.append(Task(f"{pre}fig3", "gait", {"subject": "fig3", **ov}, stop_time, trace=reading == "default"))
        for p in PRESSURES:
            for s in FIG4_SUBJECTS:
                tasks.append(Task(f"{pre}fig4-{s}-{p}-relaxed", "compliance",
                                  {"subject": s, "p0_kpa": p, "human": "relaxed", **ov}, stop_time,
                                  trace=reading in ("default", *SATURATION_READINGS)))
                if reading == "default":
                    tasks.append(Task(f"fig4-{s}-{p}-obstruct", "compliance",
                                      {"subject": s, "p0_kpa": p, "human": "obstruct",
                                       "obstruct_torque_nm": FIG4_TORQUE}, stop_time, trace=True))
        subjects, torques = map_layout(reading)
        for p in PRESSURES:
            for s in subjects:
                for T in torques:
                    name = obstruct_name(pre, s, p, T)
                    if name.startswith(f"{pre}map-"):
                        trace = (reading in SATURATION_READINGS and T == FIG4_TORQUE) or \
                            (reading == "default" and T in FIG4_TORQUES)  # the Fig 4 panels
                        tasks.append(Task(name, "compliance", {"subject": s, "p0_kpa": p, "human": "obstruct",
                                                               "obstruct_torque_nm": T, **ov}, stop_time, trace=trace))
        for f in FREQUENCIES:
            tasks.append(Task(f"{pre}fig5-{f:g}", "bandwidth",
                              {"gait_frequency_hz": f, "subject": "fig3", "p0_kpa": 360, **ov}, stop_time,
                              trace=reading == "default"))
    return shortened(tasks, stop_time)


# -- trends ----------------------------------------------------------------------------------

def _m(outcomes: dict[str, Outcome], name: str, key: str):
    o = outcomes.get(name)
    if o is None or o.status != "ok":
        return None
    v = o.metrics.get(key)
    return v if isinstance(v, (int, float)) and math.isfinite(v) else None


def _mean(values):
    vals = [v for v in values if v is not None]
    return float(np.mean(vals)) if len(vals) == len(values) and vals else None


def _decreasing(xs):
    return all(a is not None and b is not None and a > b for a, b in zip(xs, xs[1:]))


def _spearman(x, y):
    rx, ry = np.argsort(np.argsort(x)), np.argsort(np.argsort(y))
    if np.std(rx) == 0 or np.std(ry) == 0:
        return 0.0
    return float(np.corrcoef(rx, ry)[0, 1])


def accuracy_by_pressure(outcomes, pre="", subjects=FIG4_SUBJECTS):
    """Mean RMS knee error of the relaxed runs over subjects at 180, 270, 360 kPa (None where runs are missing)."""
    return {p: _mean([_m(outcomes, f"{pre}fig4-{s}-{p}-relaxed", "rms_error_deg") for s in subjects])
            for p in (180, 270, 360)}


def overshoot_beyond_relaxed(outcomes, pre: str, subject: str, p: int, torque: float) -> float | None:
    """How much further past the reference the knee goes after the release of ``torque`` than the
    relaxed run at the same instants, deg (D27); None where a run is missing."""
    ob = _m(outcomes, obstruct_name(pre, subject, p, torque), "window_end_overshoot_deg")
    rel = _m(outcomes, obstruct_name(pre, subject, p, 0.0), "window_end_overshoot_deg")
    return None if ob is None or rel is None else ob - rel


def compliance_map(outcomes, pre="", subjects=FIG4_SUBJECTS, torques=MAP_TORQUES):
    """Fig 4 as the paper judges it, by kPa and torque (0: the relaxed run), under one reading:

    - ``mean``/``by_subject``: the extra RMS error in the obstruction window (obstructed - relaxed), deg;
    - ``window_rms``: the window's RMS error itself (absolute, as Fig 4 shows it), deg, mean of the subjects;
    - ``backdrive``: the largest deviation in the window, deg, mean of the subjects;
    - ``p0_excursion``: the average pressure's largest distance from its set point in the window, kPa,
      largest over the subjects.

    None where runs are missing."""
    by_subject = {}
    for s in subjects:
        by_subject[s] = {}
        for p in (180, 270, 360):
            rel = _m(outcomes, obstruct_name(pre, s, p, 0.0), "window_rms_error_deg")
            row = {}
            for T in torques:
                ob = _m(outcomes, obstruct_name(pre, s, p, T), "window_rms_error_deg")
                row[T] = None if ob is None or rel is None else ob - rel
            by_subject[s][p] = row
    mean = {p: {T: _mean([by_subject[s][p][T] for s in subjects]) for T in torques} for p in (180, 270, 360)}

    def over(key, agg):
        out = {}
        for p in (180, 270, 360):
            out[p] = {}
            for T in torques:
                vals = [_m(outcomes, obstruct_name(pre, s, p, T), key) for s in subjects]
                out[p][T] = None if None in vals else float(agg(vals))
        return out

    overshoot = {}
    for p in (180, 270, 360):
        overshoot[p] = {}
        for T in torques:
            vals = [overshoot_beyond_relaxed(outcomes, pre, s, p, T) for s in subjects]
            overshoot[p][T] = None if None in vals else float(max(vals))
    return {"mean": mean, "by_subject": by_subject, "window_rms": over("window_rms_error_deg", np.mean),
            "backdrive": over("window_max_error_deg", np.mean),
            "backdrive_max": over("window_max_lag_deg", np.max),
            "release_overshoot": overshoot,
            "p0_excursion": over("window_max_pressure_deviation_kpa", np.max)}


def ordering_torques(mean_map) -> tuple[list[float], list[float]]:
    """Torques (> 0) at which the paper's ordering holds (deviation 180 > 270 > 360 kPa), and
    those at which it was judged at all."""
    judged, holds = [], []
    for T in sorted(next(iter(mean_map.values()))):
        if T == 0.0:
            continue
        d = [mean_map[p][T] for p in (180, 270, 360)]
        if None in d:
            continue
        judged.append(T)
        if _decreasing(d):
            holds.append(T)
    return holds, judged


def frequency_table(outcomes, pre=""):
    return {f: (_m(outcomes, f"{pre}fig5-{f:g}", "rms_error_deg"), _m(outcomes, f"{pre}fig5-{f:g}", "phase_lag_pct"))
            for f in FREQUENCIES}


def authority_table(subjects=FIG4_SUBJECTS, points: int = 25) -> dict:
    """Flexion torque left to resist an obstruction at a held average pressure, N m: for
    each pressure and subject, the least over the obstruction window of
    :func:`~pmexo_fmu.model.plant.torque_authority` along the reference (D18)."""
    out = {}
    for p in (180, 270, 360):
        row = {}
        for s in subjects:
            st = build("compliance", {"subject": s, "p0_kpa": p})
            f, h = st.reference.frequency, st.human
            ts = np.linspace(h.start / f, h.end / f, points)
            row[s] = min(torque_authority(r.theta, r.dtheta, r.ddtheta, p * 1e3, st.plant)
                         for r in (st.reference(t) for t in ts))
        out[p] = {"by_subject": row, "mean": float(np.mean(list(row.values())))}
    return out


def _fmt_p(d, unit=""):
    return ", ".join(f"{p} kPa {v:.2f}{unit}" if v is not None else f"{p} kPa n/a" for p, v in sorted(d.items()))


def _trend(claim, verdict, numbers, text, mechanism=None):
    return {"claim": claim, "verdict": verdict, "reproduced": {"reproduced": True, "not reproduced": False,
                                                               "in part": False}.get(verdict),
            "summary": text, "numbers": numbers, "mechanism": mechanism if verdict != "reproduced" else None}


def _verdict(ok):
    return "reproduced" if ok else ("not reproduced" if ok is False else "not enough runs")


def _ranges(values: list[float], grid: list[float]) -> str:
    """``[5, 10, 20]`` on grid ``[5, 10, 15, 20]`` -> ``"5-10, 20 N m"``."""
    if not values:
        return "none"
    parts, run = [], [values[0]]
    for v in values[1:]:
        if grid.index(v) == grid.index(run[-1]) + 1:
            run.append(v)
        else:
            parts.append(run)
            run = [v]
    parts.append(run)
    return ", ".join(f"{r[0]:g}" if len(r) == 1 else f"{r[0]:g}-{r[-1]:g}" for r in parts) + " N m"


CLAIMS = (
    "accuracy falls as the average pressure falls (Fig 4, relaxed)",
    "the deviation under obstruction grows as the average pressure falls (Fig 4)",
    "the RMS error and the phase lag grow with the gait frequency (Fig 5)",
    "the pressure steps are reached with a long rise and no overshoot (Fig 3)",
    "the tracking accuracy increased as the average pressure increased (Fig 3)",
    "no sudden movement after the subject stops obstructing (the paper's reason to reject integral surfaces)",
)


def trends(outcomes_list: Sequence[Outcome], reading: str = "default") -> list[dict]:
    """The paper's five observations under one reading, each with a verdict computed from
    the metrics and the numbers behind it."""
    o = {x.name: x for x in outcomes_list}
    pre = prefix(reading)
    out = []

    acc = accuracy_by_pressure(o, pre)
    ok = None if None in acc.values() else _decreasing([acc[180], acc[270], acc[360]])
    out.append(_trend(CLAIMS[0], _verdict(ok), {"mean_rms_error_deg_by_kpa": acc},
                      "RMS error, mean of S1-S5: " + _fmt_p(acc, " deg"),
                      "the worst pressure is not the lowest: see the torque-authority bound (D18)"))

    subjects, torques = map_layout(reading)
    cmap = compliance_map(o, pre, subjects, torques)
    # judged as Fig 4 shows it: the window's RMS error itself; the extra over the relaxed run beside it
    holds, judged = ordering_torques(cmap["window_rms"])
    extra_holds, _ = ordering_torques(cmap["mean"])
    if not judged:
        verdict = "not enough runs"
    else:
        verdict = "reproduced" if holds == judged else ("in part" if holds else "not reproduced")
    who = "mean of S1-S5" if len(subjects) > 1 else f"subject {subjects[0]}"
    top = max(judged) if judged else None
    text = ("window RMS ordered 180 > 270 > 360 kPa at " + _ranges(holds, judged) + f" of {_ranges(judged, judged)}, "
            f"the extra over the relaxed run at {_ranges(extra_holds, judged)} ({who})") if judged else "no obstruction runs"
    if top is not None:
        text += "; window RMS at " + f"{top:g} N m: " + _fmt_p({p: cmap['window_rms'][p][top] for p in (180, 270, 360)},
                                                                " deg")
    out.append(_trend(CLAIMS[1], verdict, {"compliance_map": cmap, "ordering_holds_at_nm": holds,
                                          "extra_ordering_holds_at_nm": extra_holds, "judged_at_nm": judged}, text,
                      "where the average pressure leaves its set point (saturation=clip, D25) the set point does not "
                      "set the compliance"))

    ft = frequency_table(o, pre)
    vals = list(ft.values())
    if any(r is None or lag is None for r, lag in vals):
        ok, rho_e, rho_l = None, None, None
    else:
        fs = list(ft)
        rho_e = _spearman(fs, [r for r, _ in vals])
        rho_l = _spearman(fs, [lag for _, lag in vals])
        ok = rho_e >= 0.9 and rho_l >= 0.9
    verdict = _verdict(ok)
    if ok is False and (rho_e >= 0.9 or rho_l >= 0.9):
        verdict = "in part"  # one of the two grows
    out.append(_trend(CLAIMS[2], verdict, {"rms_error_deg_and_lag_pct_by_hz": ft, "spearman_error": rho_e,
                                               "spearman_lag": rho_l},
                      "RMS error (deg) / lag (% of cycle): " + ", ".join(
                          f"{f:g} Hz {r:.2f}/{lag:.1f}" for f, (r, lag) in ft.items()
                          if r is not None and lag is not None)
                      + (f"; rank correlation with frequency: error {rho_e:.2f}, lag {rho_l:.2f} (grows: >= 0.9)"
                         if rho_e is not None else "")))

    f3 = o.get(f"{pre}fig3")
    segs = f3.metrics.get("segments", []) if f3 is not None and f3.status == "ok" else []
    steps = [s for s in segs if isinstance(s.get("rise_time_s"), float) and math.isfinite(s["rise_time_s"])]
    if steps:
        ok = all(s["overshoot_kpa"] <= 3.0 and s["rise_time_s"] >= 0.5 for s in steps)
        text = "; ".join(f"to {s['p0_kpa']:g} kPa: rise (10-90 %) {s['rise_time_s']:.2f} s, overshoot "
                         f"{s['overshoot_kpa']:.2f} kPa" for s in steps)
    else:
        ok, text = None, "no pressure step in the runs"
    out.append(_trend(CLAIMS[3], _verdict(ok), {"steps": steps}, text,
                      "the robust gain k2 = 50 kPa/s sets the slope of the rise"))

    per = sorted((s["p0_kpa"], s["rms_error_deg"]) for s in segs
                 if isinstance(s.get("rms_error_deg"), float) and math.isfinite(s["rms_error_deg"]))
    ok = None if len(per) < 2 else _decreasing([e for _, e in per])
    out.append(_trend(CLAIMS[4], _verdict(ok), {"rms_error_deg_by_segment_kpa": dict(per)},
                      "RMS error per set-point segment: " + (", ".join(f"{p:g} kPa {e:.2f} deg" for p, e in per)
                                                            or "no segments")))
    out.append(sudden_movement(o, pre, subjects, torques, cmap))
    return out


def sudden_movement(o: dict, pre: str, subjects, torques, cmap: dict) -> dict:
    """The safety trend (D27) under one reading, judged at each pushed torque of the map: after the
    release, every subject at every pressure at most :data:`~pmexo_fmu.metrics.SAFE_OVERSHOOT_DEG`
    further past the reference than in the relaxed run and no faster past it than the reference's
    peak speed, and no valve reversing more than :data:`~pmexo_fmu.metrics.SAFE_VALVE_REVERSALS_PER_S`
    times a second in those runs or the relaxed ones. Reproduced where it holds at every torque, in
    part where at some (the torques said)."""
    pushed_t = [T for T in torques if T > 0.0]
    relaxed = [o.get(obstruct_name(pre, s, p, 0.0)) for s in subjects for p in PRESSURES]
    if not pushed_t or any(x is None or x.status != "ok" for x in relaxed):
        return _trend(CLAIMS[5], "not enough runs", {}, "no complete set of pushed and relaxed runs")
    holds, judged, worst = [], [], {}
    for T in pushed_t:
        runs = [o.get(obstruct_name(pre, s, p, T)) for s in subjects for p in PRESSURES]
        over = [cmap["release_overshoot"][p][T] for p in PRESSURES]
        if any(x is None or x.status != "ok" for x in runs) or None in over:
            continue
        judged.append(T)
        fast = [(x.name, x.metrics.get("release_excess_speed_deg_s") or 0.0,
                 x.metrics.get("reference_peak_speed_deg_s") or math.inf) for x in runs]
        rev = [(x.name, x.metrics.get("valve_reversals_per_s") or 0.0) for x in runs + relaxed]
        f = max(fast, key=lambda r: r[1] / r[2])
        r = max(rev, key=lambda r: r[1])
        worst[T] = {"overshoot_beyond_relaxed_deg": max(over), "fastest": {"run": f[0], "excess_deg_s": f[1],
                    "reference_peak_deg_s": f[2]}, "most_reversals": {"run": r[0], "per_s": r[1]}}
        if max(over) <= SAFE_OVERSHOOT_DEG and f[1] <= f[2] and r[1] <= SAFE_VALVE_REVERSALS_PER_S:
            holds.append(T)
    if not judged:
        return _trend(CLAIMS[5], "not enough runs", {}, "no complete set of pushed and relaxed runs")
    verdict = "reproduced" if holds == judged else ("in part" if holds else "not reproduced")
    over = max(w["overshoot_beyond_relaxed_deg"] for w in worst.values())
    fast = max((w["fastest"] for w in worst.values()), key=lambda f: f["excess_deg_s"] / f["reference_peak_deg_s"])
    rev = max((w["most_reversals"] for w in worst.values()), key=lambda r: r["per_s"])
    text = (f"holds at {_ranges(holds, judged)} of {_ranges(judged, judged)}: after a release at most {over:.1f} deg "
            f"further past the reference than relaxed (bar {SAFE_OVERSHOOT_DEG:g}); past it at most "
            f"{fast['excess_deg_s']:.0f} deg/s faster than the reference ({fast['run']}; the reference's peak "
            f"{fast['reference_peak_deg_s']:.0f} deg/s); valves reversing at most {rev['per_s']:.1f} times a second "
            f"({rev['run']}; bar {SAFE_VALVE_REVERSALS_PER_S:g})")
    numbers = {"release_overshoot_beyond_relaxed_deg_by_kpa_nm": cmap["release_overshoot"], "holds_at_nm": holds,
               "judged_at_nm": judged, "worst_by_nm": worst}
    return _trend(CLAIMS[5], verdict, numbers, text,
                  "the robust gain does not meet eq 48-49 for the strapped leg (robust_gain=table: TABLE I's "
                  "k1/phi1 with the mechanism's J, D27)")


def reading_table(outcomes_list: Sequence[Outcome], readings: Sequence[str] = tuple(READINGS)) -> dict:
    """Trend x reading -> the trend dict (verdict, summary, numbers)."""
    return {r: trends(outcomes_list, r) for r in readings}


# -- figures ----------------------------------------------------------------------------------

def _save(fig, out_dir, stem):
    return save_figure(fig, out_dir, stem, dpi=130)


def _last_cycle(o: Outcome, f: float):
    t = trace_array(o, "time")
    period = 1.0 / f
    start = t[-1] - period
    m = t >= start - 1e-9
    pct = 100.0 * ((t[m] - start) / period)
    return pct, np.degrees(trace_array(o, "knee.theta")[m]), np.degrees(trace_array(o, "reference.theta_ref")[m])


def figures(outcomes: Sequence[Outcome], out_dir: str) -> dict[str, list[str]]:

    o = {x.name: x for x in outcomes if x.status == "ok" and x.trace}
    made = {}
    if "fig3" in o:
        x = o["fig3"]
        t = trace_array(x, "time")
        fig = Figure(figsize=(9, 6), layout="tight")
        ax = fig.subplots(2, 1, sharex=True)
        ax[0].plot(t, np.degrees(trace_array(x, "reference.theta_ref")), "k--", lw=1, label="reference")
        ax[0].plot(t, np.degrees(trace_array(x, "knee.theta")), "C0", lw=1.4, label="knee angle")
        ax[0].set_ylabel("knee angle (deg)")
        ax[0].legend(fontsize=8, loc="upper right")
        p = 0.5 * (trace_array(x, "muscle_pressure.P_F") + trace_array(x, "muscle_pressure.P_E")) / 1e3
        ax[1].plot(t, trace_array(x, "reference.P0_ref") / 1e3, "k--", lw=1, label="set point")
        ax[1].plot(t, p, "C2", lw=1.4, label="average pressure")
        ax[1].set_ylabel("pressure (kPa)")
        ax[1].set_xlabel("time (s)")
        ax[1].legend(fontsize=8, loc="lower right")
        for a in ax:
            a.grid(alpha=0.3)
        ax[0].set_title(f"Fig 3: gait tracking with average-pressure steps (RMS error "
                        f"{x.metrics['rms_error_deg']:.2f} deg)", fontsize=10)
        made["fig3"] = _save(fig, out_dir, "fig3")
    for reading in ("default", *SATURATION_READINGS):
        pre = prefix(reading)
        if any(k.startswith(f"{pre}fig4-") for k in o):
            key = "fig4" if reading == "default" else f"fig4-{reading}"
            made[key] = fig4_figure(o, pre, reading, out_dir, key)
            if reading == "default":
                for T in FIG4_TORQUES:
                    if T != FIG4_TORQUE and any(k.startswith("map-") and k.endswith(f"-{T:g}") for k in o):
                        made[f"fig4-{T:g}nm"] = fig4_figure(o, pre, reading, out_dir, f"fig4-{T:g}nm", T)
    if any(k.startswith("fig5-") for k in o):
        fig = Figure(figsize=(11, 6), layout="tight")
        axes = fig.subplots(2, 3, sharex=True, sharey=True)
        for ax, f in zip(axes.flat, FREQUENCIES):
            x = o.get(f"fig5-{f:g}")
            if x is None:
                ax.set_visible(False)
                continue
            pct, th, ref = _last_cycle(x, f)
            ax.plot(pct, ref, "k--", lw=1)
            ax.plot(pct, th, "C0", lw=1.3)
            ax.set_title(f"{f:g} Hz: RMS {x.metrics['rms_error_deg']:.2f} deg, lag "
                         f"{x.metrics['phase_lag_pct']:.1f} %", fontsize=9)
            ax.grid(alpha=0.3)
        for ax in axes[1]:
            ax.set_xlabel("gait cycle (%)")
        for ax in axes[:, 0]:
            ax.set_ylabel("knee angle (deg)")
        fig.suptitle("Fig 5: gait frequency 0.2-0.7 Hz at 360 kPa", fontsize=10)
        made["fig5"] = _save(fig, out_dir, "fig5")
    return made


def fig4_figure(o: dict, pre: str, reading: str, out_dir: str, stem: str, torque: float = FIG4_TORQUE) -> list[str]:
    """Fig 4 as the paper lays it out: rows 360/270/180 kPa, columns relaxed/obstructing at
    ``torque``, the last gait cycle of S1-S5 overlaid. The pushed panels shade the obstruction
    window and give the lag in it, the overshoot after the release beyond the relaxed run's and
    the average pressure's largest excursion from its set point; the relaxed panels outline the
    same window (no push there) with its RMS error and the pressure's excursion."""
    fig = Figure(figsize=(10, 9.5), layout="tight")
    axes = fig.subplots(3, 2, sharex=True, sharey=True)
    cycle, drawn = None, set()
    for r, p in enumerate(PRESSURES):
        for c, h in enumerate(("relaxed", "obstruct")):
            ax = axes[r, c]
            ref_drawn = False
            got = []
            for i, s in enumerate(FIG4_SUBJECTS):
                x = o.get(obstruct_name(pre, s, p, 0.0 if h == "relaxed" else torque))
                if x is None:
                    continue
                pct, th, ref = _last_cycle(x, 0.2)
                t = trace_array(x, "time")
                cycle = (int(round(t[-1] * 0.2)), t[-1] - 5.0, t[-1])
                if not ref_drawn:
                    ax.plot(pct, ref, "k--", lw=1, label="reference")
                    ref_drawn = True
                ax.plot(pct, th, color=f"C{i}", lw=1.1, label=s)
                got.append((s, x))
                drawn.add(s)
            # the experiments keep the scenario's window (the metrics' window)
            if h == "obstruct":
                ax.axvspan(100 * _HUMAN.start, 100 * _HUMAN.end, color="gold", alpha=0.35, lw=0)
            else:
                ax.axvspan(100 * _HUMAN.start, 100 * _HUMAN.end, fill=False, hatch="//", edgecolor="0.6", lw=0.6)
            label = f"{torque:g} N m push in the window" if h == "obstruct" else "relaxed (hatched: the window, no push)"
            ax.set_title(f"({'ACE'[r] if c == 0 else 'BDF'[r]}) {p} kPa, {label}", fontsize=9)
            if got:
                dev = max(x.metrics["window_max_pressure_deviation_kpa"] for _, x in got)
                if h == "obstruct":
                    lag = [x.metrics["window_max_lag_deg"] for _, x in got]
                    extra = [v for v in (overshoot_beyond_relaxed(o, pre, s, p, torque) for s, _ in got) if v is not None]
                    text = (f"lag in the window: {np.mean(lag):.1f} deg mean,\n  {max(lag):.1f} largest\n"
                            + (f"after the release: {max(extra):+.1f} deg past\n  beyond relaxed (largest)\n"
                               if extra else "")
                            + f"average pressure: at most\n  {dev:.1f} kPa off {p}")
                else:
                    rms = [x.metrics["window_rms_error_deg"] for _, x in got]
                    text = (f"window RMS {np.mean(rms):.1f} deg (mean)\n"
                            f"average pressure: at most\n  {dev:.1f} kPa off {p}")
                # above the stance (below 20 deg before 55 % of the cycle), clear of every curve
                ax.text(0.02, 0.52 if h == "obstruct" else 0.62, text, transform=ax.transAxes, fontsize=7.2, va="bottom",
                        bbox=dict(facecolor="white", alpha=0.85, lw=0))
            ax.grid(alpha=0.3)
            if c == 0:
                ax.set_ylabel("knee angle (deg)")
            if r == 2:
                ax.set_xlabel("gait cycle (%)")
    axes[0, 0].legend(fontsize=7, loc="lower left", bbox_to_anchor=(0.0, 0.36), ncol=2)  # under the text
    which = (f"; plotted: the last gait cycle ({cycle[0]} of {cycle[0]}, {cycle[1]:g}-{cycle[2]:g} s)"
             if cycle else "")
    who = "-".join((min(drawn), max(drawn))) if len(drawn) > 1 else "".join(drawn)
    fig.suptitle(f"Fig 4 at {torque:g} N m: subject{'s' if len(drawn) > 1 else ''} {who}, relaxed and obstructing; "
                 "saturation reading: "
                 f"{'pressure (default)' if reading == 'default' else reading}{which}", fontsize=10)
    return _save(fig, out_dir, stem)


def map_figure(cmap: dict, authority: dict, out_dir: str, torques=MAP_TORQUES) -> list[str]:
    """The compliance map against obstruction torque, per pressure: the extra window RMS error
    (mean of the subjects thick, each subject thin) with each pressure's torque authority; and
    the largest back-drive in the window and the largest overshoot past the reference after the
    release beyond the relaxed run's (both over the subjects), with the safety bar (D27)."""

    fig = Figure(figsize=(13, 5), layout="tight")
    ax, ax2 = fig.subplots(1, 2)
    colors = {360: "C0", 270: "C1", 180: "C3"}
    for p in PRESSURES:
        for s, rows in cmap["by_subject"].items():
            ys = [rows[p][T] for T in torques]
            if None not in ys:
                ax.plot(torques, ys, color=colors[p], lw=0.7, alpha=0.35)
        ys = [cmap["mean"][p][T] for T in torques]
        a = authority[p]["mean"]
        if None not in ys:
            ax.plot(torques, ys, "o-", color=colors[p], lw=2.0, ms=4,
                    label=f"{p} kPa, mean of S1-S5 (held-pressure authority {a:.1f} N m, dashed)")
        if 0 < a < max(torques):
            ax.axvline(a, color=colors[p], ls="--", lw=1)
        back = [cmap["backdrive_max"][p][T] for T in torques]
        over = [cmap["release_overshoot"][p][T] for T in torques]
        if None not in back:
            ax2.plot(torques, back, "o-", color=colors[p], lw=1.8, ms=4, label=f"{p} kPa: largest back-drive")
        if None not in over:
            ax2.plot(torques, over, "s:", color=colors[p], lw=1.5, ms=4,
                     label=f"{p} kPa: largest overshoot after the release")
    ax.set_xlabel("obstruction torque (N m)")
    ax.set_ylabel("extra RMS error in the window (deg)")
    ax.set_title("Deviation under obstruction against its torque (thin: each subject)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    ax2.axhline(SAFE_OVERSHOOT_DEG, color="red", lw=1, ls="--", label=f"safety bar: {SAFE_OVERSHOOT_DEG:g} deg past")
    ax2.set_xlabel("obstruction torque (N m)")
    ax2.set_ylabel("deg (largest of S1-S5)")
    ax2.set_title("Back-drive in the window, and past the reference after the release (beyond relaxed)",
                  fontsize=10)
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=7, loc="upper left")
    fig.suptitle("Compliance map", fontsize=11)
    paths = _save(fig, out_dir, "compliance_map")
    return paths


# -- the whole thing ------------------------------------------------------------------------------

def reproduce(out_dir: str, jobs: int | None = None, scheduler: str | None = None, fmu_dir: str = "fmus",
              only: Sequence[str] | None = None, stop_time: float | None = None, progress=None,
              readings: Sequence[str] = tuple(READINGS), overwrite: bool = False) -> dict:
    """Run the experiments (or those whose names start with one of ``only``) under
    ``readings``; write the table, figures, ``reproduce.json`` and ``report.md`` into
    ``out_dir`` (a :class:`~pmexo_fmu.folders.StudyFolder`: results of another configuration
    there are replaced only with ``overwrite``); return the report."""
    unknown = [r for r in readings if r not in READINGS]
    if unknown:
        raise PmexoError(f"unknown reading(s) {unknown}; choose from {list(READINGS)}")
    if only is not None and (isinstance(only, str) or not all(isinstance(o, str) and o.strip() for o in only)):
        raise PmexoError(f"--only {','.join(only) if not isinstance(only, str) else only!r} names an empty prefix "
                         "(or is not a list of them): give run-name prefixes, comma-separated (fig3,fig5)")
    tasks = experiments(stop_time, readings)
    if only is not None:
        tasks = [t for t in tasks if any(t.name.startswith(o) for o in only)]
        if not tasks:
            raise PmexoError(f"--only {','.join(only)} selects no run; run names start with "
                             "fig3, fig4, map, fig5 or a reading's prefix (model:, deadband:, ...)")
    configuration = {"only": list(only) if only else None, "stop_time_s": stop_time, "readings": list(readings)}
    with StudyFolder(out_dir, "pmexo reproduce", configuration, overwrite) as folder:
        t0 = time.perf_counter()
        outcomes = run_batch(tasks, jobs, scheduler, fmu_dir, progress)
        folder.batch_ended(len(outcomes), sum(o.status != "ok" for o in outcomes))
        wall = time.perf_counter() - t0
        write_table(outcomes, out_dir, "runs")
        figs = figures(outcomes, out_dir)
        return write_report(outcomes, out_dir, readings, figs, wall, jobs, scheduler)


def write_report(outcomes: Sequence[Outcome], out_dir: str, readings: Sequence[str], figs: dict,
                 wall: float, jobs: int | None = None, scheduler: str | None = None) -> dict:
    """Judge the trends of ``outcomes`` under ``readings``, draw the compliance map, and write
    ``reproduce.json`` and ``report.md`` (beside the figures ``figs`` already drawn); return the report."""
    table = reading_table(outcomes, readings)
    tr = table.get("default") or trends(outcomes)
    authority = authority_table()
    cmap = compliance_map({x.name: x for x in outcomes})
    if any(v is not None for p in PRESSURES for v in cmap["mean"][p].values() if v != 0.0):
        figs["compliance_map"] = map_figure(cmap, authority, out_dir)
    failed = [{"name": x.name, "error": x.error} for x in outcomes if x.status != "ok"]
    report = {"runs": len(outcomes), "failed": failed, "wall_time_s": wall, "jobs": jobs or os.cpu_count(),
              "scheduler": scheduler, "trends": tr, "readings": {k: READINGS[k][1] for k in readings},
              "trends_by_reading": table, "torque_authority_nm": authority,
              "figures": {k: [os.path.basename(p) for p in v] for k, v in figs.items()},
              "metrics": {x.name: {"parameters": x.overrides, "status": x.status, **{
                  k: v for k, v in x.metrics.items() if not isinstance(v, list)}} for x in outcomes}}
    with open(os.path.join(out_dir, "reproduce.json"), "w") as fh:
        json.dump(json_safe(report), fh, indent=2, allow_nan=False)
    with open(os.path.join(out_dir, "report.md"), "w") as fh:
        fh.write(report_markdown(report, outcomes))
    return report


def _cell(t: dict) -> str:
    return f"**{t['verdict']}**: {t['summary']}"


def report_markdown(report: dict, outcomes: Sequence[Outcome]) -> str:
    o = {x.name: x for x in outcomes}
    lines = ["# The paper's experiments, reproduced by co-simulation", "",
             f"{report['runs']} run{'s' if report['runs'] != 1 else ''} of the pmexo FMUs (Gauss-Seidel, 1 ms plant and sensing, 100 Hz controller) in "
             f"{report['wall_time_s']:.0f} s with {report['jobs']} worker(s). "
             "Every verdict below is computed from the metrics (`pmexo_fmu/reproduce.py: trends`); no parameter "
             "was tuned to make a trend appear. `Dn` are the model's decisions in `docs/model.md`.", ""]
    if report["failed"]:
        lines += ["**Failed runs:** " + "; ".join(f"`{f['name']}`: {f['error']}" for f in report["failed"]), ""]
    lines += _trend_sections(report)
    lines += _mechanisms(report)
    lines += _fig4_section(report)
    lines += _map_section(report, o)
    lines += _figure_sections(report, o)
    lines += ["## Subjects", "", "Leg segments from Winter's tables (D17); the controller keeps "
              "TABLE I's J = 0.2 kg m^2 and G = 20 N m.", "", "| subject | sex | height (m) | mass (kg) |",
              "|---|---|---|---|"]
    for name, s in SUBJECTS.items():
        lines.append(f"| {name} | {s.sex} | {s.height:g} | {s.mass:g} |")
    lines += ["", "Files: `runs.csv`, `runs.json` (every run's metrics), `reproduce.json`, figures as PNG and SVG.", ""]
    return "\n".join(lines)


def _trend_sections(report: dict) -> list[str]:
    """The trends judged under the default reading, and every trend under every reading."""
    lines: list[str] = []
    judged = [i for i, t in enumerate(report["trends"]) if t["verdict"] != "not enough runs"]
    skipped = [t["claim"] for t in report["trends"] if t["verdict"] == "not enough runs"]
    if judged:
        lines += ["## Trends under the default reading", "",
                  f"Reading: {READINGS['default'][1]}.", "",
                  "| the paper reports | this model | numbers |", "|---|---|---|"]
        for i in judged:
            t = report["trends"][i]
            lines.append(f"| {t['claim']} | **{t['verdict']}** | {t['summary']} |")
        lines.append("")
    if skipped:
        lines += ["Not judged (their experiments were not run, see `--only`): " + "; ".join(skipped) + ".", ""]
    table = report.get("trends_by_reading", {})
    if len(table) > 1 and judged:
        lines += ["## Every trend under every reading", "",
                  "The same experiments under each reading the model offers (scenario parameters in brackets). "
                  "The obstruction trend is judged over the swept torques: S1-S5 at "
                  + ", ".join(f"{T:g}" for T in MAP_TORQUES[1:]) + " N m for the default reading, S1-S5 at "
                  + ", ".join(f"{T:g}" for T in READING_MAP_TORQUES[1:]) + " N m for the other saturation readings ("
                  + ", ".join(SATURATION_READINGS) + "), S1 at the same torques for the rest.", ""]
        head = "| trend | " + " | ".join(f"{k} ({', '.join(f'{a}={b}' for a, b in READINGS[k][0].items()) or 'defaults'})"
                                        for k in table) + " |"
        lines += [head, "|---|" + "---|" * len(table)]
        for i, claim in enumerate(CLAIMS):
            if i in judged:
                lines.append(f"| {claim} | " + " | ".join(_cell(table[k][i]) for k in table) + " |")
        lines.append("")
    return lines


def _figure_sections(report: dict, o: dict[str, Outcome]) -> list[str]:
    """The sections of Fig 3-5: each figure and the table of its runs."""
    lines: list[str] = []
    for key, title in (("fig3", "Fig 3: gait tracking and average-pressure steps"),
                       ("fig4", "Fig 4: compliance with five subjects"),
                       ("fig5", "Fig 5: bandwidth")):
        if key in report["figures"]:
            lines += [f"## {title}", "", f"![{key}]({key}.png)", ""]
        if key == "fig3" and "fig3" in o and o["fig3"].status == "ok":
            m = o["fig3"].metrics
            lines += [f"RMS knee error {m['rms_error_deg']:.2f} deg, maximum {m['max_error_deg']:.2f} deg, RMS "
                      f"average-pressure error {m['rms_pressure_error_kpa']:.1f} kPa.", "",
                      "| segment | set point | RMS error (deg) | max error (deg) | rise 10-90 % (s) | overshoot (kPa) |",
                      "|---|---|---|---|---|---|"]
            for s in m.get("segments", []):
                if s.get("too_short"):
                    lines.append(f"| {s['start_s']:g}-{s['end_s']:g} s | {s['p0_kpa']:g} kPa | too short | | | |")
                    continue
                lines.append(f"| {s['start_s']:g}-{s['end_s']:g} s | {s['p0_kpa']:g} kPa | {s['rms_error_deg']:.2f} | "
                             f"{s['max_error_deg']:.2f} | {s.get('rise_time_s', float('nan')):.2f} | "
                             f"{s.get('overshoot_kpa', float('nan')):.2f} |")
            lines.append("")
        if key == "fig4":
            rows = []
            for p in PRESSURES:
                for s in FIG4_SUBJECTS:
                    a, b = o.get(f"fig4-{s}-{p}-relaxed"), o.get(f"fig4-{s}-{p}-obstruct")
                    if a is None or b is None or a.status != "ok" or b.status != "ok":
                        continue
                    rows.append(f"| {s} | {p} | {a.metrics['rms_error_deg']:.2f} | {b.metrics['rms_error_deg']:.2f} | "
                                f"{a.metrics['window_rms_error_deg']:.2f} | {b.metrics['window_rms_error_deg']:.2f} | "
                                f"{b.metrics['window_mean_error_deg']:+.2f} |")
            if rows:
                lines += [f"Obstruction at {FIG4_TORQUE:g} N m (an assumption: the compliance map sweeps it).", "",
                          "| subject | kPa | RMS relaxed (deg) | RMS obstructing (deg) | window RMS relaxed | "
                          "window RMS obstructing | window mean error obstructing |", "|---|---|---|---|---|---|---|"]
                lines += rows + [""]
        if key == "fig5":
            rows = []
            for f in FREQUENCIES:
                x = o.get(f"fig5-{f:g}")
                if x is not None and x.status == "ok":
                    m = x.metrics
                    rows.append(f"| {f:g} Hz | {m['rms_error_deg']:.2f} | {m['max_error_deg']:.2f} | "
                                f"{m['phase_lag_pct']:.2f} | {1e3 * m['phase_lag_s']:.0f} |")
            if rows:
                lines += ["| frequency | RMS error (deg) | max error (deg) | phase lag (% of cycle) | lag (ms) |",
                          "|---|---|---|---|---|"] + rows + [""]
    return lines


def _fig4_section(report: dict) -> list[str]:
    """Fig 4 judged as the paper judges it, under each saturation reading that was run."""
    table = report.get("trends_by_reading", {})
    readings = [r for r in ("default", *SATURATION_READINGS) if r in table]
    rows = []
    for r in readings:
        acc = table[r][0]["numbers"]["mean_rms_error_deg_by_kpa"]
        cmap = table[r][1]["numbers"]["compliance_map"]
        if FIG4_TORQUE not in cmap["mean"][180]:
            continue
        name = "pressure (default)" if r == "default" else r
        for p in PRESSURES:
            cells = [acc[p], cmap["window_rms"][p][0.0], cmap["window_rms"][p][FIG4_TORQUE], cmap["mean"][p][FIG4_TORQUE],
                     cmap["backdrive"][p][FIG4_TORQUE], cmap["p0_excursion"][p][0.0],
                     cmap["p0_excursion"][p][FIG4_TORQUE]]
            rows.append(f"| {name} | {p} | " + " | ".join("n/a" if v is None else f"{v:.{0 if i >= 5 else 2}f}"
                                                         for i, v in enumerate(cells)) + " |")
    if not rows:
        return []
    return ["## Fig 4 judged as the paper judges it", "",
            f"S1-S5, mean (pressure: largest of the subjects), obstruction window 60-72 % of the cycle, a "
            f"{FIG4_TORQUE:g} N m push. The paper: accuracy and the deviation under obstruction fall as the average "
            "pressure falls, and the average pressure is \"regulated at 360, 270 and 180 KPa\" while the subjects "
            "push. The saturation reading decides what the controller gives up when the valves cannot give its "
            "command (D25).", "",
            "| saturation | kPa | RMS relaxed (deg) | window RMS relaxed (deg) | window RMS pushed (deg) | "
            "extra (deg) | back-drive (deg) | pressure off set point relaxed (kPa) | pushed (kPa) |",
            "|---|---|---|---|---|---|---|---|---|", *rows, "",
            *[f"![Fig 4 under {r}]({'fig4' if r == 'default' else f'fig4-{r}'}.png)" for r in readings
              if ('fig4' if r == 'default' else f'fig4-{r}') in report["figures"]], ""]


def _map_section(report: dict, o: dict) -> list[str]:
    if "compliance_map" not in report["figures"]:
        return []
    t = next(x for x in report["trends"] if x["claim"] == CLAIMS[1])
    cmap = t["numbers"]["compliance_map"]
    auth = report["torque_authority_nm"]
    lines = ["## The compliance map", "",
             "The paper gives no number for the subjects' obstruction (\"with great effort but without feeling any "
             "discomfort\"), so the deviation is measured over a sweep of the obstruction torque (D20): the extra RMS "
             "knee error in the obstruction window (60-72 % of the cycle) over the relaxed run's, mean of S1-S5.", "",
             "![compliance map](compliance_map.png)", "",
             "| torque (N m) | " + " | ".join(f"{p} kPa: extra RMS (deg) | {p} kPa: pressure off set point (kPa)"
                                             for p in PRESSURES) + " | ordering 180 > 270 > 360: window RMS / extra |",
             "|---|" + "---|---|" * len(PRESSURES) + "---|"]
    for T in MAP_TORQUES:
        cells = []
        for p in PRESSURES:
            d = cmap["mean"][p][T]
            dev = cmap["p0_excursion"][p][T]
            cells.append(f"{d:.2f}" if d is not None else "n/a")
            cells.append(f"{dev:.0f}" if dev is not None else "n/a")
        order = ""
        if T != 0.0:
            d = [cmap["window_rms"][p][T] for p in (180, 270, 360)]
            x = [cmap["mean"][p][T] for p in (180, 270, 360)]
            order = ("n/a" if None in d else ("holds" if _decreasing(d) else "no")) + " / " + (
                "n/a" if None in x else ("holds" if _decreasing(x) else "no"))
        lines.append(f"| {T:g} | " + " | ".join(cells) + f" | {order} |")
    lines += ["", f"**The paper's ordering holds at:** {t['summary']}.", "",
              "Torque authority (D18): the flexion torque the muscles can give beyond what the reference needs, at a "
              "held average pressure (P_E >= 0, P_F <= P_s), least over the window along the reference, N m:", "",
              "| pressure | " + " | ".join(FIG4_SUBJECTS) + " | mean |", "|---|" + "---|" * (len(FIG4_SUBJECTS) + 1)]
    for p in PRESSURES:
        a = auth[p]
        lines.append(f"| {p} kPa | " + " | ".join(f"{a['by_subject'][s]:.1f}" for s in FIG4_SUBJECTS)
                     + f" | {a['mean']:.1f} |")
    lines += ["", "\"Pressure off set point\" is the average pressure's largest distance from its set point in the "
              "window (largest of the subjects): where it is large, the controller has given up the set point to hold "
              "the trajectory, so the set point no longer sets the joint's compliance and the held-pressure authority "
              "no longer bounds the push it resists (the `clip` reading, D25).", ""]
    by_s = cmap["by_subject"]
    lines += ["Per subject (extra window RMS, deg):", "",
              "| subject | kPa | " + " | ".join(f"{T:g} N m" for T in MAP_TORQUES[1:]) + " |",
              "|---|---|" + "---|" * (len(MAP_TORQUES) - 1)]
    for s in by_s:
        for p in PRESSURES:
            lines.append(f"| {s} | {p} | " + " | ".join(
                f"{by_s[s][p][T]:.2f}" if by_s[s][p][T] is not None else "n/a" for T in MAP_TORQUES[1:]) + " |")
    lines.append("")
    return lines


def _mechanisms(report: dict) -> list[str]:
    """What the readings say about each trend the default reading does not show."""
    table = report.get("trends_by_reading", {})
    default = report["trends"]
    out = []
    for i, t in enumerate(default):
        if t["verdict"] in ("reproduced", "not enough runs"):
            continue
        shown = [k for k in table if k != "default" and table[k][i]["verdict"] == "reproduced"]
        part = [k for k in table if k != "default" and table[k][i]["verdict"] == "in part"]
        where = []
        if shown:
            where.append("it appears under " + ", ".join(f"`{k}` ({READINGS[k][1]})" for k in shown))
        if part:
            where.append("in part under " + ", ".join(f"`{k}`" for k in part))
        text = f"- *{t['claim']}* ({t['verdict']} by default): " + ("; ".join(where) if where else
                                                                    "it appears under no reading") + ". "
        text += MECHANISM_TEXT[i]
        out.append(text)
    if not out:
        return []
    return ["## Why a trend does not appear", "", *out, ""]


MECHANISM_TEXT = (
    "With the measured acceleration in sigma1 the controller inverts the muscles' pressure-dependent force "
    "law (eq 6) through its model, so the closed loop's stiffness is set by lambda and k1/phi1, not by the "
    "muscles' pressure: the average pressure shows where it limits the torque (the torque authority below, "
    "D18) while the controller holds it (saturation=pressure, D25), or where the valve's dead band takes flow "
    "away at low pressures. With the model acceleration the loop is a spring J*lambda^2 against the unmodelled "
    "leg at every pressure (D11).",
    "Where the average pressure leaves its set point under a push (the 'pressure off set point' column of the "
    "compliance map; with saturation=clip the law keeps the trajectory first and the pressure rises, D25), the set "
    "point does not set the joint's compliance and the deviation is the sliding surface's, nearly the same at every "
    "pressure. Where no valve saturates (low torques) the deviation is the unsaturated loop's finite rejection of "
    "the push, set by lambda and k1/phi1 through the measured acceleration, not by the pressure (D18).",
    "At the higher frequencies the error is the knee swinging past the reference (Fig 5: the flexion peak "
    "and the loading response), not lag, which stays within about 1 % of the cycle: the controller inverts "
    "TABLE I's inertia and gravity, not those of the strapped leg (D17), and the mismatch weighs more as the "
    "reference's acceleration grows with the square of the frequency. On the mechanism alone (subject=none, "
    "plant = controller model) the error hardly grows with frequency (D18).",
    "The robust gain k2 = 50 kPa/s sets the slope of the rise; a valve that passes no flow in its dead band "
    "lets the pressure loop overshoot.",
    "The per-segment errors of Fig 3's run (one subject, one cycle pattern) are listed above.",
    "After a release the knee is driven by the pressure difference the push built up; the law brakes it "
    "through sigma1's robust term, whose effect in the plant is zeta1 times what the law asks (eq 45-46): "
    "with TABLE I's gain and the mechanism's J that is slower than the surface itself and the knee springs "
    "past the reference; with the gain sized by eq 43-49 (D27) the excursion stays small, and what remains at "
    "the hardest pushes is the knee returning from far behind at the surface's own pace (lambda), which can "
    "pass the reference at about the reference's peak speed"
)
