"""Studies beyond the paper: its two forward-looking claims made measurable (D23, D24).

- :func:`integral_study` (``pmexo study integral``): the subject obstructs the flexion in the
  paper's window, then lets go; the standard surface (eq 31), the integral surface the paper
  rejects, and the integral surface with anti-windup, compared after the release on peak knee
  velocity and jerk, overshoot past the reference and valve activity, at 180/270/360 kPa and
  over a sweep of obstruction torques (D20: no single effort is assumed).
- :func:`assist_study` (``pmexo study assist``): the ``assist`` scenario's training run with
  the GaitAssessment module setting the average pressure, against the fixed set point.

Each study writes ``<name>.json``, ``<name>.md`` (tables and verdict) and a figure (PNG and SVG).
Neither study tunes either controller: every gain is TABLE I's (D12), every parameter of the
new parts is documented with its reason in docs/model.md.
"""

from __future__ import annotations

import json
import math
import os
from typing import Any, Sequence

import numpy as np
from matplotlib.figure import Figure

from pmexo_fmu.errors import PmexoError
from pmexo_fmu.runs.results import save_figure
from pmexo_fmu.runs.folders import StudyFolder, json_safe
from pmexo_fmu.runs.metrics import valve_reversals
from pmexo_fmu.system.scenarios import build
from pmexo_fmu.system.loop import optional_columns, p0_column
from pmexo_fmu.studies.sweep import Task, run_batch

ENGINES = ("cosim", "monolithic")
PRESSURES_KPA = (180, 270, 360)
OBSTRUCT_TORQUES_NM = (10.0, 20.0, 30.0)
ANTI_WINDUP_TOLERANCE_DEG = 1.0
"""The anti-windup variant clamps the integral so that lam^3 |z| never exceeds 3 lam^2 e_tol:
the integral may pull no harder than a steady error of e_tol = 1 deg does through the surface's
3 lam^2 e term (D23)."""
POST_RELEASE_S = 0.5
"""Window after the release the safety metrics are taken over, s: four of the surface's time
constants 1/lam at lam = 8 1/s, long enough for the integral to unwind (D23)."""
SURFACES_STUDIED = ("standard", "integral", "integral+anti-windup")
TRACE = ("time", "knee.theta", "knee.dtheta", "knee.ddtheta", "reference.theta_ref", "reference.dtheta_ref",
         "controller.A_F", "controller.A_E", "controller.e_integral", "human.tau_h",
         "muscle_pressure.P_F", "muscle_pressure.P_E", "reference.P0_ref")


def anti_windup_limit_deg_s(lam: float = 8.0, tolerance_deg: float = ANTI_WINDUP_TOLERANCE_DEG) -> float:
    """The anti-windup clamp of the integral of e, deg s: 3 e_tol / lam (see
    :data:`ANTI_WINDUP_TOLERANCE_DEG`)."""
    return 3.0 * tolerance_deg / lam


def _surface_overrides(variant: str, lam: float = 8.0) -> dict[str, Any]:
    if variant == "standard":
        return {"surface": "standard"}
    if variant == "integral":
        return {"surface": "integral", "integral_limit_deg_s": 0.0}
    if variant == "integral+anti-windup":
        return {"surface": "integral", "integral_limit_deg_s": anti_windup_limit_deg_s(lam)}
    raise PmexoError(f"unknown surface variant {variant!r}; choose one of {SURFACES_STUDIED}")


def _run_all(jobs_list: Sequence[tuple[str, dict]], engine: str, fmu_dir: str, jobs: int | None, progress=None):
    """The traces and the metrics (tracking and safety, D27) of every (scenario, overrides) run, on
    the batch runner of the sweeps (a run that fails, or a worker that dies, is reported by name and
    the study stops)."""
    if engine not in ENGINES:
        raise PmexoError(f"unknown engine {engine!r}; choose one of {ENGINES}")
    tasks = [Task(f"{i}:{s}:{json.dumps(o, sort_keys=True)}", s, o, None, engine, series=True)
             for i, (s, o) in enumerate(jobs_list)]
    outcomes = run_batch(tasks, jobs, None, fmu_dir, progress)
    failed = [o for o in outcomes if o.status != "ok"]
    if failed:
        raise PmexoError(f"{len(failed)} of {len(outcomes)} study runs failed; the first, "
                         f"{failed[0].scenario} with {failed[0].overrides}: {failed[0].error}")
    traces = []
    for o in outcomes:
        columns, data = o.series
        traces.append({c: data[:, i] for i, c in enumerate(columns) if c in TRACE or c in optional_columns()})
    return traces, [o.metrics for o in outcomes]


# -- integral surface ---------------------------------------------------------------------


def release_metrics(tr: dict[str, Sequence[float]], frequency: float, window_end: float, cycles: int,
                    a_max: float, post: float = POST_RELEASE_S) -> dict[str, float]:
    """Safety metrics after each release (the end of the obstruction window, every cycle after
    the first), worst over the releases.

    - ``peak_velocity_deg_s``: the largest |knee velocity| in the post-release window, and
      ``peak_velocity_excess_deg_s``: its excess over the reference's largest |velocity| there;
    - ``peak_jerk_deg_s3``: the largest |d theta''/dt| there, from the recorded acceleration at
      100 Hz by differences;
    - ``overshoot_deg``: the largest theta - theta_ref there (the obstruction holds the knee
      below the reference in flexion: a positive value is a knee driven past the reference);
    - ``valve_reversals_per_s``: swings of the two valve commands across eq 51's +-2 % band per
      second there (:func:`~pmexo_fmu.runs.metrics.valve_reversals`), and
      ``valve_travel_per_s``: their total variation per second, in full strokes A_max;
    - ``integral_at_release_deg_s``: the integral of e the controller carries at the release,
      and ``max_lag_deg``: the largest -(theta - theta_ref) during the obstruction.
    """
    t = np.asarray(tr["time"])
    e = np.degrees(np.asarray(tr["knee.theta"]) - np.asarray(tr["reference.theta_ref"]))
    v = np.degrees(np.asarray(tr["knee.dtheta"]))
    vr = np.degrees(np.asarray(tr["reference.dtheta_ref"]))
    acc = np.degrees(np.asarray(tr["knee.ddtheta"]))
    A = np.vstack([np.asarray(tr["controller.A_F"]), np.asarray(tr["controller.A_E"])])
    z = np.degrees(np.asarray(tr["controller.e_integral"]))
    tau = np.asarray(tr["human.tau_h"])
    dt = float(t[1] - t[0])
    jerk = np.abs(np.diff(acc)) / dt
    out: dict[str, float] = {}
    period = 1.0 / frequency
    worst: dict[str, float] = {}
    for c in range(1, cycles):
        t_rel = (c + window_end) * period
        m = (t >= t_rel - 1e-9) & (t <= t_rel + post + 1e-9)
        if m.sum() < 3:
            continue
        idx = np.flatnonzero(m)
        obstructing = (tau < 0.0) & (t >= c * period) & (t <= t_rel + 1e-9)
        # swings across eq 51's +-2 % band, as every run's safety metrics count them (D27), both valves
        reversals = sum(valve_reversals(t[idx], A[i, idx], a_max) for i in range(2))
        travel = float(np.sum(np.abs(np.diff(A[:, idx], axis=1)))) / a_max
        span = float(t[idx[-1]] - t[idx[0]])
        vals = {
            "peak_velocity_deg_s": float(np.max(np.abs(v[idx]))),
            "peak_velocity_excess_deg_s": float(np.max(np.abs(v[idx])) - np.max(np.abs(vr[idx]))),
            "peak_jerk_deg_s3": float(np.max(jerk[idx[:-1]])),
            "overshoot_deg": float(np.max(e[idx])),
            "valve_reversals_per_s": reversals,
            "valve_travel_per_s": travel / span,
            "integral_at_release_deg_s": float(z[idx[0]]),
            "max_lag_deg": float(np.max(-e[obstructing])) if obstructing.any() else 0.0,
        }
        for k, val in vals.items():
            key_abs = k == "integral_at_release_deg_s"
            if k not in worst or (abs(val) if key_abs else val) > (abs(worst[k]) if key_abs else worst[k]):
                worst[k] = val
    out.update(worst)
    return out


def integral_study(out_dir: str, engine: str = "cosim", fmu_dir: str = "fmus", jobs: int | None = None,
                   pressures: Sequence[float] = PRESSURES_KPA, torques: Sequence[float] = OBSTRUCT_TORQUES_NM,
                   subject: str = "S1", cycles: int = 3, figure: bool = True, overwrite: bool = False,
                   progress=None) -> dict:
    """The integral-surface safety study (module docstring); writes integral.json/.md/.png into
    ``out_dir``, a :class:`~pmexo_fmu.runs.folders.StudyFolder` (a study of another configuration there
    is replaced only with ``overwrite``); ``progress(outcome, done, total)`` hears of each run as it ends."""
    configuration = {"engine": engine, "pressures_kpa": list(pressures), "torques_nm": list(torques),
                     "subject": subject, "cycles": cycles}
    with StudyFolder(out_dir, "pmexo study integral", configuration, overwrite):
        return _integral_into(out_dir, engine, fmu_dir, jobs, pressures, torques, subject, cycles, figure, progress)


def _integral_into(out_dir, engine, fmu_dir, jobs, pressures, torques, subject, cycles, figure, progress=None) -> dict:
    base = {"subject": subject, "human": "obstruct", "cycles": cycles}
    conds = [(p, tq, s) for p in pressures for tq in torques for s in SURFACES_STUDIED]
    relaxed = [(p, s) for p in pressures for s in SURFACES_STUDIED]
    jobs_list = [("compliance", {**base, "p0_kpa": p, "obstruct_torque_nm": tq, **_surface_overrides(s)})
                 for p, tq, s in conds]
    jobs_list += [("compliance", {**base, "human": "relaxed", "p0_kpa": p, **_surface_overrides(s)})
                  for p, s in relaxed]
    traces, _ = _run_all(jobs_list, engine, fmu_dir, jobs, progress)
    setup = build("compliance", base)
    f, we = setup.human.frequency, setup.human.end
    a_max = setup.plant.valve.A_max
    rows = []
    for (p, tq, s), tr in zip(conds, traces[:len(conds)]):
        rows.append({"p0_kpa": p, "torque_nm": tq, "surface": s,
                     **release_metrics(tr, f, we, cycles, a_max)})
    base_rows = []
    for (p, s), tr in zip(relaxed, traces[len(conds):]):
        m = release_metrics(tr, f, we, cycles, a_max)
        t = np.asarray(tr["time"])
        e = np.degrees(np.asarray(tr["knee.theta"]) - np.asarray(tr["reference.theta_ref"]))[t >= 1.0 / f]
        base_rows.append({"p0_kpa": p, "surface": s, "rms_error_deg": float(np.sqrt(np.mean(e ** 2))), **m})
    report = {"engine": engine, "subject": subject, "cycles": cycles, "post_release_s": POST_RELEASE_S,
              "anti_windup_limit_deg_s": anti_windup_limit_deg_s(setup.controller.lam),
              "window": [setup.human.start, setup.human.end], "ramp": setup.human.ramp,
              "obstructed": rows, "relaxed": base_rows}
    report["verdict"] = integral_verdict(rows)
    files = []
    if figure:
        pick = {(p, s): tr for (p, tq, s), tr in zip(conds, traces) if tq == max(torques)}
        files = integral_figure(pick, pressures, f, we, max(torques), out_dir)
    report["figures"] = files
    return _written(report, out_dir, "integral", integral_markdown)


def _written(report: dict, out_dir: str, name: str, markdown) -> dict:
    """``report``, once written as ``NAME.json`` and, through ``markdown``, ``NAME.md``."""
    with open(os.path.join(out_dir, f"{name}.json"), "w") as fh:
        json.dump(json_safe(report), fh, indent=1)
    with open(os.path.join(out_dir, f"{name}.md"), "w") as fh:
        fh.write(markdown(report))
    return report


SAFETY_KEYS = ("peak_velocity_excess_deg_s", "peak_jerk_deg_s3", "overshoot_deg", "valve_reversals_per_s")


def integral_verdict(rows: Sequence[dict]) -> dict:
    """For each safety metric, in how many conditions (pressure x torque) the integral surface
    without anti-windup is worse than the standard surface, and the same for anti-windup."""
    by = {(r["p0_kpa"], r["torque_nm"], r["surface"]): r for r in rows}
    conds = sorted({(r["p0_kpa"], r["torque_nm"]) for r in rows})
    out = {}
    for variant in ("integral", "integral+anti-windup"):
        d = {}
        for k in SAFETY_KEYS:
            worse = [c for c in conds if by[(*c, variant)][k] > by[(*c, "standard")][k]]
            d[k] = {"worse_in": len(worse), "of": len(conds)}
        out[variant] = d
    worse_all = all(out["integral"][k]["worse_in"] == out["integral"][k]["of"] for k in SAFETY_KEYS)
    worse_none = all(out["integral"][k]["worse_in"] == 0 for k in SAFETY_KEYS)
    out["paper_claim"] = "holds" if worse_all else ("does not hold" if worse_none else "holds in part")
    return out


def integral_figure(pick: dict, pressures, frequency: float, window_end: float, torque: float,
                    out_dir: str) -> list[str]:
    fig = Figure(figsize=(4.2 * len(pressures), 8.5))
    axes = fig.subplots(3, len(pressures), sharex=True, squeeze=False)
    period = 1.0 / frequency
    colours = {"standard": "C0", "integral": "C3", "integral+anti-windup": "C2"}
    for j, p in enumerate(pressures):
        for s in SURFACES_STUDIED:
            tr = pick[(p, s)]
            t = np.asarray(tr["time"])
            m = (t >= period) & (t <= 2 * period)
            x = t[m] / period - 1.0
            e = np.degrees(np.asarray(tr["knee.theta"]) - np.asarray(tr["reference.theta_ref"]))
            axes[0, j].plot(x * 100, e[m], colours[s], lw=1, label=s)
            axes[1, j].plot(x * 100, np.degrees(np.asarray(tr["knee.dtheta"]))[m], colours[s], lw=1)
            axes[2, j].plot(x * 100, np.asarray(tr["controller.A_F"])[m] * 1e6, colours[s], lw=0.8)
        tr = pick[(p, "standard")]
        t = np.asarray(tr["time"])
        m = (t >= period) & (t <= 2 * period)
        axes[1, j].plot((t[m] / period - 1.0) * 100, np.degrees(np.asarray(tr["reference.dtheta_ref"]))[m],
                        "k--", lw=0.8, label="reference")
        for i in range(3):
            ax = axes[i, j]
            ax.axvspan(60, window_end * 100, color="0.9")
            ax.axvline(window_end * 100, color="0.5", lw=0.6)
            ax.axvspan(window_end * 100, (window_end + POST_RELEASE_S / period) * 100, color="orange", alpha=0.12)
            ax.grid(alpha=0.3)
        axes[0, j].set_title(f"{p:g} kPa, obstruction {torque:g} N m")
        axes[2, j].set_xlabel("gait cycle, % (second cycle)")
    axes[0, 0].set_ylabel("knee error theta - theta_ref, deg")
    axes[1, 0].set_ylabel("knee velocity, deg/s")
    axes[2, 0].set_ylabel("flexor valve area A_F, mm^2")
    axes[0, 0].legend(fontsize=8)
    axes[1, 0].legend(fontsize=8)
    fig.suptitle("Integral sliding surface: obstruction (grey) and release (orange: the metrics' window)")
    fig.tight_layout()
    return save_figure(fig, out_dir, "integral", dpi=110)


def _table(rows: Sequence[dict], keys: Sequence[tuple[str, str, str]]) -> list[str]:
    lines = ["| " + " | ".join(h for _, h, _ in keys) + " |", "|" + "---|" * len(keys)]
    for r in rows:
        lines.append("| " + " | ".join(format(r[k], f) if f else str(r[k]) for k, _, f in keys) + " |")
    return lines


def integral_markdown(report: dict) -> str:
    keys = [("p0_kpa", "P0 kPa", ""), ("torque_nm", "obstruction N m", "g"), ("surface", "surface", ""),
            ("max_lag_deg", "max lag deg", ".2f"), ("integral_at_release_deg_s", "integral at release deg s", ".3f"),
            ("peak_velocity_deg_s", "peak velocity deg/s", ".1f"),
            ("peak_velocity_excess_deg_s", "over reference deg/s", ".1f"),
            ("peak_jerk_deg_s3", "peak jerk deg/s^3", ".0f"), ("overshoot_deg", "overshoot deg", ".2f"),
            ("valve_reversals_per_s", "valve reversals /s", ".1f"), ("valve_travel_per_s", "valve travel A_max/s", ".2f")]
    v = report["verdict"]
    lines = [
        "# Integral sliding surface after a release",
        "",
        f"Engine: {report['engine']}; subject {report['subject']}; {report['cycles']} gait cycles at 0.2 Hz; the "
        f"subject obstructs the flexion from {report['window'][0]:.0%} to {report['window'][1]:.0%} of each cycle "
        f"(ramps of {report['ramp']:.0%}) and lets go at its end. Metrics over the {report['post_release_s']:g} s "
        "after each release (cycles 2 and 3, the worse of the two). The anti-windup variant clamps the integral "
        f"at {report['anti_windup_limit_deg_s']:.3f} deg s. Every surface has the default robust gain (eq 43-49, D27).",
        "",
        f"**The paper's claim (sudden movement or high-frequency oscillation after a release): {v['paper_claim']}.**",
        "",
        "Conditions (pressure x obstruction) in which each integral variant is worse than the standard surface:",
        "",
        "| metric | integral | integral + anti-windup |", "|---|---|---|",
    ]
    for k in SAFETY_KEYS:
        a, b = v["integral"][k], v["integral+anti-windup"][k]
        lines.append(f"| {k} | {a['worse_in']} of {a['of']} | {b['worse_in']} of {b['of']} |")
    lines += ["", "## Obstructed, then released", ""] + _table(report["obstructed"], keys)
    lines += ["", "## Relaxed subject (the same windows, no obstruction): the baseline", ""]
    lines += _table(report["relaxed"], [("p0_kpa", "P0 kPa", ""), ("surface", "surface", ""),
                                        ("rms_error_deg", "RMS error deg", ".2f")] + keys[5:])
    for f in report.get("figures", []):
        if f.endswith(".png"):
            lines += ["", f"![integral surface]({os.path.basename(f)})"]
    return "\n".join(lines) + "\n"


# -- gait assessment ----------------------------------------------------------------------

ASSIST_TOLERANCES_DEG = (0.75, 1.0, 1.25)
"""The module's tolerance, its default and one either side: the study shows how much the
outcome rests on this assumed number (D24)."""


def per_cycle(tr: dict[str, Sequence[float]], frequency: float) -> list[dict[str, float]]:
    """Per gait cycle: RMS knee error (deg), mean average pressure and set point (kPa)."""
    t = np.asarray(tr["time"])
    e = np.degrees(np.asarray(tr["knee.theta"]) - np.asarray(tr["reference.theta_ref"]))
    p = 0.5 * (np.asarray(tr["muscle_pressure.P_F"]) + np.asarray(tr["muscle_pressure.P_E"])) / 1e3
    sp = np.asarray(tr[p0_column(tr)]) / 1e3
    tau = np.asarray(tr["human.tau_h"])
    period = 1.0 / frequency
    out = []
    for c in range(int(round(t[-1] * frequency))):
        m = (t >= c * period - 1e-9) & (t < (c + 1) * period - 1e-9)
        out.append({"cycle": c + 1, "rms_error_deg": float(np.sqrt(np.mean(e[m] ** 2))),
                    "mean_pressure_kpa": float(np.mean(p[m])), "set_point_kpa": float(np.mean(sp[m])),
                    "rms_human_torque_nm": float(np.sqrt(np.mean(tau[m] ** 2)))})
    return out


def assist_study(out_dir: str, engine: str = "cosim", fmu_dir: str = "fmus", jobs: int | None = None,
                 tolerances: Sequence[float] = ASSIST_TOLERANCES_DEG, overrides: dict | None = None,
                 figure: bool = True, overwrite: bool = False, progress=None) -> dict:
    """The training run with the GaitAssessment module against the fixed set point; writes
    assist.json/.md/.png into ``out_dir``, a :class:`~pmexo_fmu.runs.folders.StudyFolder` (a study of
    another configuration there is replaced only with ``overwrite``)."""
    configuration = {"engine": engine, "tolerances_deg": list(tolerances), "set": dict(overrides or {})}
    with StudyFolder(out_dir, "pmexo study assist", configuration, overwrite):
        return _assist_into(out_dir, engine, fmu_dir, jobs, tolerances, overrides, figure, progress)


def _assist_into(out_dir, engine, fmu_dir, jobs, tolerances, overrides, figure, progress=None) -> dict:
    base = dict(overrides or {})
    variants = [("fixed", {**base, "assessment": "off"})]
    variants += [(f"module (tolerance {tol:g} deg)", {**base, "assessment": "on", "aan_tolerance_deg": tol})
                 for tol in tolerances]
    traces, measured = _run_all([("assist", o) for _, o in variants], engine, fmu_dir, jobs, progress)
    setup = build("assist", base)
    f = setup.human.frequency
    v = setup.values
    phases = {"passive": (0, int(v["active_start_cycles"])),
              "active": (int(math.ceil(v["active_end_cycles"])), int(round(v["cycles"])))}
    rows, cycles = [], {}
    for (label, o), tr, mt in zip(variants, traces, measured):
        pc = per_cycle(tr, f)
        cycles[label] = pc
        row = {"run": label}
        for ph, (a, b) in phases.items():
            sel = pc[a:b]
            row[f"{ph}_rms_error_deg"] = float(np.sqrt(np.mean([c["rms_error_deg"] ** 2 for c in sel])))
            row[f"{ph}_mean_pressure_kpa"] = float(np.mean([c["mean_pressure_kpa"] for c in sel]))
        row["whole_rms_error_deg"] = float(np.sqrt(np.mean([c["rms_error_deg"] ** 2 for c in pc])))
        row["whole_mean_pressure_kpa"] = float(np.mean([c["mean_pressure_kpa"] for c in pc]))
        sp = np.asarray(tr[p0_column(tr)])
        row["set_point_range_kpa"] = [float(sp.min() / 1e3), float(sp.max() / 1e3)]
        row["max_set_point_slope_kpa_s"] = float(np.max(np.abs(np.diff(sp))) / (tr["time"][1] - tr["time"][0]) / 1e3)
        for k in ("valve_reversals_per_s", "time_above_speed_limit_s", "release_overshoot_deg", "safety_warnings"):
            row[k] = mt.get(k)  # what the run did to the subject's knee (D27)
        rows.append(row)
    report = {"engine": engine, "parameters": v, "phases_cycles": phases, "runs": rows, "cycles": cycles}
    files = assist_figure(variants, traces, cycles, setup, out_dir) if figure else []
    report["figures"] = files
    return _written(report, out_dir, "assist", assist_markdown)


def assist_figure(variants, traces, cycles, setup, out_dir: str) -> list[str]:
    fig = Figure(figsize=(9, 8.5))
    ax = fig.subplots(3, 1, sharex=True)
    t0 = np.asarray(traces[0]["time"])
    act = np.array([setup.human.activity(t) for t in t0])
    ax[0].plot(t0, act, "k", lw=1.2)
    ax[0].set_ylabel("subject activity gain\n(share of own leg torque)")
    for i, ((label, _), tr) in enumerate(zip(variants, traces)):
        c = "k" if label == "fixed" else f"C{i - 1}"
        t = np.asarray(tr["time"])
        sp = np.asarray(tr[p0_column(tr)]) / 1e3
        p = 0.5 * (np.asarray(tr["muscle_pressure.P_F"]) + np.asarray(tr["muscle_pressure.P_E"])) / 1e3
        ax[1].plot(t, p, c, lw=0.5, alpha=0.5)
        ax[1].plot(t, sp, c, lw=1.5, label=label)
        pc = cycles[label]
        period = 1.0 / setup.human.frequency
        ax[2].step([(x["cycle"] - 1) * period for x in pc] + [pc[-1]["cycle"] * period],
                   [x["rms_error_deg"] for x in pc] + [pc[-1]["rms_error_deg"]], c, where="post", label=label)
    v = setup.values
    for a in ax:
        a.axvspan(v["active_start_cycles"] / setup.human.frequency, v["active_end_cycles"] / setup.human.frequency,
                  color="0.93")
        a.grid(alpha=0.3)
    for tol in ASSIST_TOLERANCES_DEG:
        ax[2].axhline(tol, color="0.6", lw=0.6, ls=":")
    ax[1].set_ylabel("average pressure, kPa gauge\n(thick: set point; thin: (P_F+P_E)/2)")
    ax[1].set_ylim(170, 370)
    ax[2].set_ylabel("RMS knee error per cycle, deg\n(dotted: tolerances)")
    ax[2].set_xlabel("time, s (grey: the subject becomes active)")
    ax[1].legend(fontsize=8, loc="lower left")
    fig.suptitle("Gait assessment (assist-as-needed) against the fixed set point")
    fig.tight_layout()
    return save_figure(fig, out_dir, "assist", dpi=110)


def assist_markdown(report: dict) -> str:
    v = report["parameters"]
    ph = report["phases_cycles"]
    keys = [("run", "run", ""), ("passive_mean_pressure_kpa", "passive: mean P kPa", ".0f"),
            ("passive_rms_error_deg", "passive: RMS error deg", ".2f"),
            ("active_mean_pressure_kpa", "active: mean P kPa", ".0f"),
            ("active_rms_error_deg", "active: RMS error deg", ".2f"),
            ("whole_mean_pressure_kpa", "whole run: mean P kPa", ".0f"),
            ("whole_rms_error_deg", "whole run: RMS error deg", ".2f"),
            ("max_set_point_slope_kpa_s", "max set-point slope kPa/s", ".1f"),
            ("valve_reversals_per_s", "valve reversals /s", ".1f"),
            ("time_above_speed_limit_s", "s above the reference's peak speed", ".2f")]
    lines = [
        "# Gait assessment against the fixed set point",
        "",
        f"Engine: {report['engine']}; subject {v['subject']}; {v['cycles']:g} gait cycles at "
        f"{v['gait_frequency_hz']:g} Hz. The subject is passive for cycles 1-{ph['passive'][1]}, becomes active "
        f"over cycles {v['active_start_cycles']:g}-{v['active_end_cycles']:g} (carrying up to "
        f"{v['active_gain']:.0%} of their own leg's torque along the reference) and is active in cycles "
        f"{ph['active'][0] + 1}-{ph['active'][1]}. Fixed: P0 = {v['p0_kpa']:g} kPa throughout. Module: starts at "
        f"{v['p0_kpa']:g} kPa, bounds {v['p_min_kpa']:g}-{v['p_max_kpa']:g} kPa, gain "
        f"{v['aan_gain_kpa_per_deg']:g} kPa/deg, forgetting {v['aan_forgetting']:g} per cycle, rate limit "
        f"{v['aan_rate_kpa_s']:g} kPa/s; its tolerance at its default and one either side.",
        "",
    ] + _table(report["runs"], keys)
    unsafe = [f"{r['run']}: {w}" for r in report["runs"] for w in (r.get("safety_warnings") or [])]
    lines += ["", "Safety (D27): " + ("; ".join(unsafe) if unsafe else "no run goes beyond a safety bar (5 deg past "
                                       "the reference after a release, its peak speed there, 10 valve reversals a "
                                       "second).")]
    for f in report.get("figures", []):
        if f.endswith(".png"):
            lines += ["", f"![gait assessment]({os.path.basename(f)})"]
    return "\n".join(lines) + "\n"
