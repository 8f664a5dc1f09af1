"""The measured numbers the README and the docs state, from real runs: ``docs/figures.json``.

The README and the docs state numbers that runs measure (the RMS error of ``pmexo run gait``, the
trends of ``pmexo reproduce``, the two studies, the step-size studies). Each is written after a
marker that names it, ``<!-- fig:KEY -->0.9``, and this command writes every KEY's value from the
result folders of those commands; ``tests/test_doc_figures.py`` fails when a marked number and
the file differ beyond the number's own rounding, when a marker names a key the file does not
hold, when a key of the file is stated nowhere, or when the README states a measured number (a
decimal with a unit) that no marker names.

    pmexo reproduce --jobs 2
    pmexo study integral --jobs 2
    pmexo study assist --jobs 2
    S=--steps=0.00025,0.0005,0.001,0.002
    pmexo converge gait $S
    pmexo converge gait $S --set k_switch=continuous --out results/converge-gait-continuous
    pmexo converge gait $S --set acceleration=model --out results/converge-gait-model-acc
    pmexo crosscheck gait
    python benchmarks/bench_startup.py --json results/bench-startup.json
    python benchmarks/bench_stop.py --json results/bench-stop.json
    python -m pmexo_fmu.docgen.figures      # reads those folders and files under results/

Nothing here is typed by hand: a key is a formula over the folders' JSON files.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
from statistics import mean
from typing import Any

from pmexo_fmu import __version__
from pmexo_fmu.errors import PmexoError

FIGURES = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "docs",
                       "figures.json")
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


BENCHMARKS = ("bench-startup.json", "bench-stop.json")
"""The benchmarks' files under results/ that docs/cli.md cites."""


def bench_figures(folder: str) -> dict[str, float]:
    """The start-up and stop times docs/cli.md states, from :data:`BENCHMARKS` in ``folder``: the
    range of ``--version`` and the ``--help`` of every command, the slowest refusal, ``import
    fmpy`` for scale; the range from a stop signal to each command's message and to its end."""
    best = _load(folder, BENCHMARKS[0])["best_s"]
    helps = [v for k, v in best.items() if k.startswith("pmexo") and not k.endswith("(refused)")]
    refusals = [v for k, v in best.items() if k.endswith("(refused)")]
    stops = _load(folder, BENCHMARKS[1])["commands"].values()
    said = [c["message_s"] for c in stops if c["message_s"] is not None]
    ended = [c["end_s"] for c in stops]
    return {"startup_help_min_s": min(helps), "startup_help_max_s": max(helps),
            "startup_refusal_max_s": max(refusals),
            "startup_import_fmpy_s": next(v for k, v in best.items() if "import fmpy" in k),
            "stop_message_min_s": min(said), "stop_message_max_s": max(said),
            "stop_end_min_s": min(ended), "stop_end_max_s": max(ended)}


def figures(reproduce_dir: str, integral_dir: str, assist_dir: str, converge_dirs=(),
            crosscheck_dir: str | None = None, bench_dir: str | None = None) -> dict[str, float]:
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
    integral = {(r["p0_kpa"], r["torque_nm"], r["surface"]): r for r in _load(integral_dir, "integral.json")["obstructed"]}
    out["integral_overshoot_270_30_deg"] = integral[(270, 30.0, "integral")]["overshoot_deg"]
    out["standard_overshoot_270_30_deg"] = integral[(270, 30.0, "standard")]["overshoot_deg"]
    out["integral_overshoot_360_30_deg"] = integral[(360, 30.0, "integral")]["overshoot_deg"]
    out["standard_overshoot_360_30_deg"] = integral[(360, 30.0, "standard")]["overshoot_deg"]
    for surface in ("integral", "standard"):
        out[f"{surface}_excess_speed_270_30_deg_s"] = integral[(270, 30.0, surface)]["peak_velocity_excess_deg_s"]
    out["antiwindup_max_overshoot_deg"] = max(r["overshoot_deg"] for k, r in integral.items()
                                              if k[2] == "integral+anti-windup")
    relaxed = {(r["p0_kpa"], r["surface"]): r for r in _load(integral_dir, "integral.json")["relaxed"]}
    for p in PRESSURES:
        for surface in ("integral", "standard"):
            out[f"{surface}_relaxed_rms_{p}_deg"] = relaxed[(p, surface)]["rms_error_deg"]
    assist = {r["run"]: r for r in _load(assist_dir, "assist.json")["runs"]}
    module = assist["module (tolerance 1 deg)"]
    out["assist_active_pressure_kpa"] = module["active_mean_pressure_kpa"]
    out["assist_active_extra_rms_deg"] = module["active_rms_error_deg"] - assist["fixed"]["active_rms_error_deg"]
    for prefix, folder in converge_dirs:
        out.update(converge_figures(prefix, folder))
    if crosscheck_dir is not None:
        out.update(crosscheck_figures(crosscheck_dir))
    if bench_dir is not None:
        out.update(bench_figures(bench_dir))
    return {k: float(v) for k, v in out.items()}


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
    ap.add_argument("--results", default="results", help="the folder holding the step-size studies' folders")
    ap.add_argument("--out", default=FIGURES, help="the file to write (default: docs/figures.json)")
    args = ap.parse_args(argv)
    try:
        values = figures(args.reproduce, args.integral, args.assist,
                         [(prefix, os.path.join(args.results, folder)) for prefix, folder in CONVERGE],
                         os.path.join(args.results, CROSSCHECK), args.results)
    except PmexoError as exc:
        print(f"pmexo: error: {exc}", file=sys.stderr)
        return 2
    write(values, args.out)
    print(f"wrote {args.out}: {len(values)} numbers")
    return 0


if __name__ == "__main__":
    sys.exit(main())
