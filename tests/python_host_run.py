"""Run pmexo FMUs in a Python host (fmpy), for tests/test_python_hosts.py.

Runs with whatever Python runs it (a virtual environment with only fmpy installed), and
uses nothing of the project but the FMU files. Reads a JSON job from argv[1]:

- ``mode``: "simulate" (each FMU through fmpy's ``simulate_fmu``, one after the other, as a
  notebook would: fmpy removes each one's folder after its run) or "together" (every FMU
  unzipped, instantiated and stepped at once, in one loop);
- ``fmus``: paths; ``stop``, ``step``: the experiment; ``pre``: code run first (e.g. a
  different ``pmexo_fmu`` put on ``sys.path`` and imported); ``logging``: instantiate with
  logging on (fmpy prints the FMUs' messages).

Every pressure input starts at 30 % of its range, every other variable at its default (KneeLoad's angle at 0.5 rad), so that the FMUs compute something. Prints
``RESULT <json>``: per FMU, the Real outputs at every step (or the error), and the
Python, and the ``pmexo_fmu`` and ``pythonfmu`` the host has (None: none).
"""

import json
import math
import sys


def starts(md):
    values = {}
    for v in md.modelVariables:
        if v.type == "Real" and v.causality == "input" and v.unit == "Pa" and v.min is not None and v.max is not None:
            lo, hi = float(v.min), float(v.max)
            if math.isfinite(lo) and math.isfinite(hi):
                values[v.name] = lo + 0.3 * (hi - lo)
    if md.coSimulation.modelIdentifier == "KneeLoad":
        values["theta_start"] = 0.5
    return values


def outputs(md):
    return [v for v in md.modelVariables if v.type == "Real" and v.causality == "output"]


def simulate(fmus, stop, step, logging=False):
    from fmpy import read_model_description, simulate_fmu

    results = []
    for path in fmus:
        md = read_model_description(path)
        try:
            r = simulate_fmu(path, stop_time=stop, step_size=step, start_values=starts(md),
                             output=[v.name for v in outputs(md)], debug_logging=logging)
            results.append({"rows": [[float(x) for x in row] for row in r.tolist()]})
        except Exception as exc:
            results.append({"error": "%s: %s" % (type(exc).__name__, exc)})
    return results


def together(fmus, stop, step, logging=False):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    live = []
    for i, path in enumerate(fmus):
        md = read_model_description(path)
        slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName="fmu%d" % i)
        slave.instantiate(loggingOn=logging)
        vr = {v.name: v.valueReference for v in md.modelVariables}
        for name, value in starts(md).items():
            slave.setReal([vr[name]], [value])
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        live.append((slave, [v.valueReference for v in outputs(md)], []))
    n = int(round(stop / step))
    for k in range(n + 1):
        for slave, vrs, rows in live:
            rows.append([k * step] + [float(x) for x in slave.getReal(vrs)])
            if k < n:
                slave.doStep(currentCommunicationPoint=k * step, communicationStepSize=step)
    for slave, _, _ in live:
        slave.terminate()
        slave.freeInstance()
    return [{"rows": rows} for _, _, rows in live]


def main():
    job = json.loads(sys.argv[1])
    exec(job.get("pre", ""), {})
    run = simulate if job["mode"] == "simulate" else together
    results = run(job["fmus"], job["stop"], job["step"], job.get("logging", False))
    own = sys.modules.get("pmexo_fmu")
    print("RESULT " + json.dumps({"results": results, "python": "%d.%d" % sys.version_info[:2],
                                  "host_pmexo_fmu": getattr(own, "__file__", None),
                                  "host_pythonfmu": getattr(sys.modules.get("pythonfmu"), "__file__", None),
                                  "host_path_has_fmu_folders": any("resources" in str(p) for p in sys.path)}))


if __name__ == "__main__":
    main()
