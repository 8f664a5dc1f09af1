"""The measured numbers the README and the docs state, from real runs: ``docs/figures.json``.

The README and the docs state numbers that runs measure (the RMS error of ``pmexo run gait``, the
trends of ``pmexo reproduce``, the two studies, the step-size studies). Each is written after a
marker that names it, ``<!-- fig:KEY -->0.9``, and this command writes every KEY's value from the
result folders of those commands; ``tests/test_doc_figures.py`` fails when a marked number and
the file differ beyond the number's own rounding, when a marker names a key the file does not
hold, when a key of the file is stated nowhere, or when a page states a measured number (a
decimal with a unit) that no marker names (``<!-- given -->`` marks a setting or a constant derived
from the parameters). The studies' reports in docs/beyond.md are written whole, between
``<!-- study:NAME -->`` and ``<!-- /study -->``, and the figures of docs/img copied from the folders
that drew them (:data:`IMAGES`).

    pmexo reproduce --jobs 2
    pmexo study integral --jobs 2
    pmexo study assist --jobs 2
    pmexo study latency --jobs 2 --readings default,table
    S=--steps=0.00025,0.0005,0.001,0.002
    pmexo converge gait $S
    pmexo converge gait $S --set k_switch=continuous --out results/converge-gait-continuous
    pmexo converge gait $S --set acceleration=model --out results/converge-gait-model-acc
    pmexo crosscheck gait
    G=--grid=p0_kpa=180,270,360
    pmexo sweep compliance $G --set subject=none --jobs 2 --out results/mechanism
    pmexo sweep compliance $G --set subject=none --set k_switch=continuous --jobs 2 --out results/mechanism-continuous
    pmexo sweep compliance $G --set subject=none --set acceleration=model --jobs 2 --out results/mechanism-model-acc
    pmexo sweep compliance $G --set subject=none --set robust_gain=table --jobs 2 --out results/mechanism-table
    pmexo sweep bandwidth --grid gait_frequency_hz=0.2,0.7 --set subject=none --set p0_kpa=360 --out results/mechanism-bandwidth
    python -c "from pmexo_fmu.studies.further import assist_study; \
        assist_study('results/study-assist-table', overrides={'robust_gain': 'table'})"
    python benchmarks/bench_startup.py --json results/bench-startup.json
    python benchmarks/bench_stop.py --json results/bench-stop.json
    python benchmarks/bench_cosim.py --json results/bench-cosim.json
    python benchmarks/bench_fmu_calls.py --json results/bench-fmu-calls.json
    python -m pmexo_fmu.docgen.figures      # reads those folders and files under results/

Nothing here is typed by hand: a key is a formula over the folders' JSON files.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import sys
from statistics import mean
from typing import Any

from pmexo_fmu import __version__
from pmexo_fmu.errors import PmexoError
from pmexo_fmu.studies.further import assist_markdown, integral_markdown
from pmexo_fmu.studies.latency import latency_markdown

FIGURES = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "docs",
                       "figures.json")
STUDY_BLOCK = re.compile(r"(<!-- study:(\w+) -->\n)(.*?)(<!-- /study -->)", re.S)
"""A study's report in a doc (docs/beyond.md): written from the study's folder by this command, and
kept in docs/figures.json as ``_study_NAME`` so that a test sees a hand edit."""
MARKER = re.compile(r"<!-- fig:(\w+) -->([−-]?\d+(?:\.\d+)?(?:e[−-]?\d+)?)")
"""A marked number in a doc: the key, then the number as printed."""
SUBJECTS = ("S1", "S2", "S3", "S4", "S5")
PRESSURES = (180, 270, 360)


def _load(folder: str, name: str) -> Any:
    path = os.path.join(folder, name)
    try:
        with open(path) as fh:
            return json.load(fh)
    except (OSError, ValueError) as exc:
        raise PmexoError(f"cannot read {path}: {exc} (run the command that writes it first)") from None


CONVERGE = (("converge", "converge-gait"), ("converge_continuous", "converge-gait-continuous"),
            ("converge_model_acc", "converge-gait-model-acc"))
"""(key prefix, folder under results/) of the step-size studies the docs cite."""


def converge_figures(prefix: str, folder: str) -> dict[str, float]:
    """A step-size study's numbers: the knee angle's RMS difference from the reference with both plant
    groups at each step (``PREFIX_together_H_deg``, H in ms with ``_`` for ``.``), the monolithic RK4's
    own difference, and the observed orders of the together sweep where it has them."""
    report = _load(folder, "converge.json")
    out: dict[str, float] = {}
    together = sorted((p for p in report["points"] if p["sweep"] == "together"), key=lambda p: p["pneumatics_ms"])
    for p in together:
        out[f"{prefix}_together_{p['pneumatics_ms']:g}".replace(".", "_") + "_deg"] = p["rms_diff_deg"]
    out[f"{prefix}_rk4_deg"] = report["monolithic_rk4_1ms_rms_diff_deg"]
    for i, order in enumerate(report["sweeps"]["together"]["observed_orders"]):
        out[f"{prefix}_order_{i}"] = order
    return out


CROSSCHECK = "crosscheck-gait"
"""The folder under results/ of ``pmexo crosscheck gait``, which the docs cite."""


def crosscheck_figures(folder: str) -> dict[str, float]:
    """libcosim against this master and both against the monolithic engine, on ``gait``."""
    k = _load(folder, "crosscheck.json")["knee_angle"]
    return {"crosscheck_jacobi_libcosim_max_rad": k["jacobi_vs_libcosim_max_rad"],
            "crosscheck_libcosim_monolithic_rms_deg": k["libcosim_vs_monolithic"]["rms_deg"],
            "crosscheck_gauss_seidel_monolithic_rms_deg": k["gauss_seidel_vs_monolithic"]["rms_deg"]}


BENCHMARKS = ("bench-startup.json", "bench-stop.json", "bench-cosim.json", "bench-fmu-calls.json")
"""The benchmarks' files under results/ that docs/cli.md cites."""


def reading_figures(m) -> dict[str, float]:
    """docs/model.md's other readings: TABLE I's gain as printed, the model acceleration, realistic
    sensing, the dead-band valve and each valve clipped on its own; ``m(run, metric)`` reads a run
    of ``pmexo reproduce``."""
    out: dict[str, float] = {}
    for reading in ("table", "model", "realistic"):
        out[f"{reading}_gait_rms_deg"] = m(f"{reading}:fig3", "rms_error_deg")
    for reading in ("table", "deadband"):
        for p in PRESSURES:
            out[f"{reading}_relaxed_rms_{p}_deg"] = mean(m(f"{reading}:fig4-{s}-{p}-relaxed", "rms_error_deg")
                                                         for s in SUBJECTS)
    model_segments = [s["rms_error_deg"] for s in m("model:fig3", "segments")]
    out["model_fig3_rms_min_deg"], out["model_fig3_rms_max_deg"] = min(model_segments), max(model_segments)
    out["clip_relaxed_p0_off_180_kpa"] = max(m(f"clip:fig4-{s}-180-relaxed", "max_pressure_error_kpa")
                                             for s in SUBJECTS)
    return out


def _numeric_keys(d):
    """A JSON object whose keys were numbers (kPa, N m) with its keys numbers again, at every level."""
    if not isinstance(d, dict):
        return d
    return {float(k): _numeric_keys(v) for k, v in d.items()}


def _tail_from(holds: list, judged: list, what: str) -> float:
    """The least torque from which ``holds`` covers every judged torque up to the largest: the docs
    say "from X to 50 N m", which a gap or a failure at the top would make untrue."""
    if not holds or holds != judged[judged.index(holds[0]):]:
        raise PmexoError(f"the {what} holds at {holds} N m of {judged}: not a range up to the largest "
                         "torque, so the docs' \"from ... to\" sentence no longer describes it; rewrite it")
    return holds[0]


def map_figures(report: dict, m) -> dict[str, float]:
    """The default reading's compliance map as docs/model.md and docs/reproduce.md describe it: where
    the paper's ordering holds, the extra deviation and the pressure at a push the held pressure
    resists (10 N m), the window at the sweep's largest push, and the torque authority."""
    trend = report["trends_by_reading"]["default"][1]["numbers"]
    cmap = {k: _numeric_keys(trend["compliance_map"][k]) for k in ("mean", "window_rms")}
    out = {"ordering_from_nm": _tail_from(trend["ordering_holds_at_nm"], trend["judged_at_nm"],
                                          "window RMS ordering 180 > 270 > 360 kPa"),
           "extra_ordering_from_nm": _tail_from(trend["extra_ordering_holds_at_nm"], trend["judged_at_nm"],
                                                "ordering of the extra over the relaxed run")}
    for p in (270, 360):
        out[f"extra_10nm_{p}_deg"] = cmap["mean"][p][10.0]
    out["p0_deviation_10nm_kpa"] = max(m(f"map-{s}-{p}-10", "window_max_pressure_deviation_kpa")
                                       for s in SUBJECTS for p in (270, 360))
    top = max(trend["judged_at_nm"])
    for p in PRESSURES:
        out[f"map_{top:g}nm_window_rms_{p}_deg"] = cmap["window_rms"][p][top]
        out[f"authority_window_{p}_nm"] = report["torque_authority_nm"][str(p)]["mean"]
    return out


MECHANISM = (("mechanism", "mechanism"), ("mechanism_continuous", "mechanism-continuous"),
             ("mechanism_model_acc", "mechanism-model-acc"), ("mechanism_table", "mechanism-table"))
"""(key prefix, folder under results/) of the compliance sweeps on the mechanism alone
(``--grid p0_kpa=180,270,360 --set subject=none``, then with the continuous K switch, the model
acceleration and TABLE I's gain) that docs/model.md cites; ``mechanism-bandwidth`` is the bandwidth sweep at 0.2 and 0.7 Hz."""


def _sweep(folder: str) -> dict[str, dict]:
    runs = {}
    for r in _load(folder, "sweep.json"):
        if r["status"] != "ok":
            raise PmexoError(f"{folder}: run {r['name']!r} failed")
        runs[r["name"]] = r["metrics"]
    return runs


def mechanism_figures(results: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for prefix, name in MECHANISM:
        runs = _sweep(os.path.join(results, name))
        for p in PRESSURES:
            out[f"{prefix}_rms_{p}_deg"] = runs[f"p0_kpa={p}"]["rms_error_deg"]
        if prefix == "mechanism":
            out["mechanism_reversals_180_per_s"] = runs["p0_kpa=180"]["valve_reversals_per_s"]
    runs = _sweep(os.path.join(results, "mechanism-bandwidth"))
    for f in (0.2, 0.7):
        out[f"mechanism_fig5_rms_{f:g}_deg".replace(".", "_")] = runs[f"gait_frequency_hz={f:g}"]["rms_error_deg"]
    return out


def reference_fit_figures() -> dict[str, float]:
    """The gait reference's fit to its normative curve (D15), computed, not run."""
    from pmexo_fmu.components.gait_reference.model import GaitReference, fit_rms_deg

    return {"reference_fit_rms_deg": fit_rms_deg(GaitReference.fit())}


def bench_figures(folder: str) -> dict[str, float]:
    """The start-up and stop times docs/cli.md states, from :data:`BENCHMARKS` in ``folder``: the
    range of ``--version`` and the ``--help`` of every command, the slowest refusal, ``import
    fmpy`` for scale; the longest from a stop signal to a command's message and to its end."""
    best = _load(folder, BENCHMARKS[0])["best_s"]
    helps = [v for k, v in best.items() if k.startswith("pmexo") and not k.endswith("(refused)")]
    refusals = [v for k, v in best.items() if k.endswith("(refused)")]
    stops = _load(folder, BENCHMARKS[1])["commands"].values()
    said = [c["message_s"] for c in stops if c["message_s"] is not None]
    ended = [c["end_s"] for c in stops]
    if not said:
        raise PmexoError(f"{os.path.join(folder, BENCHMARKS[1])}: no command said it was interrupted (none heard "
                         "the signal): run python benchmarks/bench_stop.py again")
    return {"startup_help_min_s": min(helps), "startup_help_max_s": max(helps),
            "startup_refusal_max_s": max(refusals),
            "startup_import_fmpy_s": next(v for k, v in best.items() if "import fmpy" in k),
            "stop_message_max_s": max(said), "stop_end_max_s": max(ended), **speed_figures(folder)}


def speed_figures(folder: str) -> dict[str, float]:
    """docs/cosimulation.md's speed and memory, from ``bench_cosim.py --json`` and ``bench_fmu_calls.py
    --json`` (:data:`BENCHMARKS`): each wall time's best in one run, and the ratios of that run."""
    cosim = _load(folder, BENCHMARKS[2])
    w, T = cosim["wall_s"], cosim["stop_time_s"]
    calls = _load(folder, BENCHMARKS[3])["us_per_call"]
    return {"bench_simulated_s": T,
            "bench_orchestrator_s": w["orchestrator"], "bench_orchestrator_rtf": T / w["orchestrator"],
            "bench_monolithic_s": w["monolithic"], "bench_monolithic_rtf": T / w["monolithic"],
            "bench_without_sensors_s": w["without_sensors"], "bench_hand_loop_s": w["hand_loop"],
            "bench_bare_hand_loop_s": w["bare_hand_loop"],
            "bench_sensors_ratio": w["orchestrator"] / w["without_sensors"],
            "bench_hand_loop_ratio": w["orchestrator"] / w["hand_loop"],
            "bench_bare_ratio": w["orchestrator"] / w["bare_hand_loop"],
            "bench_monolithic_ratio": w["orchestrator"] / w["monolithic"],
            "bench_fast_paths_off_ratio": w["fast_paths_off"] / w["orchestrator"],
            "bench_fast_paths_off_monolithic_ratio": w["fast_paths_off"] / w["monolithic"],
            "bench_c_controller_ratio": w["orchestrator_c"] / w["orchestrator"],
            "bench_peak_rss_60s_mb": cosim["peak_rss_mb"]["60s"], "bench_peak_rss_1s_mb": cosim["peak_rss_mb"]["1s"],
            "calls_knee_cycle_loader_us": calls["KneeLoad"]["loader"]["cycle"],
            "calls_knee_cycle_pythonfmu_us": calls["KneeLoad"]["pythonfmu"]["cycle"],
            "calls_trivial_cycle_pythonfmu_us": calls["Trivial"]["pythonfmu"]["cycle"],
            "calls_controller_cycle_loader_us": calls["SlidingModeController"]["loader"]["cycle"],
            "calls_controller_cycle_c_us": calls["SlidingModeControllerC"]["c"]["cycle"]}


def figures(reproduce_dir: str, integral_dir: str, assist_dir: str, converge_dirs=(),
            crosscheck_dir: str | None = None, bench_dir: str | None = None,
            other_dir: str | None = None) -> dict[str, float]:
    """Every key's value, from the result folders (``converge_dirs``: (prefix, folder) pairs)."""
    runs = {r["name"]: r for r in _load(reproduce_dir, "runs.json")}
    report = _load(reproduce_dir, "reproduce.json")

    def m(name: str, key: str) -> float:
        r = runs.get(name)
        if r is None or r["status"] != "ok":
            raise PmexoError(f"{reproduce_dir}: run {name!r} is missing or failed")
        return r["metrics"][key]

    out: dict[str, float] = {"reproduce_runs": report["runs"], "reproduce_wall_min": report["wall_time_s"] / 60.0}
    fig3 = runs["fig3"]["metrics"]
    out["gait_rms_deg"] = fig3["rms_error_deg"]
    seg = fig3["segments"]
    out["fig3_rise_320_s"], out["fig3_rise_360_s"] = seg[1]["rise_time_s"], seg[2]["rise_time_s"]
    out["fig3_overshoot_kpa"] = max(seg[1]["overshoot_kpa"], seg[2]["overshoot_kpa"])
    for s, p in zip(seg, (200, 320, 360)):
        out[f"fig3_rms_{p}_deg"] = s["rms_error_deg"]
    out["fig5_rms_0_2_deg"] = m("fig5-0.2", "rms_error_deg")
    out["fig5_rms_0_7_deg"] = m("fig5-0.7", "rms_error_deg")
    out["fig5_max_lag_pct"] = max(m(f"fig5-{f:g}", "phase_lag_pct") for f in (0.2, 0.3, 0.4, 0.5, 0.6, 0.7))
    for p in PRESSURES:
        out[f"relaxed_rms_{p}_deg"] = mean(m(f"fig4-{s}-{p}-relaxed", "rms_error_deg") for s in SUBJECTS)
        out[f"window_rms_30nm_{p}_deg"] = mean(m(f"fig4-{s}-{p}-obstruct", "window_rms_error_deg") for s in SUBJECTS)
    out["p0_deviation_30nm_kpa"] = max(m(f"fig4-{s}-{p}-obstruct", "window_max_pressure_deviation_kpa")
                                       for s in SUBJECTS for p in PRESSURES)
    out["clip_p0_deviation_30nm_kpa"] = max(m(f"clip:map-{s}-{p}-30", "window_max_pressure_deviation_kpa")
                                            for s in SUBJECTS for p in PRESSURES)
    for reading, pre in (("default", ""), ("table", "table_")):
        trend = report["trends_by_reading"][reading][5]["numbers"]
        worst = trend["worst_by_nm"].values()
        out[f"{pre}release_overshoot_beyond_relaxed_deg"] = max(w["overshoot_beyond_relaxed_deg"] for w in worst)
        fast = max((w["fastest"] for w in worst), key=lambda f: f["excess_deg_s"] / f["reference_peak_deg_s"])
        out[f"{pre}release_excess_speed_deg_s"] = fast["excess_deg_s"]
        if reading == "default":
            out["reference_peak_speed_deg_s"] = fast["reference_peak_deg_s"]
            out["valve_reversals_per_s"] = max(w["most_reversals"]["per_s"] for w in worst)
    # docs/reproduce.md's saturation table: S1-S5 relaxed and under a 30 N m push, per reading
    for reading, pre, push in (("pressure", "", "fig4-{s}-{p}-obstruct"), ("scale", "scale:", "scale:map-{s}-{p}-30"),
                               ("clip", "clip:", "clip:map-{s}-{p}-30")):
        for p in PRESSURES:
            pushed = [runs[push.format(s=s, p=p)]["metrics"] for s in SUBJECTS]
            key = f"saturation_{reading}_{p}"
            out[f"{key}_relaxed_rms_deg"] = mean(m(f"{pre}fig4-{s}-{p}-relaxed", "rms_error_deg") for s in SUBJECTS)
            out[f"{key}_window_rms_deg"] = mean(x["window_rms_error_deg"] for x in pushed)
            out[f"{key}_backdrive_deg"] = mean(x["window_max_lag_deg"] for x in pushed)
            out[f"{key}_p0_off_kpa"] = max(x["window_max_pressure_deviation_kpa"] for x in pushed)
    out.update(reading_figures(m))
    out.update(map_figures(report, m))
    out["fig5_rms_0_4_deg"] = m("fig5-0.4", "rms_error_deg")
    out.update(reference_fit_figures())
    out.update(integral_figures(_load(integral_dir, "integral.json")))
    out.update(assist_figures(_load(assist_dir, "assist.json")))
    for prefix, folder in converge_dirs:
        out.update(converge_figures(prefix, folder))
    if crosscheck_dir is not None:
        out.update(crosscheck_figures(crosscheck_dir))
    if bench_dir is not None:
        out.update(bench_figures(bench_dir))
    if other_dir is not None:  # the mechanism sweeps and the assist study with TABLE I's gain
        out.update(mechanism_figures(other_dir))
        table = assist_figures(_load(os.path.join(other_dir, ASSIST_TABLE), "assist.json"))
        out["assist_table_active_pressure_kpa"] = table["assist_active_pressure_kpa"]
    return {k: float(v) for k, v in out.items()}


def integral_figures(report: dict) -> dict[str, float]:
    """docs/beyond.md's and the README's numbers of the integral study (``integral.json``)."""
    out: dict[str, float] = {}
    integral = {(r["p0_kpa"], r["torque_nm"], r["surface"]): r for r in report["obstructed"]}
    out["integral_overshoot_270_30_deg"] = integral[(270, 30.0, "integral")]["overshoot_deg"]
    out["standard_overshoot_270_30_deg"] = integral[(270, 30.0, "standard")]["overshoot_deg"]
    out["integral_overshoot_360_30_deg"] = integral[(360, 30.0, "integral")]["overshoot_deg"]
    out["standard_overshoot_360_30_deg"] = integral[(360, 30.0, "standard")]["overshoot_deg"]
    for surface in ("integral", "standard"):
        out[f"{surface}_excess_speed_270_30_deg_s"] = integral[(270, 30.0, surface)]["peak_velocity_excess_deg_s"]
    out["antiwindup_max_overshoot_deg"] = max(r["overshoot_deg"] for k, r in integral.items()
                                              if k[2] == "integral+anti-windup")
    relaxed = {(r["p0_kpa"], r["surface"]): r for r in report["relaxed"]}
    for p in PRESSURES:
        for surface in ("integral", "standard"):
            out[f"{surface}_relaxed_rms_{p}_deg"] = relaxed[(p, surface)]["rms_error_deg"]
    wound = [r["integral_at_release_deg_s"] for k, r in integral.items()
             if k[2] == "integral" and (k[0], k[1]) not in RESISTED]
    resisted = [integral[(p, T, "integral")]["integral_at_release_deg_s"] for p, T in RESISTED]
    out["integral_release_wound_min_deg_s"], out["integral_release_wound_max_deg_s"] = min(wound), max(wound)
    out["integral_release_resisted_min_deg_s"], out["integral_release_resisted_max_deg_s"] = min(resisted), max(resisted)
    return out


RESISTED = ((270, 10.0), (360, 10.0), (360, 20.0))
"""(kPa, N m) of the integral study where the held pressure resists the push (docs/beyond.md says
which; the integral does not wind up there)."""

ASSIST_TABLE = "study-assist-table"
"""The folder under results/ of the assist study with TABLE I's gain (``assist_study(...,
overrides={"robust_gain": "table"})``), which docs/beyond.md cites."""


def assist_figures(report: dict) -> dict[str, float]:
    """docs/beyond.md's numbers of the assist study: the module at the default tolerance against the
    fixed set point, the worst cycle, and how far apart the tolerances' set points come down."""
    runs = {r["run"]: r for r in report["runs"]}
    module, fixed = runs["module (tolerance 1 deg)"], runs["fixed"]
    modules = [r for label, r in runs.items() if label.startswith("module")]
    loose = [c["rms_error_deg"] for label, cs in report["cycles"].items()
             if label in ("module (tolerance 1 deg)", "module (tolerance 1.25 deg)") for c in cs]
    tight = [c["rms_error_deg"] for c in report["cycles"]["module (tolerance 0.75 deg)"]]
    lowest = [r["set_point_range_kpa"][0] for r in modules]
    return {"assist_active_pressure_kpa": module["active_mean_pressure_kpa"],
            "assist_passive_pressure_kpa": module["passive_mean_pressure_kpa"],
            "assist_active_rms_deg": module["active_rms_error_deg"],
            "assist_fixed_active_rms_deg": fixed["active_rms_error_deg"],
            "assist_active_extra_rms_deg": module["active_rms_error_deg"] - fixed["active_rms_error_deg"],
            "assist_max_cycle_rms_deg": max(loose), "assist_max_cycle_excess_0_75_deg": max(tight) - 0.75,
            "assist_tolerance_spread_kpa": max(lowest) - min(lowest)}


def study_block(markdown: str, image: str) -> str:
    """A study's report (its ``NAME.md``) as the docs show it: without its title, its sections one
    level down, its figure from docs/img (``image``)."""
    out = []
    for line in markdown.splitlines()[2:]:
        if line.startswith("## "):
            line = "#" + line
        if line.startswith("!["):
            line = re.sub(r"\]\((.*?)\)", f"]({image})", line)
        out.append(line)
    return "\n".join(out) + "\n"


def study_blocks(integral_dir: str, assist_dir: str, latency_dir: str) -> dict[str, str]:
    """The studies' reports for docs/beyond.md, from their folders' JSON (rendered as the studies render them)."""
    return {"_study_integral": study_block(integral_markdown(_load(integral_dir, "integral.json")), "img/integral.png"),
            "_study_assist": study_block(assist_markdown(_load(assist_dir, "assist.json")), "img/assist.png"),
            "_study_latency": study_block(latency_markdown(_load(latency_dir, "latency.json")), "img/latency.png")}


LATENCY_BARS = {"rms": "rms_error_deg", "release": "release_overshoot_deg", "reversals": "valve_reversals_per_s"}


def latency_figures(folder: str) -> dict[str, float]:
    """docs/model.md's and docs/beyond.md's numbers of ``pmexo study latency`` (D28): each bus's margin
    for each bar, the sigma1 loop's estimate, and the tracking error with none and with 20 ms of
    sensing delay."""
    report = _load(folder, "latency.json")
    out = {}
    for bus, m in report["margins_ms"]["default"].items():
        for short, key in LATENCY_BARS.items():
            if m[key] is None:
                raise PmexoError(f"{folder}: the {bus} bus is beyond the {key} bar at no delay at all")
            out[f"latency_margin_{bus}_{short}_ms"] = m[key]
    if "table" not in report["margins_ms"]:
        raise PmexoError(f"{folder}: the docs cite the latency study under TABLE I's gain too: run it with "
                         "--readings default,table")
    for bus, m in report["margins_ms"]["table"].items():
        out[f"latency_margin_table_{bus}_rms_ms"] = m["rms_error_deg"]
    out["latency_estimate_ms"] = report["delay_estimate_ms"]
    out["latency_estimate_table_ms"] = report["delay_estimate_by_reading_ms"]["table"]
    points = {r["point"]: r for r in report["points"]}
    out["latency_rms_none_deg"] = points["none"]["rms_error_deg"]
    out["latency_rms_sensing_20_deg"] = points["sensing 20 ms"]["rms_error_deg"]
    return out


def write_blocks(values: dict, docs_dir: str) -> list[str]:
    """Every ``<!-- study:NAME -->`` block of the docs rewritten from ``values``; the docs changed."""
    changed = []
    for name in sorted(os.listdir(docs_dir)):
        if not name.endswith(".md"):
            continue
        path = os.path.join(docs_dir, name)
        with open(path) as fh:
            text = fh.read()
        new = STUDY_BLOCK.sub(lambda m: m.group(1) + values[f"_study_{m.group(2)}"] + m.group(4), text)
        if new != text:
            with open(path, "w") as fh:
                fh.write(new)
            changed.append(path)
    return changed


IMAGES = {"fig3.png": ("reproduce", "fig3.png"), "fig4.png": ("reproduce", "fig4.png"),
          "fig4-15nm.png": ("reproduce", "fig4-15nm.png"), "fig4-clip.png": ("reproduce", "fig4-clip.png"),
          "compliance_map.png": ("reproduce", "compliance_map.png"),
          "integral.png": ("integral", "integral.png"), "assist.png": ("assist", "assist.png"),
          "latency.png": ("latency", "latency.png")}
"""docs/img's figures: name -> (the folder it comes from, its name there)."""


def copy_images(folders: dict[str, str], docs_dir: str) -> dict[str, str]:
    """Copy :data:`IMAGES` from the result ``folders`` into docs/img; their SHA-256, which
    docs/figures.json keeps as ``_images`` so that a test sees a figure replaced by hand."""
    digests = {}
    for name, (folder, source) in IMAGES.items():
        src = os.path.join(folders[folder], source)
        try:
            with open(src, "rb") as fh:
                data = fh.read()
        except OSError as exc:
            raise PmexoError(f"cannot read {src}: {exc.strerror} (run the command that draws it first)") from None
        with open(os.path.join(docs_dir, "img", name), "wb") as fh:
            fh.write(data)
        digests[name] = hashlib.sha256(data).hexdigest()
    return digests


def write(values: dict[str, float], path: str = FIGURES) -> None:
    doc = {"_about": "measured numbers the README and the docs state, written by python -m pmexo_fmu.docgen.figures "
                     "from the result folders of pmexo reproduce, pmexo study integral, pmexo study assist and "
                     "pmexo converge; tests/test_doc_figures.py checks the README and the docs against them",
           "_version": __version__,
           **dict(sorted(values.items()))}
    with open(path, "w") as fh:
        json.dump(doc, fh, indent=1)
        fh.write("\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pmexo_fmu.docgen.figures", description=__doc__.split("\n")[0])
    ap.add_argument("--reproduce", default=os.path.join("results", "reproduce"), help="pmexo reproduce's folder")
    ap.add_argument("--integral", default=os.path.join("results", "study-integral"), help="pmexo study integral's")
    ap.add_argument("--assist", default=os.path.join("results", "study-assist"), help="pmexo study assist's")
    ap.add_argument("--latency", default=os.path.join("results", "study-latency"), help="pmexo study latency's")
    ap.add_argument("--results", default="results", help="the folder holding the other folders and the benchmarks' files")
    ap.add_argument("--out", default=FIGURES, help="the file to write (default: docs/figures.json)")
    args = ap.parse_args(argv)
    try:
        values = figures(args.reproduce, args.integral, args.assist,
                         [(prefix, os.path.join(args.results, folder)) for prefix, folder in CONVERGE],
                         os.path.join(args.results, CROSSCHECK), args.results, args.results)
        values.update({k: float(v) for k, v in latency_figures(args.latency).items()})
    except PmexoError as exc:
        print(f"pmexo: error: {exc}", file=sys.stderr)
        return 2
    values.update(study_blocks(args.integral, args.assist, args.latency))
    docs_dir = os.path.dirname(os.path.abspath(args.out))
    try:
        values["_images"] = copy_images({"reproduce": args.reproduce, "integral": args.integral,
                                         "assist": args.assist, "latency": args.latency}, docs_dir)
    except PmexoError as exc:
        print(f"pmexo: error: {exc}", file=sys.stderr)
        return 2
    write(values, args.out)
    changed = write_blocks(values, docs_dir)
    print(f"wrote {args.out}: {len([k for k in values if not k.startswith('_')])} numbers and the studies' reports"
          + (f"; rewrote their blocks in {', '.join(os.path.basename(c) for c in changed)}" if changed else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
