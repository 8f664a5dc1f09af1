"""libcosim against this master on the same exported SSP, measured in one run.

Run: ``python benchmarks/bench_libcosim.py``. Exports 10 s of ``gait`` (seven FMUs,
1 ms and 10 ms steps) and times, best of ``--repeat``: libcosim (libcosimpy,
``CosimExecution.from_ssp_file`` then ``simulate_until``, recording the knee angle),
and this master on the same file in its Jacobi and Gauss-Seidel modes (recording the
same signal). Not a test.
"""

from __future__ import annotations

import tempfile

from common import arguments, best_of, wall

from pmexo_fmu.studies.crosscheck import run_libcosim
from orchestration.run import run_system
from pmexo_fmu.engines.cosim import scenario_system
from orchestration.ssp import export_ssp, read_ssp
from pmexo_fmu.build.fmu_set import build_fmus
from pmexo_fmu.system.scenarios import build


def main() -> None:
    args = arguments(__doc__)
    with tempfile.TemporaryDirectory() as tmp:
        build_fmus(tmp)
        ssp = export_ssp(scenario_system(build("gait", stop_time=args.stop_time), tmp), f"{tmp}/gait.ssp")
        sig = ["knee.theta"]
        best = {"libcosim": best_of(args.repeat, lambda: run_libcosim(str(ssp), sig, args.stop_time).wall_time)}
        for alg in ("jacobi", "gauss-seidel"):
            best[alg] = best_of(args.repeat, lambda alg=alg: wall(lambda: run_system(read_ssp(ssp), alg, sig)))
    T = args.stop_time
    print(f"gait SSP, {T:g} s simulated, best of {args.repeat}")
    for k, v in best.items():
        print(f"  {k:14s} {v:7.3f} s   real-time factor {T / v:6.1f}   per base step {v / (T / 1e-3) * 1e6:6.1f} us")
    print(f"  libcosim / Gauss-Seidel  {best['libcosim'] / best['gauss-seidel']:5.2f}x   (goal >= 2)")
    print(f"  libcosim / Jacobi        {best['libcosim'] / best['jacobi']:5.2f}x")


if __name__ == "__main__":
    main()
