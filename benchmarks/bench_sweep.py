"""Speed-up of a sweep with 2 workers over 1, on local processes and on a Dask LocalCluster.

Run: ``python benchmarks/bench_sweep.py``. Sweeps ``compliance`` over 8 points
(4 pressures x relaxed/obstruct, 1 cycle each) four ways in this one run: local
processes with 1 and 2 jobs, and a dask.distributed LocalCluster with 1 and 2
worker processes (one thread each); prints the wall times and the speed-ups.
Not a test.
"""

from __future__ import annotations

import tempfile
import time

from pmexo_fmu.build.fmu_set import build_fmus
from pmexo_fmu.studies.sweep import sweep

GRID = {"p0_kpa": [180, 240, 300, 360], "human": ["relaxed", "obstruct"]}
BASE = {"cycles": 1, "settle_cycles": 0}


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    assert all(o.status == "ok" for o in out), [o.error for o in out if o.status != "ok"]
    return time.perf_counter() - t0


def main() -> None:
    from distributed import LocalCluster

    with tempfile.TemporaryDirectory() as fmu_dir, tempfile.TemporaryDirectory() as out:
        build_fmus(fmu_dir)
        t = {}
        for jobs in (1, 2):
            t[f"local {jobs}"] = timed(lambda: sweep("compliance", GRID, out, BASE, jobs=jobs, fmu_dir=fmu_dir))
        for workers in (1, 2):
            with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                              dashboard_address=None) as cluster:
                sweep("compliance", {"p0_kpa": [360]}, out, BASE, scheduler=cluster.scheduler_address,
                      fmu_dir=fmu_dir)  # warm the workers: imports and FMUs
                t[f"dask {workers}"] = timed(lambda: sweep("compliance", GRID, out, BASE,
                                                           scheduler=cluster.scheduler_address, fmu_dir=fmu_dir))
    print("compliance sweep, 8 runs of 5 s simulated")
    for k, v in t.items():
        print(f"  {k:8s} worker(s) {v:6.2f} s")
    print(f"  speed-up 2 over 1: local processes {t['local 1'] / t['local 2']:.2f}x, "
          f"Dask LocalCluster {t['dask 1'] / t['dask 2']:.2f}x")


if __name__ == "__main__":
    main()
