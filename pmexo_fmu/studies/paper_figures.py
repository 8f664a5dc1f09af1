"""The figures of ``pmexo reproduce`` (Fig 3, Fig 4, the compliance map, Fig 5), from the runs'
outcomes (:mod:`pmexo_fmu.studies.paper`).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from matplotlib.figure import Figure

from pmexo_fmu.studies.paper import (
    FIG4_SUBJECTS,
    FIG4_TORQUE,
    FIG4_TORQUES,
    FREQUENCIES,
    HUMAN,
    MAP_TORQUES,
    PRESSURES,
    SATURATION_READINGS,
    obstruct_name,
    overshoot_beyond_relaxed,
    prefix,
)
from pmexo_fmu.runs.metrics import SAFE_OVERSHOOT_DEG
from pmexo_fmu.runs.results import save_figure
from pmexo_fmu.studies.sweep import Outcome, trace_array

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
                ax.axvspan(100 * HUMAN.start, 100 * HUMAN.end, color="gold", alpha=0.35, lw=0)
            else:
                ax.axvspan(100 * HUMAN.start, 100 * HUMAN.end, fill=False, hatch="//", edgecolor="0.6", lw=0.6)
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
