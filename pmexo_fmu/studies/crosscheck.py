"""Cross-check: the same exported SSP in libcosim (Open Simulation Platform) and in
this master, and both against the monolithic engine.

libcosim loads the ``.ssp`` that ``pmexo export-ssp`` writes, with no edits, through
``libcosimpy.CosimExecution.from_ssp_file``; its time-series observer records the
same signals at every base step. This master runs the same file in its Jacobi mode
(libcosim's semantics: the two must agree to floating-point noise) and its default
Gauss-Seidel mode (the difference is libcosim's delay on every edge). The monolithic
engine says which master is closer to the closed loop without coupling error.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict
from typing import Sequence

import numpy as np
from matplotlib.figure import Figure

from orchestration.run import RunResult, run_system
from orchestration.ssp import export_ssp, read_ssp

from pmexo_fmu.system.controller_fmus import reference_setup
from pmexo_fmu.engines.cosim import StepSizes, scenario_system
from pmexo_fmu.errors import PmexoError
from pmexo_fmu.build.fmu_set import ensure_fmus
from pmexo_fmu.engines.monolithic import run_monolithic
from pmexo_fmu.runs.folders import StopRequest, StudyFolder
from pmexo_fmu.system.scenarios import build
from pmexo_fmu.system.loop import SIGNALS


LIBCOSIM_SLICE = 200
"""Base steps libcosim runs per call (0.2 s of a 1 ms system, a tenth of a second of wall time)."""


def run_libcosim(ssp_path: str, signals: Sequence[str], stop_time: float) -> RunResult:
    """Run an SSP in libcosim and return the signals at every base step (time, then signals)."""
    try:  # libcosimpy is optional (the crosscheck extra)
        from libcosimpy.CosimEnums import CosimVariableType
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimObserver import CosimObserver
    except ImportError as exc:
        raise PmexoError("the cross-check needs libcosimpy: pip install 'pmexo-fmu[crosscheck]'") from exc
    log_output_level(CosimLogLevel.ERROR)
    system = read_ssp(ssp_path)
    n_steps = int(round((stop_time - system.experiment.start) / system.experiment.base_step))
    ex = CosimExecution.from_ssp_file(str(ssp_path))
    if ex is None:
        raise PmexoError(f"libcosim could not load {ssp_path}")
    obs = CosimObserver.create_time_series(buffer_size=n_steps + 2)
    ex.add_observer(obs)
    refs = []
    for sig in signals:
        comp, var = sig.split(".", 1)
        idx = ex.slave_index_from_instance_name(comp)
        names = {(v.name.decode() if isinstance(v.name, bytes) else v.name): v.reference
                 for v in ex.slave_variables(idx)}
        if var not in names:
            raise PmexoError(f"libcosim: {comp} has no variable {var!r}")
        obs.start_time_series(idx, names[var], CosimVariableType.REAL)
        refs.append((idx, names[var]))
    t0 = time.perf_counter()
    ok, done = True, 0
    while ok and done < n_steps:  # in slices of LIBCOSIM_SLICE steps: a stop signal is heard between two
        done = min(n_steps, done + LIBCOSIM_SLICE)
        ok = ex.simulate_until(int(round((system.experiment.start + done * system.experiment.base_step) * 1e9)))
        StopRequest.check()
    wall = time.perf_counter() - t0
    if not ok:
        raise PmexoError(f"libcosim failed to simulate {ssp_path} to {stop_time} s")
    # libcosim samples a slave when its step completes, labelled with the step number at
    # which it completes; this master publishes a component's outputs at the same
    # instant. Hold each sample until the next.
    n = n_steps + 1
    cols, lasts = [], []
    for idx, vr in refs:
        _, step_numbers, values = obs.time_series_real_samples(idx, vr, 0, n_steps + 2)
        col = np.full(n, np.nan)
        for v, k in zip(values, step_numbers):
            if 0 <= k < n:
                col[k] = v
        for k in range(1, n):
            if np.isnan(col[k]):
                col[k] = col[k - 1]
        lasts.append(max((k for k in step_numbers if 0 <= k < n), default=0))
        cols.append(col)
    last = min(lasts)  # the last row every signal has a genuine sample for
    times = np.arange(n) * system.experiment.base_step + system.experiment.start
    data = np.column_stack([times] + cols)[: last + 1]
    return RunResult(("time",) + tuple(signals), data, wall)


def _diff(a: RunResult, b: RunResult, name: str, stride_a: int = 1, stride_b: int = 1):
    x, y = a[name][::stride_a], b[name][::stride_b]
    n = min(len(x), len(y))
    d = x[:n] - y[:n]
    return float(np.max(np.abs(d))), float(np.sqrt(np.mean(d ** 2)))


def crosscheck(name: str, out_dir: str, overrides=None, stop_time: float = 10.0, fmu_dir: str = "fmus",
               steps: StepSizes = StepSizes(), figure: bool = True, verbose: bool = False,
               overwrite: bool = False) -> dict:
    """Run the cross-check; write ``crosscheck.json``, ``crosscheck.md`` (and ``.png``); return the report.

    ``out_dir`` is a :class:`~pmexo_fmu.runs.folders.StudyFolder`: a folder holding a cross-check of
    another configuration is replaced only with ``overwrite``."""
    say = print if verbose else (lambda *a, **k: None)
    setup = build(name, overrides, stop_time)
    ensure_fmus(fmu_dir)
    configuration = {"scenario": name, "set": dict(overrides or {}), "stop_time_s": stop_time,
                     "step_sizes_s": asdict(steps)}
    with StudyFolder(out_dir, "pmexo crosscheck", configuration, overwrite):
        return _crosscheck_into(name, setup, out_dir, fmu_dir, steps, figure, say)


def _crosscheck_into(name, setup, out_dir, fmu_dir, steps, figure, say) -> dict:
    stop_time = setup.stop_time
    ssp = export_ssp(scenario_system(setup, fmu_dir, steps), os.path.join(out_dir, f"{name}.ssp"))
    signals = list(SIGNALS)
    say(f"libcosim: {ssp}")
    lc = run_libcosim(str(ssp), signals, stop_time)
    say("this master, Jacobi and Gauss-Seidel, on the same file")
    system = read_ssp(ssp)  # read once: an Execution never changes the system it runs
    stop = StopRequest.progress  # a stop signal heard between two steps of every run
    jac, _ = run_system(system, "jacobi", signals, progress=stop)
    gs, _ = run_system(system, "gauss-seidel", signals, progress=stop)
    say("monolithic engine (RK4 1 ms)")
    mono = run_monolithic(reference_setup(setup), progress=stop)  # the Python law, also with controller=c
    base = system.experiment.base_step
    every = int(round(setup.controller.period / base))
    per_signal = {}
    for s in signals:
        jmax, jrms = _diff(jac, lc, s)
        gmax, grms = _diff(gs, lc, s)
        per_signal[s] = {"jacobi_vs_libcosim_max": jmax, "jacobi_vs_libcosim_rms": jrms,
                         "gauss_seidel_vs_libcosim_max": gmax, "gauss_seidel_vs_libcosim_rms": grms}

    def to_mono(r):
        mx, rms = _diff(r, mono, "knee.theta", every, 1)
        return {"max_deg": float(np.degrees(mx)), "rms_deg": float(np.degrees(rms))}

    rms_err = lambda r, stride: float(np.sqrt(np.mean(np.degrees(r["knee.theta"][::stride]
                                                                   - r["reference.theta_ref"][::stride]) ** 2)))
    report = {
        "scenario": name, "parameters": setup.values, "stop_time_s": stop_time, "ssp": str(ssp),
        "base_step_s": base,
        "knee_angle": {
            "jacobi_vs_libcosim_max_rad": per_signal["knee.theta"]["jacobi_vs_libcosim_max"],
            "gauss_seidel_vs_libcosim_max_deg": float(np.degrees(per_signal["knee.theta"]["gauss_seidel_vs_libcosim_max"])),
            "gauss_seidel_vs_libcosim_rms_deg": float(np.degrees(per_signal["knee.theta"]["gauss_seidel_vs_libcosim_rms"])),
            "libcosim_vs_monolithic": to_mono(lc), "gauss_seidel_vs_monolithic": to_mono(gs),
            "jacobi_vs_monolithic": to_mono(jac),
        },
        "rms_tracking_error_deg": {"monolithic": rms_err(mono, 1), "gauss_seidel": rms_err(gs, every),
                                   "libcosim": rms_err(lc, every)},
        "wall_time_s": {"libcosim": lc.wall_time, "jacobi": jac.wall_time, "gauss_seidel": gs.wall_time,
                        "monolithic": mono.wall_time},
        "signals": per_signal,
    }
    k = report["knee_angle"]
    closer = "this master (Gauss-Seidel)" if k["gauss_seidel_vs_monolithic"]["rms_deg"] < \
        k["libcosim_vs_monolithic"]["rms_deg"] else "libcosim"
    report["closer_to_monolithic"] = closer
    with open(os.path.join(out_dir, "crosscheck.json"), "w") as fh:
        json.dump(report, fh, indent=2)
    lines = [f"# Cross-check: {name}, {stop_time:g} s", "",
             f"System `{os.path.basename(str(ssp))}` exported by `pmexo export-ssp`, run unchanged by libcosim "
             f"and by this master.", "",
             "| | knee angle max diff | RMS diff |", "|---|---|---|",
             f"| Jacobi (this master) vs libcosim | {k['jacobi_vs_libcosim_max_rad']:.2e} rad | |",
             f"| Gauss-Seidel vs libcosim | {k['gauss_seidel_vs_libcosim_max_deg']:.3f} deg | "
             f"{k['gauss_seidel_vs_libcosim_rms_deg']:.3f} deg |",
             f"| libcosim vs monolithic | {k['libcosim_vs_monolithic']['max_deg']:.3f} deg | "
             f"{k['libcosim_vs_monolithic']['rms_deg']:.3f} deg |",
             f"| Gauss-Seidel vs monolithic | {k['gauss_seidel_vs_monolithic']['max_deg']:.3f} deg | "
             f"{k['gauss_seidel_vs_monolithic']['rms_deg']:.3f} deg |", "",
             f"Closer to the monolithic engine: **{closer}**.", "",
             "RMS tracking error (deg): " + ", ".join(f"{a} {v:.3f}" for a, v in report["rms_tracking_error_deg"].items()),
             "", "Wall time (s): " + ", ".join(f"{a} {v:.2f}" for a, v in report["wall_time_s"].items()), "",
             "| signal | Jacobi vs libcosim, max | Gauss-Seidel vs libcosim, max |", "|---|---|---|"]
    for s, d in per_signal.items():
        lines.append(f"| `{s}` | {d['jacobi_vs_libcosim_max']:.3e} | {d['gauss_seidel_vs_libcosim_max']:.3e} |")
    with open(os.path.join(out_dir, "crosscheck.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    if figure:
        _plot(mono, gs, lc, every, os.path.join(out_dir, "crosscheck.png"), name)
    say("\n".join(lines[:12]))
    return report


def _plot(mono, gs, lc, every, path, name):

    fig = Figure(figsize=(9, 6), layout="tight")
    ax = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    t = mono["time"]
    ax[0].plot(t, np.degrees(mono["reference.theta_ref"]), "k--", lw=1, label="reference")
    ax[0].plot(t, np.degrees(mono["knee.theta"]), "C0", lw=1.5, label="monolithic")
    ax[0].plot(gs["time"], np.degrees(gs["knee.theta"]), "C2", lw=1, label="this master (Gauss-Seidel)")
    ax[0].plot(lc["time"], np.degrees(lc["knee.theta"]), "C3", lw=1, ls=":", label="libcosim")
    ax[0].set_ylabel("knee flexion (deg)")
    ax[0].legend(fontsize=8)
    n = len(t)
    ax[1].plot(t, np.degrees(gs["knee.theta"][::every][:n] - mono["knee.theta"]), "C2", lw=1,
               label="Gauss-Seidel - monolithic")
    m = min(n, len(lc["time"][::every]))
    ax[1].plot(t[:m], np.degrees(lc["knee.theta"][::every][:m] - mono["knee.theta"][:m]), "C3", lw=1,
               label="libcosim - monolithic")
    ax[1].set_ylabel("difference (deg)")
    ax[1].set_xlabel("time (s)")
    ax[1].legend(fontsize=8)
    for a in ax:
        a.grid(alpha=0.3)
    ax[0].set_title(f"{name}: the same SSP in libcosim and in this master", fontsize=10)
    fig.savefig(path, dpi=120)
