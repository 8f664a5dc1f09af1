"""``orchestration`` is a generic FMI master: it runs FMUs it does not own, with the
application package made unimportable."""

import json
import subprocess
import sys
import textwrap

CODE = textwrap.dedent("""
    import json, sys
    sys.modules["pmexo_fmu"] = None  # any import of the application now fails
    from orchestration.run import run_system
    from orchestration.ssp import export_ssp, read_ssp
    from orchestration.system import Component, Connection, Experiment, System, check_system

    probe, integrator, out = sys.argv[1:4]
    system = System("chain", [Component("i", integrator, 0.01, {"x0": 2.0, "u": 0.5}),
                              Component("p", probe, 0.005)],
                    [Connection("i.x", "p.u")], Experiment(0.0, 1.0, 0.005))
    warnings = check_system(system)
    res, _ = run_system(system, signals=["i.x", "p.y"])
    back = read_ssp(export_ssp(system, out))
    again, _ = run_system(back, signals=["i.x", "p.y"])
    loaded = sorted(m for m, mod in sys.modules.items() if m.startswith("pmexo_fmu") and mod is not None)
    print(json.dumps({"warnings": warnings, "x": res["i.x"].tolist(), "y": res["p.y"].tolist(),
                      "again": again["i.x"].tolist(), "components": [c.name for c in back.components],
                      "loaded": loaded}))
""")


def test_the_master_runs_foreign_fmus_without_the_application(probe_fmu, integrator_fmu, tmp_path):
    r = subprocess.run([sys.executable, "-c", CODE, probe_fmu, integrator_fmu, str(tmp_path / "chain.ssp")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["loaded"] == []
    assert out["warnings"] == ["input p.flag is not connected: it keeps its start value"]
    # x' = u = 0.5 from x0 = 2 on 10 ms steps, sampled every 5 ms (held between its steps);
    # the probe's y = 2 u sees it at the same instant (feedthrough, dependency-ordered)
    x = out["x"]
    assert len(x) == 201
    for k in (0, 1, 2, 3, 100, 200):
        assert abs(x[k] - (2.0 + 0.5 * 0.01 * (k // 2))) <= 1e-12
        assert out["y"][k] == 2.0 * x[k]
    assert out["again"] == x  # its SSP reads back and runs the same
    assert out["components"] == ["i", "p"]
