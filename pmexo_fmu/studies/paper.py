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

Every verdict in the report is computed from the metrics by :func:`trends`. This module holds
the runs and the judging; :mod:`pmexo_fmu.studies.paper_figures` draws the figures,
:mod:`pmexo_fmu.studies.paper_report` writes the report and :mod:`pmexo_fmu.studies.reproduce` runs the whole.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from pmexo_fmu.components.shared.plant import torque_authority
from pmexo_fmu.runs.metrics import SAFE_OVERSHOOT_DEG, SAFE_VALVE_REVERSALS_PER_S
from pmexo_fmu.components.human_torque.model import HumanTorque
from pmexo_fmu.system.scenarios import build
from pmexo_fmu.studies.sweep import Outcome, Task, shortened

HUMAN = HumanTorque()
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


def decreasing(xs):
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
        if decreasing(d):
            holds.append(T)
    return holds, judged


def frequency_table(outcomes, pre=""):
    return {f: (_m(outcomes, f"{pre}fig5-{f:g}", "rms_error_deg"), _m(outcomes, f"{pre}fig5-{f:g}", "phase_lag_pct"))
            for f in FREQUENCIES}


def authority_table(subjects=FIG4_SUBJECTS, points: int = 25) -> dict:
    """Flexion torque left to resist an obstruction at a held average pressure, N m: for
    each pressure and subject, the least over the obstruction window of
    :func:`~pmexo_fmu.components.shared.plant.torque_authority` along the reference (D18)."""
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
    ok = None if None in acc.values() else decreasing([acc[180], acc[270], acc[360]])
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
    ok = None if len(per) < 2 else decreasing([e for _, e in per])
    out.append(_trend(CLAIMS[4], _verdict(ok), {"rms_error_deg_by_segment_kpa": dict(per)},
                      "RMS error per set-point segment: " + (", ".join(f"{p:g} kPa {e:.2f} deg" for p, e in per)
                                                            or "no segments")))
    out.append(sudden_movement(o, pre, subjects, torques, cmap))
    return out


def sudden_movement(o: dict, pre: str, subjects, torques, cmap: dict) -> dict:
    """The safety trend (D27) under one reading, judged at each pushed torque of the map: after the
    release, every subject at every pressure at most :data:`~pmexo_fmu.runs.metrics.SAFE_OVERSHOOT_DEG`
    further past the reference than in the relaxed run and no faster past it than the reference's
    peak speed, and no valve reversing more than :data:`~pmexo_fmu.runs.metrics.SAFE_VALVE_REVERSALS_PER_S`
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
