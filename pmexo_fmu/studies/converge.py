"""Step-size study: the co-simulation against the monolithic engine.

The reference is the monolithic engine integrated tightly (``solve_ivp`` DOP853,
rtol 1e-10): the closed loop with no coupling error and negligible integration
error. The co-simulation is then run while one component group's step size
varies (the other plant group at the finest step), and with both plant groups
together; the controller always runs at its own period (100 Hz), which is part
of the model, not a numerical choice. For each run the knee angle's RMS and
maximum difference from the reference, the difference in RMS tracking error and
the pressure difference are measured; the observed order of convergence is the
slope of log(error) against log(step); the largest step of each group whose
knee-angle RMS difference stays under the tolerance is reported, and that
combination is run once more to confirm it.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import NullFormatter

from pmexo_fmu.system.controller_fmus import reference_setup
from pmexo_fmu.engines.cosim import StepSizes, run_cosim
from pmexo_fmu.errors import PmexoError
from pmexo_fmu.build.fmu_set import ensure_fmus
from pmexo_fmu.engines.monolithic import run_monolithic
from pmexo_fmu.runs.folders import StopRequest, StudyFolder
from pmexo_fmu.system.scenarios import build


@dataclass
class Point:
    sweep: str
    pneumatics_ms: float
    mechanics_ms: float
    rms_diff_deg: float
    max_diff_deg: float
    tracking_rms_deg: float
    tracking_rel_diff: float
    rms_pressure_diff_kpa: float
    wall_time_s: float


def _compare(ref, res, sweep, st: StepSizes, window=None) -> Point:
    t = ref["time"]
    m = np.ones_like(t, dtype=bool) if window is None else (t >= window[0] - 1e-12) & (t <= window[1] + 1e-12)
    d = np.degrees(res["knee.theta"] - ref["knee.theta"])[m]
    e_ref = np.degrees(ref["knee.theta"] - ref["reference.theta_ref"])[m]
    e = np.degrees(res["knee.theta"] - res["reference.theta_ref"])[m]
    p_ref = (0.5 * (ref["muscle_pressure.P_F"] + ref["muscle_pressure.P_E"]))[m]
    p = (0.5 * (res["muscle_pressure.P_F"] + res["muscle_pressure.P_E"]))[m]
    rms_ref, rms = float(np.sqrt(np.mean(e_ref ** 2))), float(np.sqrt(np.mean(e ** 2)))
    return Point(sweep, st.pneumatics * 1e3, st.mechanics * 1e3, float(np.sqrt(np.mean(d ** 2))),
                 float(np.max(np.abs(d))), rms, (rms - rms_ref) / rms_ref, float(np.sqrt(np.mean((p - p_ref) ** 2)) / 1e3),
                 res.wall_time)


def observed_orders(points: list[Point], key: str) -> tuple[list[float], str | None]:
    """log(e2/e1)/log(h2/h1) between consecutive steps of a sweep, and ``None``; or no order and
    why, where the difference does not decrease monotonically as the step shrinks (an order is the
    slope of a convergence, and there is none to measure)."""
    pts = sorted(points, key=lambda p: getattr(p, key))
    worse = [(getattr(a, key), getattr(b, key)) for a, b in zip(pts, pts[1:]) if not a.rms_diff_deg < b.rms_diff_deg]
    if worse:
        fine, coarse = worse[0]
        return [], (f"the difference does not shrink with the step ({fine:g} ms is no closer than {coarse:g} ms): "
                    "no order of convergence to measure")
    out = []
    for a, b in zip(pts, pts[1:]):
        ha, hb = getattr(a, key), getattr(b, key)
        if a.rms_diff_deg > 0 and b.rms_diff_deg > 0 and hb != ha:
            out.append(math.log(b.rms_diff_deg / a.rms_diff_deg) / math.log(hb / ha))
    return out, None


def largest_step_within(points: list[Point], key: str, tolerance: float) -> float | None:
    """The largest step of a sweep whose difference is within ``tolerance`` and every finer step's
    too (a step that passes while a finer one fails is luck of the sampling phase, not accuracy)."""
    best = None
    for p in sorted(points, key=lambda p: getattr(p, key)):
        if p.rms_diff_deg > tolerance:
            break
        best = getattr(p, key)
    return best


def step_cost(p: Point) -> float:
    """Steps a simulated second of the two plant groups, 1/ms: what a setting costs (deterministic,
    where a wall time is not)."""
    return 1.0 / p.pneumatics_ms + 1.0 / p.mechanics_ms


def recommend(points: list[Point], tolerance: float, default: tuple[float, float]) -> Point | None:
    """The cheapest setting measured within ``tolerance`` (:func:`step_cost`, then the smaller
    difference), never one both dearer and less accurate than the ``default`` (pneumatics ms,
    mechanics ms); None if no setting is within the tolerance."""
    within = [p for p in points if p.rms_diff_deg <= tolerance]
    d = [p for p in points if (p.pneumatics_ms, p.mechanics_ms) == default]
    if d:
        ref = min(d, key=lambda p: p.rms_diff_deg)
        within = [p for p in within if not (step_cost(p) >= step_cost(ref) and p.rms_diff_deg > ref.rms_diff_deg)]
    return min(within, key=lambda p: (step_cost(p), p.rms_diff_deg)) if within else None


def within_text(best_ms: float | None, tolerance: float) -> str:
    """What a sweep says of its largest step within the tolerance (or that none is)."""
    if best_ms is None:
        return f"no step within {tolerance:g} deg"
    return f"largest step within {tolerance:g} deg: {best_ms:g} ms"


def run_study(name: str, out_dir: str, overrides=None, stop_time: float = 10.0,
              steps=(0.25e-3, 0.5e-3, 1e-3, 2e-3, 5e-3), tolerance: float = 0.1,
              algorithm: str = "gauss-seidel", fmu_dir: str = "fmus", verbose: bool = False,
              window: tuple[float, float] | None = None, overwrite: bool = False) -> dict:
    """Run the study, write ``converge.json``, ``converge.csv`` and ``converge.png``; return the report.

    ``out_dir`` is a :class:`~pmexo_fmu.runs.folders.StudyFolder`: a folder holding a study of
    another configuration is replaced only with ``overwrite``."""
    say = print if verbose else (lambda *a, **k: None)
    setup = build(name, overrides, stop_time)
    if window is not None and not (0.0 <= window[0] < window[1] <= setup.stop_time + 1e-12):
        raise PmexoError(f"--window {window[0]:g}:{window[1]:g} s is not inside the run (0 to {setup.stop_time:g} s)")
    period = setup.controller.period
    steps = sorted(set(steps))
    for h in steps:
        n = period / h
        if h <= 0 or abs(n - round(n)) > 1e-9:
            raise PmexoError(f"step {h * 1e3:g} ms does not divide the controller period {period * 1e3:g} ms")
    ensure_fmus(fmu_dir)
    configuration = {"scenario": name, "set": dict(overrides or {}), "stop_time_s": stop_time, "steps_s": steps,
                     "tolerance_deg": tolerance, "algorithm": algorithm, "window_s": list(window) if window else None}
    with StudyFolder(out_dir, "pmexo converge", configuration, overwrite):
        return _measure(name, setup, out_dir, steps, tolerance, algorithm, fmu_dir, say, window)


def _measure(name, setup, out_dir, steps, tolerance, algorithm, fmu_dir, say, window) -> dict:
    stop_time = setup.stop_time
    say(f"reference: monolithic engine, solve_ivp DOP853 rtol 1e-10, {stop_time:g} s of {name}")
    stop = StopRequest.progress  # a stop signal heard at each controller sample of every run
    ref = run_monolithic(reference_setup(setup), integrator="solve_ivp", rtol=1e-10, progress=stop)  # the Python
    rk4 = run_monolithic(reference_setup(setup), progress=stop)  # law, also with controller=c
    rk4_diff = float(np.degrees(np.sqrt(np.mean((rk4["knee.theta"] - ref["knee.theta"]) ** 2))))
    say(f"  monolithic RK4 at 1 ms differs from it by {rk4_diff:.2e} deg RMS")
    fine = steps[0]
    points: list[Point] = []
    say(f"{'sweep':12s} {'pneu ms':>8s} {'mech ms':>8s} {'RMS diff deg':>13s} {'max diff deg':>13s} "
        f"{'track. err':>10s} {'P diff kPa':>10s} {'wall s':>7s}")

    def one(sweep, pn, me):
        st = StepSizes(pn, me)
        p = _compare(ref, run_cosim(setup, fmu_dir, st, algorithm, build=False, progress=stop), sweep, st, window)
        points.append(p)
        say(f"{sweep:12s} {p.pneumatics_ms:8.3g} {p.mechanics_ms:8.3g} {p.rms_diff_deg:13.3e} "
            f"{p.max_diff_deg:13.3e} {p.tracking_rel_diff:+10.2%} {p.rms_pressure_diff_kpa:10.3f} "
            f"{p.wall_time_s:7.2f}")
        return p

    for h in steps:
        one("pneumatics", h, fine)
    for h in steps:
        one("mechanics", fine, h)
    for h in steps:
        one("together", h, h)
    report = {"scenario": name, "parameters": setup.values, "stop_time_s": stop_time, "algorithm": algorithm,
              "tolerance_deg": tolerance, "reference": "monolithic solve_ivp DOP853 rtol 1e-10",
              "window_s": list(window) if window else [0.0, stop_time],
              "monolithic_rk4_1ms_rms_diff_deg": rk4_diff, "points": [asdict(p) for p in points], "sweeps": {}}
    best = {}
    for sweep, key in (("pneumatics", "pneumatics_ms"), ("mechanics", "mechanics_ms"), ("together", "pneumatics_ms")):
        pts = [p for p in points if p.sweep == sweep]
        orders, why = observed_orders(pts, key)
        best[sweep] = largest_step_within(pts, key, tolerance)
        report["sweeps"][sweep] = {"observed_orders": orders, "no_order_because": why,
                                   "largest_step_ms_within_tolerance": best[sweep]}
        say(f"{sweep}: " + (f"observed order {', '.join(f'{o:.2f}' for o in orders)}" if why is None else why)
            + f"; {within_text(best[sweep], tolerance)}")
    if best["pneumatics"] and best["mechanics"] and \
            not any((p.pneumatics_ms, p.mechanics_ms) == (best["pneumatics"], best["mechanics"]) for p in points):
        one("combined", best["pneumatics"] / 1e3, best["mechanics"] / 1e3)  # the two sweeps' largest together
    d = StepSizes()
    default = (d.pneumatics * 1e3, d.mechanics * 1e3)
    rec = recommend(points, tolerance, default)
    report["default_ms"] = {"pneumatics": default[0], "mechanics": default[1]}
    report["points"] = [asdict(p) for p in points]
    if rec is None:
        say(f"no setting measured is within {tolerance:g} deg RMS: nothing to recommend (try finer --steps)")
    else:
        report["recommended"] = {"pneumatics_ms": rec.pneumatics_ms, "mechanics_ms": rec.mechanics_ms,
                                 "rms_diff_deg": rec.rms_diff_deg, "within_tolerance": True,
                                 "wall_time_s": rec.wall_time_s, "is_default": (rec.pneumatics_ms, rec.mechanics_ms)
                                 == default}
        say(f"recommended: pneumatics {rec.pneumatics_ms:g} ms, mechanics {rec.mechanics_ms:g} ms: "
            f"{rec.rms_diff_deg:.3e} deg RMS, the cheapest setting measured within {tolerance:g} deg"
            + (" (the default)" if report["recommended"]["is_default"] else
               f": pmexo run {name} --pneumatics-step {rec.pneumatics_ms / 1e3:g} --mechanics-step "
               f"{rec.mechanics_ms / 1e3:g}"))
    with open(os.path.join(out_dir, "converge.json"), "w") as fh:
        json.dump(report, fh, indent=2)
    with open(os.path.join(out_dir, "converge.csv"), "w") as fh:
        fields = list(asdict(points[0]))
        fh.write(",".join(fields) + "\n")
        for p in report["points"]:
            fh.write(",".join(str(p[f]) for f in fields) + "\n")
    _plot(report, os.path.join(out_dir, "converge.png"))
    say(f"wrote {out_dir}/converge.json, converge.csv, converge.png")
    return report


def _plot(report: dict, path: str) -> None:
    fig = Figure(figsize=(8.5, 4.5), layout="constrained")
    ax = fig.subplots()
    steps = sorted({p["pneumatics_ms"] for p in report["points"]} | {p["mechanics_ms"] for p in report["points"]})
    for sweep, key, style in (("pneumatics", "pneumatics_ms", "o-"), ("mechanics", "mechanics_ms", "s-"),
                              ("together", "pneumatics_ms", "^-")):
        pts = sorted((p for p in report["points"] if p["sweep"] == sweep), key=lambda p: p[key])
        ax.loglog([p[key] for p in pts], [max(p["rms_diff_deg"], 1e-12) for p in pts], style, label=sweep)
    ax.axhline(report["tolerance_deg"], color="k", ls="--", lw=1, label=f"tolerance {report['tolerance_deg']:g} deg")
    ax.axhline(max(report["monolithic_rk4_1ms_rms_diff_deg"], 1e-12), color="gray", ls=":", lw=1,
               label="monolithic RK4 1 ms")
    ax.set_xlabel("communication step of the group (ms)")
    ax.set_ylabel("knee angle RMS difference from reference (deg)")
    ax.set_title(f"{report['scenario']}: co-simulation ({report['algorithm']}) vs monolithic", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    # one labelled tick per step studied, no minor labels (they overlap on a log axis)
    ax.set_xticks(steps, [f"{s:g}" for s in steps])
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)  # beside, hiding no point
    fig.savefig(path, dpi=120)
