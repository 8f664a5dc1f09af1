"""The co-simulation master against the floor of its FMI calls, and against the monolithic engine.

Run: ``python benchmarks/bench_cosim.py``. Everything is measured in this one run
on 10 s of the ``gait`` scenario (pneumatics and mechanics at 1 ms, controller
and reference at 10 ms, records at 10 ms), best of ``--repeat`` (5) runs of each,
the cases taking turns so that a change in the load falls on all of them:

- the orchestrator (``orchestration``, Gauss-Seidel, as ``pmexo run gait`` runs it);
- the same with every fast path switched off (``PMEXO_FAST_PATHS=none``: pythonfmu's own
  get/set in the slaves, pythonfmu's library for every call, fmpy's wrappers in the master;
  docs/cosimulation.md);
- the orchestrator on the same system with the Sensors stage cut out (the controller
  wired to the plant's own outputs, which is what the ideal sensor passes on): the
  cost of keeping the 1 kHz sensing stage in the loop;
- a minimal hand-written fmpy loop stepping the same seven FMUs at the same rates
  with the same exchange and recording the same signals, through fmpy's own methods
  (which make ctypes arrays for every call);
- the same loop with bare C calls on arrays made once, as the master makes them:
  the floor set by the FMI calls and the FMUs themselves, and so what the master
  adds on top of them;
- the monolithic engine (RK4 at 1 ms);
- the orchestrator and the bare hand loop again with the C controller
  (``--set controller=c``: SlidingModeControllerC, the same law in C) in place of the
  Python one;

then the real-time factor, and the peak resident memory of a 60 s run recording
every output at every base tick (in a fresh process, against a 1 s run).
Not a test.
"""

from __future__ import annotations

import ctypes
import json
import os
import subprocess
import sys
import tempfile
import time

from common import arguments, bare_calls, best_in_turn, write_json
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave

from orchestration.run import run_system
from pmexo_fmu.engines.cosim import run_cosim
from pmexo_fmu.engines.cosim import scenario_system
from orchestration.system import Connection, System
from pmexo_fmu.build.fmu_set import build_fmus
from orchestration.fmi import unzipped
from pmexo_fmu.engines.monolithic import run_monolithic
from pmexo_fmu.system.scenarios import build
from pmexo_fmu.system.loop import SIGNALS


def without_sensors(system: System) -> System:
    """The same system with the Sensors component removed and the controller fed by the plant."""
    plant_of = {}
    for c in system.connections:
        if c.target.startswith("sensors."):
            plant_of[c.target.split(".", 1)[1]] = c.source
    connections = []
    for c in system.connections:
        if c.target.startswith("sensors."):
            continue
        if c.source.startswith("sensors."):
            c = Connection(plant_of[c.source.split(".", 1)[1].removesuffix("_meas")], c.target)
        connections.append(c)
    return System(system.name, [c for c in system.components if c.name != "sensors"], connections,
                  system.experiment)


class BareCalls:
    """fmpy's getReal, setReal and doStep of one instance as bare C calls (undeclared
    functions, C arguments, arrays made once per reference list), as the master makes them."""

    def __init__(self, slave: FMU2Slave):
        self._set, self._get, self._step, self._c = bare_calls(slave)
        self._arrays: dict = {}
        self.exitInitializationMode, self.terminate, self.freeInstance = \
            slave.exitInitializationMode, slave.terminate, slave.freeInstance

    def _for(self, vrs):
        a = self._arrays.get(id(vrs))  # the loop passes the same lists every tick (kept below: ids stay theirs)
        if a is None:
            a = self._arrays[id(vrs)] = ((ctypes.c_uint * len(vrs))(*vrs), ctypes.c_size_t(len(vrs)),
                                         (ctypes.c_double * len(vrs))(), vrs)
        return a

    def getReal(self, vrs):
        vr, n, buf, _ = self._for(vrs)
        if self._get(self._c, vr, n, buf) > 1:
            raise RuntimeError("fmi2GetReal failed")
        return buf[:]

    def setReal(self, vrs, values):
        vr, n, buf, _ = self._for(vrs)
        buf[:] = values
        if self._set(self._c, vr, n, buf) > 1:
            raise RuntimeError("fmi2SetReal failed")

    def doStep(self, currentCommunicationPoint, communicationStepSize):
        if self._step(self._c, ctypes.c_double(currentCommunicationPoint), ctypes.c_double(communicationStepSize),
                      1) > 1:
            raise RuntimeError("fmi2DoStep failed")


def hand_loop(setup, fmu_dir: str, bare: bool = False) -> float:
    """The same system, wired by hand: the fewest FMI calls that do the job, through
    fmpy's own methods, or (``bare``) as bare C calls."""
    system = scenario_system(setup, fmu_dir)
    slaves, vr = {}, {}
    for c in system.components:
        md = read_model_description(c.fmu)
        s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped(c.fmu), modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=c.name)
        s.instantiate()
        vr[c.name] = {v.name: v.valueReference for v in md.modelVariables}
        types = {v.name: v.type for v in md.modelVariables}
        for k, v in c.parameters.items():
            {"Real": s.setReal, "Integer": s.setInteger, "Boolean": s.setBoolean,
             "String": s.setString}[types[k]]([vr[c.name][k]], [v])
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        slaves[c.name] = BareCalls(s) if bare else s

    def V(comp, *names):
        return [vr[comp][n] for n in names]

    ref_out = V("reference", "theta_ref", "dtheta_ref", "ddtheta_ref", "dddtheta_ref", "P0_ref", "dP0_ref")
    ctl_in = V("controller", "theta", "dtheta", "P_F", "P_E", "theta_ref", "dtheta_ref", "ddtheta_ref",
               "dddtheta_ref", "P0_ref", "dP0_ref", "ddtheta")
    ctl_out = V("controller", "A_F", "A_E", "U_F", "U_E", "sigma1", "sigma2", "e_integral")
    sens_in = V("sensors", "theta", "dtheta", "ddtheta", "P_F", "P_E")
    sens_out = V("sensors", "theta_meas", "dtheta_meas", "ddtheta_meas", "P_F_meas", "P_E_meas")
    knee_state, knee_acc = V("knee", "theta", "dtheta", "ddtheta_meas", "tau_stop"), V("knee", "ddtheta")
    pres_out, valve_in, valve_out = V("muscle_pressure", "P_F", "P_E"), V("valve", "A_F", "A_E", "P_F", "P_E"), \
        V("valve", "mdot_F", "mdot_E")
    force_in, force_out = V("muscle_force", "P_F", "P_E", "theta", "dtheta", "mdot_F", "mdot_E"), \
        V("muscle_force", "F_F", "F_E", "tau")
    knee_in, pres_in = V("knee", "tau", "tau_h"), V("muscle_pressure", "mdot_F", "mdot_E", "theta", "dtheta")
    human_out = V("human", "tau_h")
    S = slaves
    rows = []
    n = int(round(setup.stop_time / 1e-3))
    h, hc = 1e-3, 1e-2
    ctl = [0.0] * 7
    ref = [0.0] * 6
    t0 = time.perf_counter()
    for k in range(n + 1):
        t = k * h
        th, dth, acc_m, tau_stop = S["knee"].getReal(knee_state)
        pf, pe = S["muscle_pressure"].getReal(pres_out)
        tau_h, = S["human"].getReal(human_out)
        S["sensors"].setReal(sens_in, [th, dth, acc_m, pf, pe])
        meas = S["sensors"].getReal(sens_out)
        sample = k % 10 == 0
        if sample:
            ref = S["reference"].getReal(ref_out)
            S["controller"].setReal(ctl_in, [meas[0], meas[1], meas[3], meas[4], *ref, meas[2]])
            ctl = S["controller"].getReal(ctl_out)
        S["valve"].setReal(valve_in, [ctl[0], ctl[1], pf, pe])
        mf, me = S["valve"].getReal(valve_out)
        S["muscle_force"].setReal(force_in, [pf, pe, th, dth, mf, me])
        ff, fe, tau = S["muscle_force"].getReal(force_out)
        S["knee"].setReal(knee_in, [tau, tau_h])
        acc, = S["knee"].getReal(knee_acc)
        S["muscle_pressure"].setReal(pres_in, [mf, me, th, dth])
        if k == 0:
            for s in S.values():
                s.exitInitializationMode()
        if sample:
            rows.append([t, th, dth, acc, tau_stop, pf, pe, mf, me, ff, fe, tau, *meas, *ctl, *ref, tau_h])
        if k == n:
            break
        for name in ("sensors", "valve", "muscle_pressure", "muscle_force", "knee", "human"):
            S[name].doStep(currentCommunicationPoint=t, communicationStepSize=h)
        if sample:
            S["reference"].doStep(currentCommunicationPoint=t, communicationStepSize=hc)
            S["controller"].doStep(currentCommunicationPoint=t, communicationStepSize=hc)
    wall = time.perf_counter() - t0
    for s in S.values():
        s.terminate()
        s.freeInstance()
    assert len(rows[0]) == len(SIGNALS) + 1
    return wall


MEMORY_PROBE = """
import json, sys
from orchestration.run import run_system
from pmexo_fmu.engines.cosim import scenario_system
from pmexo_fmu.system.scenarios import build
system = scenario_system(build("gait", stop_time=float(sys.argv[2])), sys.argv[1])
res, _ = run_system(system)  # every output, every base tick
# VmHWM is this process image's own peak (ru_maxrss would also count the parent it forked from)
hwm = [line for line in open("/proc/self/status") if line.startswith("VmHWM")][0].split()[1]
print(json.dumps({"rows": res.data.shape[0], "columns": res.data.shape[1], "maxrss_mb": int(hwm) / 1024}))
"""


def peak_memory(fmu_dir: str, stop: float) -> dict:
    out = subprocess.run([sys.executable, "-c", MEMORY_PROBE, fmu_dir, str(stop)], capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def plain(run):
    """``run()`` with every fast path off (the FMUs and the master read the switch as each
    instance is made, so it applies to this run alone)."""
    before = os.environ.get("PMEXO_FAST_PATHS")
    os.environ["PMEXO_FAST_PATHS"] = "none"
    try:
        return run()
    finally:
        if before is None:
            del os.environ["PMEXO_FAST_PATHS"]
        else:
            os.environ["PMEXO_FAST_PATHS"] = before


def main() -> None:
    args = arguments(__doc__, repeat=5)
    with tempfile.TemporaryDirectory() as fmu_dir:
        build_fmus(fmu_dir)
        setup = build("gait", stop_time=args.stop_time)
        setup_c = build("gait", {"controller": "c"}, stop_time=args.stop_time)
        bare = without_sensors(scenario_system(setup, fmu_dir))
        # The cases take turns, each repeat running every one, so that a change in the
        # machine's load falls on all of them alike; the best of each counts.
        orch, slow, no_sensors, floor, bare, mono, orch_c, bare_c = best_in_turn(args.repeat, [
            lambda: run_cosim(setup, fmu_dir, build=False).wall_time,
            lambda: plain(lambda: run_cosim(setup, fmu_dir, build=False).wall_time),
            lambda: run_system(bare, signals=[s for s in SIGNALS if not s.startswith("sensors.")],
                               record_step=0.01)[0].wall_time,
            lambda: hand_loop(setup, fmu_dir),
            lambda: hand_loop(setup, fmu_dir, bare=True),
            lambda: run_monolithic(setup).wall_time,
            lambda: run_cosim(setup_c, fmu_dir, build=False).wall_time,
            lambda: hand_loop(setup_c, fmu_dir, bare=True),
        ])
        mem60 = peak_memory(fmu_dir, 60.0)
        mem1 = peak_memory(fmu_dir, 1.0)
    T = args.stop_time
    print(f"gait, {T:g} s simulated, best of {args.repeat} (the cases in turn)")
    print(f"  orchestrator (Gauss-Seidel)   {orch:7.3f} s   real-time factor {T / orch:6.1f}")
    print(f"  the same, fast paths off      {slow:7.3f} s   real-time factor {T / slow:6.1f}")
    print(f"  orchestrator without Sensors  {no_sensors:7.3f} s   real-time factor {T / no_sensors:6.1f}")
    print(f"  hand-written fmpy loop        {floor:7.3f} s   real-time factor {T / floor:6.1f}")
    print(f"  the same, bare C calls        {bare:7.3f} s   real-time factor {T / bare:6.1f}")
    print(f"  monolithic engine (RK4 1 ms)  {mono:7.3f} s   real-time factor {T / mono:6.1f}")
    print(f"  orchestrator, C controller    {orch_c:7.3f} s   real-time factor {T / orch_c:6.1f}")
    print(f"  bare hand loop, C controller  {bare_c:7.3f} s   real-time factor {T / bare_c:6.1f}")
    print(f"  orchestrator / hand loop      {orch / floor:7.2f}   (goal <= 1.25)")
    print(f"  orchestrator / bare hand loop {orch / bare:7.2f}   (what the master adds to the calls themselves)")
    print(f"  orchestrator / monolithic     {orch / mono:7.2f}   (goal <= 2.0)")
    print(f"  fast paths off / monolithic   {slow / mono:7.2f}   (PMEXO_FAST_PATHS=none)")
    print(f"  fast paths off / on           {slow / orch:7.2f}   (what the three fast paths save)")
    print(f"  with / without Sensors stage  {orch / no_sensors:7.2f}   (the cost of the 1 kHz sensing FMU)")
    print(f"  C / Python controller         {orch_c / orch:7.2f}   (orchestrator; bare hand loop: {bare_c / bare:.2f})")
    print(f"  peak RSS, 60 s with every output at every tick: {mem60['maxrss_mb']:.0f} MB "
          f"({mem60['rows']} rows x {mem60['columns']} columns); 1 s: {mem1['maxrss_mb']:.0f} MB")
    write_json(args.json, {"stop_time_s": T, "repeat": args.repeat, "wall_s": {
        "orchestrator": orch, "fast_paths_off": slow, "without_sensors": no_sensors, "hand_loop": floor,
        "bare_hand_loop": bare, "monolithic": mono, "orchestrator_c": orch_c, "bare_hand_loop_c": bare_c},
        "peak_rss_mb": {"60s": mem60["maxrss_mb"], "1s": mem1["maxrss_mb"]}})


if __name__ == "__main__":
    main()
