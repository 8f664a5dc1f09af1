"""How fast must the bus be: the loop against transport delay and jitter (``pmexo study latency``, D28).

The sensing bus (sensors -> controller) and the actuation bus (controller -> valves) are delayed
one at a time over :data:`DELAYS_MS`, and the sensing bus is jittered at :data:`JITTER_DELAY_MS`
over :data:`JITTERS_MS`. At each point the study runs Fig 3's ``gait`` (tracking RMS error,
valve reversals) and subject S1 obstructing at each pressure under a 30 N m push (the window's
largest back-drive, the overshoot past the reference after the release, valve reversals). A run
that fails (the knee driven out of its bounds) is the loop lost, recorded with its error.

For each bus and bar (:data:`BARS`: 2 deg RMS, 5 deg past the reference after a release, 10 valve
reversals a second) the margin is the largest delay up to which every point stays within the
bar. Beside it, the estimate from the loop's time scales: the sigma1 loop is a first-order loop
of slope w = zeta1 f k1/phi1 (D27) for Fig 3's subject, whose phase margin a delay tau uses up at
w tau = pi/2.
"""

from __future__ import annotations

import math
import os
from typing import Sequence

from matplotlib.figure import Figure

from pmexo_fmu.build.fmu_set import ensure_fmus
from pmexo_fmu.engines.cosim import scenario_system
from pmexo_fmu.errors import PmexoError
from pmexo_fmu.runs.folders import StudyFolder
from pmexo_fmu.runs.results import save_figure
from pmexo_fmu.studies.further import ENGINES, PRESSURES_KPA, _written
from pmexo_fmu.studies.paper import READINGS
from pmexo_fmu.studies.sweep import Task, run_batch
from pmexo_fmu.system.scenarios import build, closest

DELAYS_MS = (0, 10, 20, 30, 40, 50, 60, 80, 100)
JITTER_DELAY_MS = 20
JITTERS_MS = (0, 5, 10, 20)
PUSH_NM = 30.0
BARS = {"rms_error_deg": 2.0, "release_overshoot_deg": 5.0, "valve_reversals_per_s": 10.0}
"""The bars a point must stay within: tracking, safety after a release, chatter (D27)."""


def _points(delays: Sequence[float], jitters: Sequence[float], jitter_delay: float,
            reading: str = "default") -> list[tuple[str, str, dict]]:
    """(reading, label, scenario parameters) of every point under one model reading (docs/reproduce.md)."""
    pre, over = ("" if reading == "default" else f"{reading}: "), READINGS[reading][0]
    return [(reading, pre + label, {**over, **o}) for label, o in _bus_points(delays, jitters, jitter_delay)]


def _bus_points(delays, jitters, jitter_delay) -> list[tuple[str, dict]]:
    points = [("none", {})]
    for bus in ("sensing", "actuation"):
        points += [(f"{bus} {d:g} ms", {f"{bus}_delay_ms": d}) for d in delays if d > 0]
    points += [(f"sensing {jitter_delay:g} ms, jitter {j:g} ms", {"sensing_delay_ms": jitter_delay, "jitter_ms": j})
               for j in jitters if j > 0]
    return points


def sigma1_slope(setup) -> float:
    """The slope of the sigma1 loop in the plant, 1/s: zeta1 f k1/phi1 with zeta1 = J_model/J_plant (D27)."""
    c = setup.controller
    return c.model.load.J / setup.plant.load.J * c.gain_factor * c.k1 / c.phi1


def estimates(readings: Sequence[str]) -> dict[str, float]:
    """reading -> the sigma1 loop's delay margin for Fig 3's subject, pi / (2 w), ms (module docstring)."""
    return {r: 1e3 * math.pi / (2.0 * sigma1_slope(build("gait", {"subject": "fig3", **READINGS[r][0]})))
            for r in readings}


def latency_study(out_dir: str, engine: str = "cosim", fmu_dir: str = "fmus", jobs: int | None = None,
                  delays: Sequence[float] = DELAYS_MS, jitters: Sequence[float] = JITTERS_MS,
                  jitter_delay: float = JITTER_DELAY_MS, readings: Sequence[str] = ("default",),
                  figure: bool = True, overwrite: bool = False, progress=None) -> dict:
    """The latency study (module docstring) under each of ``readings`` (the model readings of
    ``pmexo reproduce``: ``default``, ``table`` for TABLE I's gain, ``clip`` for each valve clipped
    on its own, ...); writes latency.json/.md/.png into ``out_dir``, a
    :class:`~pmexo_fmu.runs.folders.StudyFolder`."""
    if engine not in ENGINES:
        raise PmexoError(f"unknown engine {engine!r}; choose one of {ENGINES}")
    unknown = [r for r in readings if r not in READINGS]
    if unknown or not readings:
        near = closest(unknown[0], READINGS) if unknown else ""
        hint = f" ({near})" if near.startswith("did you mean") else ""
        raise PmexoError(f"unknown reading(s) {unknown or readings!r}{hint}; choose from {list(READINGS)}")
    points = [p for r in readings for p in _points(delays, jitters, jitter_delay, r)]
    for _, _, o in points:
        build("gait", o, 1.0)  # a bad delay is refused before anything runs
    configuration = {"engine": engine, "delays_ms": list(delays), "jitters_ms": list(jitters),
                     "jitter_delay_ms": jitter_delay, "push_nm": PUSH_NM, "readings": list(readings)}
    with StudyFolder(out_dir, "pmexo study latency", configuration, overwrite):
        if engine == "cosim":  # the buses' Delay FMUs built once, before the workers need them
            ensure_fmus(fmu_dir)
            scenario_system(build("gait", {"sensing_delay_ms": 1, "actuation_delay_ms": 1}, 1.0), fmu_dir)
        return _latency_into(out_dir, engine, fmu_dir, jobs, points, list(readings), figure, progress)


def _runs(points):
    runs = []
    for _, label, o in points:
        runs.append((label, "gait", {"subject": "fig3", **o}))
        runs += [(label, "compliance", {"subject": "S1", "human": "obstruct", "obstruct_torque_nm": PUSH_NM,
                                        "p0_kpa": p, **o}) for p in PRESSURES_KPA]
    return runs


def _latency_into(out_dir, engine, fmu_dir, jobs, points, readings, figure, progress) -> dict:
    runs = _runs(points)
    tasks = [Task(f"{i}:{label}:{s}", s, o, None, engine) for i, (label, s, o) in enumerate(runs)]
    outcomes = run_batch(tasks, jobs, None, fmu_dir, progress)
    rows = []
    for k, (reading, label, o) in enumerate(points):
        gait, *pushed = outcomes[4 * k: 4 * k + 4]
        row = {"point": label, "reading": reading, "failed": [],
               **{k: o.get(k, 0) for k in ("sensing_delay_ms", "actuation_delay_ms", "jitter_ms")}}
        for x in (gait, *pushed):
            if x.status != "ok":
                row["failed"].append(f"{x.scenario} {x.overrides.get('p0_kpa', '')}: {x.error}".replace("  ", " "))
        ok = gait.status == "ok" and all(x.status == "ok" for x in pushed)
        row["rms_error_deg"] = gait.metrics.get("rms_error_deg") if gait.status == "ok" else None
        for p, x in zip(PRESSURES_KPA, pushed):
            row[f"backdrive_{p}_deg"] = x.metrics.get("window_max_lag_deg") if x.status == "ok" else None
        row["release_overshoot_deg"] = max(x.metrics.get("release_overshoot_deg") or 0.0 for x in pushed) if ok \
            else None
        row["valve_reversals_per_s"] = max(x.metrics.get("valve_reversals_per_s", 0.0) for x in (gait, *pushed)) \
            if ok else None
        rows.append(row)
    setup = build("gait", {"subject": "fig3"})
    estimate = estimates(["default", *readings])
    report = {"engine": engine, "push_nm": PUSH_NM, "bars": BARS, "readings": readings, "points": rows,
              "margins_ms": {r: margins(rows, r) for r in readings}, "sigma1_slope_s": sigma1_slope(setup),
              "delay_estimate_ms": estimate["default"],
              "delay_estimate_by_reading_ms": {r: estimate[r] for r in readings},
              "controller_period_ms": 1e3 * setup.controller.period}
    report["figures"] = latency_figure(rows, out_dir, report["delay_estimate_ms"]) if figure else []
    return _written(report, out_dir, "latency", latency_markdown)


def _sweep(rows, bus, reading: str = "default"):
    """The points of one bus's delay sweep (no jitter) under one reading, by delay."""
    other = "actuation" if bus == "sensing" else "sensing"
    return sorted(((r[f"{bus}_delay_ms"], r) for r in rows if r["jitter_ms"] == 0 and r[f"{other}_delay_ms"] == 0
                   and r.get("reading", "default") == reading), key=lambda x: x[0])


def margins(rows, reading: str = "default") -> dict:
    """bus -> bar -> the largest delay up to which every point of the sweep under ``reading`` is
    within the bar (None: not even the first), ms."""
    out = {}
    for bus in ("sensing", "actuation"):
        out[bus] = {}
        for key, bar in BARS.items():
            best = None
            for d, r in _sweep(rows, bus, reading):
                if r[key] is None or r[key] > bar:
                    break
                best = d
            out[bus][key] = best
    return out


def _f(v, spec=".2f"):
    return "lost" if v is None else format(v, spec)


def latency_markdown(report: dict) -> str:
    bars = report["bars"]
    lines = ["# Latency: the loop against transport delay and jitter", "",
             f"Engine: {report['engine']}. Each point runs `gait` (Fig 3's subject, 30 s) and S1 obstructing with "
             f"{report['push_nm']:g} N m at 180, 270 and 360 kPa; a delay is on one bus at a time (sensing: the "
             "sensors to the controller; actuation: the controller to the valves), the jitter on the sensing bus. "
             "*lost*: a run failed (the knee left its bounds).", "",
             "| point | RMS error deg | back-drive 180 kPa deg | 270 kPa | 360 kPa | past the reference after a "
             "release deg | valve reversals /s |", "|---|---|---|---|---|---|---|"]
    for r in report["points"]:
        lines.append(f"| {r['point']} | {_f(r['rms_error_deg'], '.3f')} | " +
                     " | ".join(_f(r[f'backdrive_{p}_deg'], '.1f') for p in PRESSURES_KPA) +
                     f" | {_f(r['release_overshoot_deg'])} | {_f(r['valve_reversals_per_s'], '.1f')} |")
    names = {"rms_error_deg": f"tracking within {bars['rms_error_deg']:g} deg RMS",
             "release_overshoot_deg": f"within {bars['release_overshoot_deg']:g} deg past the reference after a "
                                      "release",
             "valve_reversals_per_s": f"at most {bars['valve_reversals_per_s']:g} valve reversals a second"}
    readings = report["readings"]
    lines += ["", "Largest delay up to which every point stays within the bar (ms; *lost*: not even without a delay):",
              "", "| bar | " + " | ".join(f"{r}: sensing bus | {r}: actuation bus" for r in readings) + " |",
              "|---|" + "---|---|" * len(readings)]
    for key, text in names.items():
        m = report["margins_ms"]
        lines.append(f"| {text} | " + " | ".join(f"{_f(m[r]['sensing'][key], 'g')} | {_f(m[r]['actuation'][key], 'g')}"
                                                 for r in readings) + " |")
    lines += ["", f"From the loop's time scales: the sigma1 loop's slope for Fig 3's subject (default reading) is "
              f"{report['sigma1_slope_s']:.1f} 1/s (D27), and a delay uses up a first-order loop's phase margin at "
              f"slope x delay = pi/2: {report['delay_estimate_ms']:.0f} ms, from sigma1 alone. The loop gives way "
              "before it: the pressure stage's own lag (its linearised time constants, D19) and the controller's "
              f"{report['controller_period_ms']:g} ms hold take their share of the phase."]
    others = {r: v for r, v in report.get("delay_estimate_by_reading_ms", {}).items() if r != "default"}
    if others:
        lines[-1] += " The same estimate under the other readings: " + ", ".join(
            f"{r} {v:.0f} ms" for r, v in others.items()) + "."
    lines.append("")
    lines += [f"![latency]({os.path.basename(f)})" for f in report.get("figures", []) if f.endswith(".png")]
    return "\n".join(lines) + "\n"


def latency_figure(rows, out_dir: str, estimate_ms: float | None = None) -> list[str]:
    fig = Figure(figsize=(15, 8.5))
    axes = fig.subplots(2, 3)
    colours = {"sensing": "C0", "actuation": "C3"}
    panels = ((axes[0, 0], "rms_error_deg", "tracking RMS error, deg (gait)"),
              (axes[0, 1], "release_overshoot_deg", "past the reference after a release, deg\n(worst pressure)"),
              (axes[0, 2], "valve_reversals_per_s", "valve reversals per second (worst run)"))
    readings = sorted({r.get("reading", "default") for r in rows}, key=lambda r: r != "default")
    for ax, key, title in panels:
        for reading, style in zip(readings, ("o-", "s--", "^:", "d-.")):
            for bus, c in colours.items():
                pts = [(d, r[key]) for d, r in _sweep(rows, bus, reading)]
                tag = "" if reading == "default" else f" ({reading})"
                ax.plot([d for d, v in pts if v is not None], [v for d, v in pts if v is not None], style, color=c,
                        label=f"delay on the {bus} bus{tag}")
                lost = [d for d, v in pts if v is None]
                if lost:
                    ax.plot(lost, [BARS[key]] * len(lost), "x", color=c, ms=10, label=f"{bus}{tag}: loop lost")
        ax.axhline(BARS[key], color="k", ls="--", lw=1, label=f"bar: {BARS[key]:g}")
        if estimate_ms is not None and key == "rms_error_deg":
            ax.axvline(estimate_ms, color="grey", ls=":", label=f"sigma1 loop's delay margin: {estimate_ms:.0f} ms")
        ax.set(title=title, xlabel="delay, ms")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    for ax, bus in ((axes[1, 0], "sensing"), (axes[1, 1], "actuation")):
        for p, c in zip(PRESSURES_KPA, ("C3", "C1", "C0")):
            pts = [(d, r[f"backdrive_{p}_deg"]) for d, r in _sweep(rows, bus)]
            ax.plot([d for d, v in pts if v is not None], [v for d, v in pts if v is not None], "o-", color=c,
                    label=f"{p} kPa")
        ax.set(title=f"largest back-drive under a {PUSH_NM:g} N m push, deg\n(delay on the {bus} bus, default reading)",
               xlabel="delay, ms")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    ax = axes[1, 2]
    jit = sorted((r["jitter_ms"], r["rms_error_deg"]) for r in rows if r["sensing_delay_ms"] == JITTER_DELAY_MS
                 and r["actuation_delay_ms"] == 0 and r.get("reading", "default") == "default")
    ax.plot([j for j, v in jit if v is not None], [v for j, v in jit if v is not None], "s-", color="C0")
    ax.set(title=f"tracking RMS error, deg, against jitter\n(sensing bus at {JITTER_DELAY_MS} ms, default reading)",
           xlabel="jitter (largest deviation of a sample's delay), ms")
    ax.grid(alpha=0.3)
    fig.suptitle("The loop against transport delay: where tracking, safety after a release and the valves give way")
    fig.tight_layout()
    return save_figure(fig, out_dir, "latency")
