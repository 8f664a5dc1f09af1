"""``report.md`` of ``pmexo reproduce``: the trends, the figures and the mechanisms, in words,
from the report (:mod:`pmexo_fmu.studies.paper`).
"""

from __future__ import annotations

from typing import Sequence


from pmexo_fmu.studies.paper import (
    CLAIMS,
    FIG4_SUBJECTS,
    FIG4_TORQUE,
    FREQUENCIES,
    MAP_TORQUES,
    PRESSURES,
    READINGS,
    READING_MAP_TORQUES,
    SATURATION_READINGS,
    decreasing,
)
from pmexo_fmu.components.human_torque.model import SUBJECTS
from pmexo_fmu.studies.sweep import Outcome

def _cell(t: dict) -> str:
    return f"**{t['verdict']}**: {t['summary']}"


def report_markdown(report: dict, outcomes: Sequence[Outcome]) -> str:
    o = {x.name: x for x in outcomes}
    lines = ["# The paper's experiments, reproduced by co-simulation", "",
             f"{report['runs']} run{'s' if report['runs'] != 1 else ''} of the pmexo FMUs (Gauss-Seidel, 1 ms plant and sensing, 100 Hz controller) in "
             f"{report['wall_time_s']:.0f} s with {report['jobs']} worker(s). "
             "Every verdict below is computed from the metrics (`pmexo_fmu/studies/paper.py: trends`); no parameter "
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
            order = ("n/a" if None in d else ("holds" if decreasing(d) else "no")) + " / " + (
                "n/a" if None in x else ("holds" if decreasing(x) else "no"))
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
