"""Cost of fmi2Instantiate of the nine pmexo FMUs in a fresh Python host (fmpy).

Run: ``python benchmarks/bench_instantiate.py [--fmu-dir DIR]``. Builds the FMUs into a
temporary folder (or takes those of ``--fmu-dir``), then, in a fresh interpreter per round
(this one's), unzips every FMU and times, for each in turn, the first ``fmi2Instantiate``
(which imports the package the FMU carries, from its own folder, under a private name) and
a second instance of the same FMU (which takes the copy already imported), then frees both.
Best of ``--repeat`` rounds, per FMU. Not a test.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import json, sys, time
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
out = {}
for path in sys.argv[1:]:
    md = read_model_description(path)
    folder = extract(path)
    times = []
    slaves = []
    for k in range(2):
        s = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="i%d" % k)
        t0 = time.perf_counter()
        s.instantiate()
        times.append(time.perf_counter() - t0)
        slaves.append(s)
    for s in slaves:
        s.freeInstance()
    out[md.modelName] = times
print(json.dumps(out))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--fmu-dir", help="FMUs to time (default: built now into a temporary folder)")
    ap.add_argument("--repeat", type=int, default=5, help="rounds, each in a fresh interpreter; the best counts")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.fmu_dir
        if folder is None:
            from pmexo_fmu.build.fmu_set import build_fmus

            folder = tmp
            build_fmus(folder)
        fmus = sorted(str(p) for p in Path(folder).glob("*.fmu"))
        best: dict[str, list[float]] = {}
        for _ in range(args.repeat):
            r = subprocess.run([sys.executable, "-c", CHILD, *fmus], capture_output=True, text=True, check=True)
            for name, times in json.loads(r.stdout.strip().splitlines()[-1]).items():
                best[name] = [min(a, b) for a, b in zip(best.get(name, times), times)]
    print(f"{'FMU':24s} {'first ms':>9s} {'second ms':>10s}")
    for name, (first, second) in sorted(best.items()):
        print(f"{name:24s} {first * 1e3:9.2f} {second * 1e3:10.2f}")
    print(f"{'all nine':24s} {sum(v[0] for v in best.values()) * 1e3:9.2f} "
          f"{sum(v[1] for v in best.values()) * 1e3:10.2f}")


if __name__ == "__main__":
    main()
