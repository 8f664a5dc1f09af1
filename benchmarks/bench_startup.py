"""Start-up time of the ``pmexo`` command: ``--version``, ``--help``, every ``COMMAND --help``, and
the refusal of a bad scenario name or value (each an exit 2 with its message).

Run: ``python benchmarks/bench_startup.py`` (``--source DIR`` times another checkout of the
package, e.g. an older version unpacked with ``git archive``). Each case runs in a fresh
Python process (``python -m pmexo_fmu.interfaces.cli ...``); prints the best of ``--repeat`` wall
times, with ``import fmpy`` and the bare interpreter for scale. Not a test: nothing here
gates CI.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

COMMANDS = ("run", "scenarios", "build", "validate", "export-ssp", "converge", "crosscheck", "sweep",
            "reproduce", "compare", "study")


REFUSALS = {"run nosuch": ["run", "nosuch"], "run gait --set lam=abc": ["run", "gait", "--set", "lam=abc"],
            "run gait --set lamm=1": ["run", "gait", "--set", "lamm=1"],
            "run gait --set controller=C": ["run", "gait", "--set", "controller=C"],
            "converge gait --set k1=-1": ["converge", "gait", "--set", "k1=-1"],
            "crosscheck nosuch": ["crosscheck", "nosuch"], "sweep gait --grid lamm=1": ["sweep", "gait", "--grid", "lamm=1"],
            "sweep nosuch --grid lam=8": ["sweep", "nosuch", "--grid", "lam=8"]}
"""Bad input each command refuses (exit 2)."""


def seconds(argv: list[str], env: dict, cwd: str, code: int = 0) -> float:
    t0 = time.perf_counter()
    r = subprocess.run(argv, env=env, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    if r.returncode != code:
        raise SystemExit(f"{' '.join(argv)}: exit {r.returncode}, not {code}")
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5, help="runs of each case; the best counts")
    ap.add_argument("--source", help="import pmexo_fmu from this folder instead of the installed one")
    ap.add_argument("--json", help="also write the best times (s, by case) to this file (docs/cli.md cites it "
                                   "through python -m pmexo_fmu.docgen.figures)")
    args = ap.parse_args()
    env = dict(os.environ)
    if args.source:
        env["PYTHONPATH"] = os.path.abspath(args.source)
    cli = [sys.executable, "-m", "pmexo_fmu.interfaces.cli"]
    cases = {"pmexo --version": cli + ["--version"], "pmexo --help": cli + ["--help"]}
    cases.update({f"pmexo {c} --help": cli + [c, "--help"] for c in COMMANDS})
    refusals = {f"pmexo {name} (refused)": cli + argv for name, argv in REFUSALS.items()}
    cases["python -c 'import fmpy' (for scale)"] = [sys.executable, "-c", "import fmpy"]
    cases["python -c pass (the interpreter alone)"] = [sys.executable, "-c", "pass"]
    with tempfile.TemporaryDirectory() as cwd:  # not the checkout: python -m would import from it
        best = {name: min(seconds(argv, env, cwd) for _ in range(args.repeat)) for name, argv in cases.items()}
        best.update({name: min(seconds(argv, env, cwd, 2) for _ in range(args.repeat))
                     for name, argv in refusals.items()})
    print(f"pmexo start-up, best of {args.repeat}, wall s ({args.source or 'installed package'})")
    for name, s in best.items():
        print(f"  {name:44s} {s:6.3f} s")
    worst = max(s for name, s in best.items() if name.startswith("pmexo"))
    print(f"  slowest pmexo case                           {worst:6.3f} s")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"repeat": args.repeat, "best_s": best}, fh, indent=1)


if __name__ == "__main__":
    main()
