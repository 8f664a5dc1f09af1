"""The paper's experiments (section IV) as co-simulations, with figures, a report and
the trends checked from the metrics.

- Fig 3: the 178 cm / 75 kg subject, 5 s gait cycle, set point 200 -> 320 -> 360 kPa.
- Fig 4: subjects S1-S5 at 360, 270, 180 kPa, relaxed and obstructing from the start of
  swing to maximum flexion.
- Fig 5: the Fig 3 subject at 360 kPa, gait frequency 0.2 to 0.7 Hz.
- Mechanism runs: the same experiments under the other readings the model offers
  (measured acceleration in sigma1, the dead-band valve, the mechanism without a leg),
  so that a trend that does not appear can be traced to its cause. No parameter is tuned.

Every verdict in the report is computed from the metrics by :func:`trends`.
"""

from __future__ import annotations

import json
import math
import os
import time
from typing import Sequence

import numpy as np

from pmexo_fmu.model.sources import SUBJECTS

from .sweep import Outcome, Task, json_safe, run_batch, trace_array, write_table

PRESSURES = (360, 270, 180)
FIG4_SUBJECTS = ("S1", "S2", "S3", "S4", "S5")
FREQUENCIES = (0.2, 0.3, 0.4, 0.5, 0.6, 0.7)
MECHANISMS = {
    "measured": ({"acceleration": "measured"}, "measured acceleration in sigma1"),
    "deadband": ({"valve": "deadband"}, "dead-band valve (eq 51 through 4.745-5.255 V)"),
    "noleg": ({"subject": "none"}, "the mechanism alone (no leg: plant = controller model)"),
}


def experiments(stop_time: float | None = None) -> list[Task]:
    """Every run of ``pmexo reproduce``, named ``fig3``, ``fig4-S1-360-relaxed``, ``fig5-0.2``,
    ``mech-measured-S1-360-relaxed``, ``mech5-measured-0.2`` ..."""
    tasks = [Task("fig3", "gait", {"subject": "fig3"}, stop_time, trace=True)]
    for p in PRESSURES:
        for s in FIG4_SUBJECTS:
            for h in ("relaxed", "obstruct"):
                tasks.append(Task(f"fig4-{s}-{p}-{h}", "compliance", {"subject": s, "p0_kpa": p, "human": h},
                                  stop_time, trace=True))
    for f in FREQUENCIES:
        tasks.append(Task(f"fig5-{f:g}", "bandwidth", {"gait_frequency_hz": f, "subject": "fig3", "p0_kpa": 360},
                          stop_time, trace=True))
    for key, (ov, _) in MECHANISMS.items():
        humans = ("relaxed", "obstruct")
        for p in PRESSURES:
            for h in humans:
                o = {"subject": "S1", "p0_kpa": p, "human": h}
                o.update(ov)
                tasks.append(Task(f"mech-{key}-{o['subject']}-{p}-{h}", "compliance", o, stop_time))
    for f in FREQUENCIES:
        tasks.append(Task(f"mech5-measured-{f:g}", "bandwidth",
                          {"gait_frequency_hz": f, "subject": "fig3", "p0_kpa": 360, "acceleration": "measured"},
                          stop_time))
    return tasks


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


def accuracy_by_pressure(outcomes, prefix="fig4", subjects=FIG4_SUBJECTS, human="relaxed"):
    """Mean RMS knee error over subjects at 180, 270, 360 kPa (None where runs are missing)."""
    return {p: _mean([_m(outcomes, f"{prefix}-{s}-{p}-{human}", "rms_error_deg") for s in subjects])
            for p in (180, 270, 360)}


def extra_deviation(outcomes, prefix="fig4", subjects=FIG4_SUBJECTS):
    """Mean over subjects of the obstructed run's RMS error in the window minus the relaxed one's."""
    out = {}
    for p in (180, 270, 360):
        d = []
        for s in subjects:
            a = _m(outcomes, f"{prefix}-{s}-{p}-obstruct", "window_rms_error_deg")
            b = _m(outcomes, f"{prefix}-{s}-{p}-relaxed", "window_rms_error_deg")
            d.append(None if a is None or b is None else a - b)
        out[p] = _mean(d)
    return out


def frequency_table(outcomes, prefix="fig5"):
    return {f: (_m(outcomes, f"{prefix}-{f:g}", "rms_error_deg"), _m(outcomes, f"{prefix}-{f:g}", "phase_lag_pct"))
            for f in FREQUENCIES}


def trends(outcomes_list: Sequence[Outcome]) -> list[dict]:
    """The paper's four trends, each with a verdict computed from the metrics, the numbers
    behind it, and, where it does not appear, what the mechanism runs show."""
    o = {x.name: x for x in outcomes_list}
    out = []

    # 1. accuracy falls with average pressure (Fig 3, 4)
    acc = accuracy_by_pressure(o)
    ok = None if None in acc.values() else _decreasing([acc[180], acc[270], acc[360]])
    mech = {k: accuracy_by_pressure(o, f"mech-{k}", (_mech_subject(k),)) for k in MECHANISMS}
    out.append(_trend(
        "accuracy falls as the average pressure falls",
        ok, {"mean_rms_error_deg_by_kpa": acc, "mechanism_runs_rms_error_deg_by_kpa": mech},
        "RMS knee error (relaxed, mean of S1-S5): " + _fmt_p(acc),
        _mechanism_text(mech, "RMS error")))

    # 2. deviation under obstruction grows as pressure falls (Fig 4)
    dev = extra_deviation(o)
    ok = None if None in dev.values() else (_decreasing([dev[180], dev[270], dev[360]]) and dev[360] > 0)
    mech = {k: extra_deviation(o, f"mech-{k}", (_mech_subject(k),)) for k in MECHANISMS}
    out.append(_trend(
        "the deviation under obstruction grows as the average pressure falls",
        ok, {"mean_extra_window_rms_deg_by_kpa": dev, "mechanism_runs_extra_window_rms_deg_by_kpa": mech},
        "extra RMS error in the obstruction window (obstruct - relaxed, mean of S1-S5): " + _fmt_p(dev),
        _mechanism_text(mech, "extra deviation")))

    # 3. RMS error and phase lag grow with frequency (Fig 5)
    ft = frequency_table(o)
    vals = [v for v in ft.values()]
    if any(r is None or lag is None for r, lag in vals):
        ok, rho_e, rho_l = None, None, None
    else:
        fs = list(ft)
        rho_e = _spearman(fs, [r for r, _ in vals])
        rho_l = _spearman(fs, [lag for _, lag in vals])
        ok = rho_e >= 0.9 and rho_l >= 0.9
    ftm = frequency_table(o, "mech5-measured")
    out.append(_trend(
        "the RMS error and the phase lag grow with the gait frequency",
        ok, {"rms_error_deg_and_lag_pct_by_hz": ft, "spearman_error": rho_e, "spearman_lag": rho_l,
             "measured_acceleration_runs": ftm},
        "RMS error (deg) / lag (% of cycle) by frequency: " + ", ".join(
            f"{f:g} Hz {r:.2f}/{lag:.1f}" for f, (r, lag) in ft.items() if r is not None and lag is not None),
        None if ok else _freq_mechanism(ftm)))

    # 4. pressure steps: long rise, no overshoot (Fig 3)
    f3 = o.get("fig3")
    segs = f3.metrics.get("segments", []) if f3 is not None and f3.status == "ok" else []
    steps = [s for s in segs if isinstance(s.get("rise_time_s"), float) and math.isfinite(s["rise_time_s"])]
    if steps:
        ok = all(s["overshoot_kpa"] <= 3.0 and s["rise_time_s"] >= 0.5 for s in steps)
        text = "; ".join(f"to {s['p0_kpa']:g} kPa: rise (10-90 %) {s['rise_time_s']:.2f} s, overshoot "
                         f"{s['overshoot_kpa']:.2f} kPa" for s in steps)
    else:
        ok, text = None, "no pressure step in the runs"
    out.append(_trend("the pressure steps are reached with a long rise and no overshoot", ok,
                      {"steps": steps}, text,
                      None if ok is not False else "the robust gain k2 = 50 kPa/s sets the slope of the rise"))
    return out


def _mech_subject(key: str) -> str:
    return MECHANISMS[key][0].get("subject", "S1")


def _fmt_p(d):
    return ", ".join(f"{p} kPa {v:.2f}" if v is not None else f"{p} kPa n/a" for p, v in sorted(d.items()))


def _trend(claim, ok, numbers, text, mechanism):
    verdict = "reproduced" if ok else ("not reproduced" if ok is False else "not enough runs")
    return {"claim": claim, "verdict": verdict, "reproduced": ok, "summary": text, "numbers": numbers,
            "mechanism": mechanism if ok is False else None}


def _mechanism_text(mech, what):
    parts = []
    for k, d in mech.items():
        if None in d.values():
            continue
        shows = _decreasing([d[180], d[270], d[360]])
        parts.append(f"with {MECHANISMS[k][1]} ({_mech_subject(k)}): {_fmt_p(d)}, trend "
                     f"{'appears' if shows else 'absent'}")
    if not parts:
        return None
    return (f"{what} under the other readings: " + "; ".join(parts) + ". With the leg in the plant and TABLE I's "
            "model in the controller, the loop behaves as a spring of stiffness J*lam^2 against what it does not "
            "model, whatever the pressure (D18); the pressure matters only where it limits the torque "
            "the muscles can give.")


def _freq_mechanism(ftm):
    if any(r is None or lag is None for r, lag in ftm.values()):
        return None
    fs = list(ftm)
    rho_e = _spearman(fs, [r for r, _ in ftm.values()])
    rho_l = _spearman(fs, [lag for _, lag in ftm.values()])
    return ("with measured acceleration in sigma1 (RMS error / lag): " + ", ".join(
        f"{f:g} Hz {r:.2f} deg/{lag:.1f} %" for f, (r, lag) in ftm.items())
        + f"; the error {'grows' if rho_e >= 0.9 else 'does not grow'} with frequency (rank correlation "
        f"{rho_e:.2f}), the lag {'grows' if rho_l >= 0.9 else 'does not grow'} ({rho_l:.2f}). With the model "
        "acceleration, the error is dominated at every frequency by the unmodelled leg (see the first trend).")


# -- figures ----------------------------------------------------------------------------------

def _save(fig, out_dir, stem):
    paths = []
    for ext in ("png", "svg"):
        p = os.path.join(out_dir, f"{stem}.{ext}")
        fig.savefig(p, dpi=130)
        paths.append(p)
    return paths


def _last_cycle(o: Outcome, f: float):
    t = trace_array(o, "time")
    period = 1.0 / f
    start = t[-1] - period
    m = t >= start - 1e-9
    pct = 100.0 * ((t[m] - start) / period)
    return pct, np.degrees(trace_array(o, "knee.theta")[m]), np.degrees(trace_array(o, "reference.theta_ref")[m])


def figures(outcomes: Sequence[Outcome], out_dir: str) -> dict[str, list[str]]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    o = {x.name: x for x in outcomes if x.status == "ok" and x.trace}
    made = {}
    if "fig3" in o:
        x = o["fig3"]
        t = trace_array(x, "time")
        fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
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
        fig.tight_layout()
        made["fig3"] = _save(fig, out_dir, "fig3")
        plt.close(fig)
    if any(k.startswith("fig4-") for k in o):
        fig, axes = plt.subplots(3, 2, figsize=(10, 9), sharex=True, sharey=True)
        for r, p in enumerate(PRESSURES):
            for c, h in enumerate(("relaxed", "obstruct")):
                ax = axes[r, c]
                ref_drawn = False
                for i, s in enumerate(FIG4_SUBJECTS):
                    x = o.get(f"fig4-{s}-{p}-{h}")
                    if x is None:
                        continue
                    pct, th, ref = _last_cycle(x, 0.2)
                    if not ref_drawn:
                        ax.plot(pct, ref, "k--", lw=1, label="reference")
                        ref_drawn = True
                    ax.plot(pct, th, color=f"C{i}", lw=1.1, label=s)
                if h == "obstruct":
                    ax.axvspan(60, 72, color="gold", alpha=0.35, lw=0)
                ax.set_title(f"({'ACE'[r] if c == 0 else 'BDF'[r]}) {p} kPa, {h}", fontsize=9)
                ax.grid(alpha=0.3)
                if c == 0:
                    ax.set_ylabel("knee angle (deg)")
                if r == 2:
                    ax.set_xlabel("gait cycle (%)")
        axes[0, 0].legend(fontsize=7, loc="upper left")
        fig.suptitle("Fig 4: subjects S1-S5, relaxed and obstructing (window shaded)", fontsize=10)
        fig.tight_layout()
        made["fig4"] = _save(fig, out_dir, "fig4")
        plt.close(fig)
    if any(k.startswith("fig5-") for k in o):
        fig, axes = plt.subplots(2, 3, figsize=(11, 6), sharex=True, sharey=True)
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
        fig.tight_layout()
        made["fig5"] = _save(fig, out_dir, "fig5")
        plt.close(fig)
    return made


# -- the whole thing ------------------------------------------------------------------------------

def reproduce(out_dir: str, jobs: int | None = None, scheduler: str | None = None, fmu_dir: str = "fmus",
              only: Sequence[str] | None = None, stop_time: float | None = None, progress=None) -> dict:
    """Run the experiments (or those whose names start with one of ``only``); write the
    table, figures, ``reproduce.json`` and ``report.md`` into ``out_dir``; return the report."""
    tasks = experiments(stop_time)
    if only:
        tasks = [t for t in tasks if any(t.name.startswith(o) for o in only)]
    t0 = time.perf_counter()
    outcomes = run_batch(tasks, jobs, scheduler, fmu_dir, progress)
    wall = time.perf_counter() - t0
    os.makedirs(out_dir, exist_ok=True)
    write_table(outcomes, out_dir, "runs")
    figs = figures(outcomes, out_dir)
    tr = trends(outcomes)
    failed = [{"name": x.name, "error": x.error} for x in outcomes if x.status != "ok"]
    report = {"runs": len(outcomes), "failed": failed, "wall_time_s": wall, "jobs": jobs or os.cpu_count(),
              "scheduler": scheduler, "trends": tr, "figures": {k: [os.path.basename(p) for p in v]
                                                                  for k, v in figs.items()},
              "metrics": {x.name: {"parameters": x.overrides, "status": x.status, **{
                  k: v for k, v in x.metrics.items() if not isinstance(v, list)}} for x in outcomes}}
    with open(os.path.join(out_dir, "reproduce.json"), "w") as fh:
        json.dump(json_safe(report), fh, indent=2, allow_nan=False)
    with open(os.path.join(out_dir, "report.md"), "w") as fh:
        fh.write(report_markdown(report, outcomes))
    return report


def report_markdown(report: dict, outcomes: Sequence[Outcome]) -> str:
    o = {x.name: x for x in outcomes}
    lines = ["# The paper's experiments, reproduced by co-simulation", "",
             f"{report['runs']} runs of the pmexo FMUs (Gauss-Seidel, 1 ms plant, 100 Hz controller) in "
             f"{report['wall_time_s']:.0f} s with {report['jobs']} worker(s). "
             "Every verdict below is computed from the metrics (`orchestration/reproduce.py: trends`); no parameter "
             "was tuned to make a trend appear.", ""]
    if report["failed"]:
        lines += ["**Failed runs:** " + "; ".join(f"`{f['name']}`: {f['error']}" for f in report["failed"]), ""]
    lines += ["## Trends", "", "| the paper reports | this model | numbers |", "|---|---|---|"]
    for t in report["trends"]:
        lines.append(f"| {t['claim']} | **{t['verdict']}** | {t['summary']} |")
    lines.append("")
    for t in report["trends"]:
        if t["mechanism"]:
            lines += [f"- *{t['claim']}*: {t['mechanism']}"]
    lines.append("")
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
                lines.append(f"| {s['start_s']:g}-{s['end_s']:g} s | {s['p0_kpa']:g} kPa | {s['rms_error_deg']:.2f} | "
                             f"{s['max_error_deg']:.2f} | {s.get('rise_time_s', float('nan')):.2f} | "
                             f"{s.get('overshoot_kpa', float('nan')):.2f} |")
            lines.append("")
        if key == "fig4":
            lines += ["| subject | kPa | RMS relaxed (deg) | RMS obstructing (deg) | window RMS relaxed | "
                      "window RMS obstructing | window mean error obstructing |", "|---|---|---|---|---|---|---|"]
            for p in PRESSURES:
                for s in FIG4_SUBJECTS:
                    a, b = o.get(f"fig4-{s}-{p}-relaxed"), o.get(f"fig4-{s}-{p}-obstruct")
                    if a is None or b is None or a.status != "ok" or b.status != "ok":
                        continue
                    lines.append(f"| {s} | {p} | {a.metrics['rms_error_deg']:.2f} | {b.metrics['rms_error_deg']:.2f} | "
                                 f"{a.metrics['window_rms_error_deg']:.2f} | {b.metrics['window_rms_error_deg']:.2f} | "
                                 f"{b.metrics['window_mean_error_deg']:+.2f} |")
            lines.append("")
        if key == "fig5":
            lines += ["| frequency | RMS error (deg) | max error (deg) | phase lag (% of cycle) | lag (ms) |",
                      "|---|---|---|---|---|"]
            for f in FREQUENCIES:
                x = o.get(f"fig5-{f:g}")
                if x is not None and x.status == "ok":
                    m = x.metrics
                    lines.append(f"| {f:g} Hz | {m['rms_error_deg']:.2f} | {m['max_error_deg']:.2f} | "
                                 f"{m['phase_lag_pct']:.2f} | {1e3 * m['phase_lag_s']:.0f} |")
            lines.append("")
    mech = [x for x in outcomes if x.name.startswith("mech") and x.status == "ok"]
    if mech:
        lines += ["## Mechanism runs", "",
                  "The same experiments under the other readings the model offers (scenario parameters; "
                  "rerun any with `pmexo run compliance --set ...`).", "",
                  "| run | parameters | RMS error (deg) | window RMS (deg) | lag (%) |", "|---|---|---|---|---|"]
        for x in mech:
            params = ", ".join(f"{k}={v}" for k, v in x.overrides.items())
            lines.append(f"| `{x.name}` | {params} | {x.metrics['rms_error_deg']:.2f} | "
                         f"{x.metrics['window_rms_error_deg']:.2f} | {x.metrics['phase_lag_pct']:.1f} |")
        lines.append("")
    lines += ["## Subjects", "", "Leg segments from Winter's tables (D17); the controller keeps "
              "TABLE I's J = 0.2 kg m^2 and G = 20 N m.", "", "| subject | sex | height (m) | mass (kg) |",
              "|---|---|---|---|"]
    for name, s in SUBJECTS.items():
        lines.append(f"| {name} | {s.sex} | {s.height:g} | {s.mass:g} |")
    lines += ["", "Files: `runs.csv`, `runs.json` (every run's metrics), `reproduce.json`, figures as PNG and SVG.", ""]
    return "\n".join(lines)
