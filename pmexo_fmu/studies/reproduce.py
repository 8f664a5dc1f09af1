"""``pmexo reproduce``: the paper's experiments (section IV) as co-simulations, under every
reading the model offers, into one study folder: the table of runs, the figures, ``reproduce.json``
and ``report.md``. The runs and the trends are :mod:`pmexo_fmu.studies.paper`'s, the figures
:mod:`pmexo_fmu.studies.paper_figures`' and the report's words :mod:`pmexo_fmu.studies.paper_report`'s.
"""

from __future__ import annotations

import json
import os
import time
from typing import Sequence


from pmexo_fmu.errors import PmexoError
from pmexo_fmu.studies.paper import (
    PRESSURES,
    READINGS,
    authority_table,
    compliance_map,
    experiments,
    reading_table,
    trends,
)
from pmexo_fmu.studies.paper_figures import figures, map_figure
from pmexo_fmu.studies.paper_report import report_markdown
from pmexo_fmu.runs.folders import StudyFolder
from pmexo_fmu.studies.sweep import Outcome, json_safe, run_batch, write_table

# -- the whole thing ------------------------------------------------------------------------------

def reproduce(out_dir: str, jobs: int | None = None, scheduler: str | None = None, fmu_dir: str = "fmus",
              only: Sequence[str] | None = None, stop_time: float | None = None, progress=None,
              readings: Sequence[str] = tuple(READINGS), overwrite: bool = False) -> dict:
    """Run the experiments (or those whose names start with one of ``only``) under
    ``readings``; write the table, figures, ``reproduce.json`` and ``report.md`` into
    ``out_dir`` (a :class:`~pmexo_fmu.runs.folders.StudyFolder`: results of another configuration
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
