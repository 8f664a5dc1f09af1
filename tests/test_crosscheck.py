"""The same exported SSP in libcosim and in this master; the controller FMU in a foreign loop."""

import math

import numpy as np
import pytest

pytest.importorskip("libcosimpy")

from pmexo_fmu.studies.crosscheck import crosscheck, run_libcosim  # noqa: E402
from orchestration.run import run_system  # noqa: E402
from pmexo_fmu.engines.cosim import scenario_system  # noqa: E402
from orchestration.ssp import export_ssp, read_ssp  # noqa: E402
from orchestration.fmi import FmuInstance  # noqa: E402
from pmexo_fmu.components.shared.plant import PlantState, plant_derivatives, plant_signals  # noqa: E402
from pmexo_fmu.engines.cosim import run_cosim  # noqa: E402
from pmexo_fmu.engines.monolithic import run_monolithic  # noqa: E402
from pmexo_fmu.system.scenarios import build  # noqa: E402
from pmexo_fmu.system.loop import SIGNALS  # noqa: E402


@pytest.fixture(scope="module")
def gait_ssp(fmu_dir, tmp_path_factory):
    setup = build("gait", stop_time=3.0)
    return export_ssp(scenario_system(setup, str(fmu_dir)), tmp_path_factory.mktemp("xc") / "gait.ssp")


def test_jacobi_mode_conforms_to_libcosim(gait_ssp):
    """libcosim runs the exported file unchanged; this master's Jacobi mode gives the same
    trajectories to floating-point noise."""
    signals = list(SIGNALS)
    lc = run_libcosim(str(gait_ssp), signals, 3.0)
    jac, _ = run_system(read_ssp(gait_ssp), "jacobi", signals)
    n = len(lc["time"])
    assert n >= 2980  # libcosim's last sample of the 100 Hz components comes at 2.99 s
    assert np.max(np.abs(lc["knee.theta"] - jac["knee.theta"][:n])) <= 1e-9
    for s in signals:
        scale = max(1.0, float(np.max(np.abs(lc[s]))))
        assert np.max(np.abs(lc[s] - jac[s][:n])) <= 1e-9 * scale, s
    assert np.ptp(lc["knee.theta"]) > 0.3  # it moved (rad)


def test_crosscheck_report_says_which_master_is_closer(fmu_dir, tmp_path):
    r = crosscheck("gait", str(tmp_path), stop_time=3.0, fmu_dir=str(fmu_dir), figure=True)
    k = r["knee_angle"]
    assert k["jacobi_vs_libcosim_max_rad"] <= 1e-9
    assert k["gauss_seidel_vs_libcosim_max_deg"] > 0.05  # libcosim's delay on every edge shows
    assert k["gauss_seidel_vs_monolithic"]["rms_deg"] < k["libcosim_vs_monolithic"]["rms_deg"]
    assert r["closer_to_monolithic"] == "this master (Gauss-Seidel)"
    for f in ("crosscheck.json", "crosscheck.md", "crosscheck.png", "gait.ssp"):
        assert (tmp_path / f).stat().st_size > 100


@pytest.mark.parametrize("acceleration, surface", [("measured", "standard"), ("model", "standard"),
                                                   ("measured", "integral")])
def test_the_controller_fmu_closes_a_foreign_loop(fmu_dir, acceleration, surface):
    """A plant written without the FMU stages (the pure plant functions, RK4 in a plain
    loop) drives SlidingModeController.fmu through its documented ports only: with the
    default measured acceleration fed to its ``ddtheta`` port, with
    ``acceleration_measured = false`` (the port left alone), and with the integral surface
    (``surface_integral = true``, D23). Each tracks as the co-simulation of the same reading
    does, and its valve commands are the co-simulation's."""
    setup = build("compliance", {"p0_kpa": 360, "acceleration": acceleration, "surface": surface})
    plant, ref_fn, sched = setup.plant, setup.reference, setup.schedule
    x, modes = list(setup.initial_state), setup.initial_modes
    h, n_sub = 1e-3, 10
    held = (0.0, 0.0)
    errors, commands = [], []
    with FmuInstance(str(fmu_dir / "SlidingModeController.fmu"), "smc") as smc:
        smc.setup(0.0)
        smc.enter_initialization()
        if acceleration == "model":
            smc.set({"acceleration_measured": False})
        if surface == "integral":
            smc.set({"surface_integral": True})
        for k in range(int(round(setup.stop_time / 0.01)) + 1):
            t = k * 0.01
            r = ref_fn(t)
            P0, dP0 = sched(t)
            inputs = {"theta": x[0], "dtheta": x[1], "P_F": x[2], "P_E": x[3], "theta_ref": r.theta,
                      "dtheta_ref": r.dtheta, "ddtheta_ref": r.ddtheta, "dddtheta_ref": r.dddtheta,
                      "P0_ref": P0, "dP0_ref": dP0}
            if acceleration == "measured":  # the joint's acceleration under the command held until now
                inputs["ddtheta"] = plant_signals(PlantState(*x), *held, 0.0, modes, plant).ddtheta
            smc.set(inputs)
            if k == 0:
                smc.exit_initialization()
            u = smc.get(["A_F", "A_E", "e_integral"])
            held = (u["A_F"], u["A_E"])
            commands.append((u["A_F"], u["A_E"], u["e_integral"]))
            if t >= setup.metrics_start:
                errors.append(math.degrees(x[0] - r.theta))
            smc.step(t, 0.01)
            for j in range(n_sub):  # RK4 with the command held
                f = lambda y: plant_derivatives(PlantState(*y), u["A_F"], u["A_E"], 0.0, modes, plant)
                k1 = f(x)
                k2 = f([a + 0.5 * h * b for a, b in zip(x, k1)])
                k3 = f([a + 0.5 * h * b for a, b in zip(x, k2)])
                k4 = f([a + h * b for a, b in zip(x, k3)])
                x = [a + h / 6 * (b + 2 * c + 2 * d + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)]
                s = plant_signals(PlantState(*x), u["A_F"], u["A_E"], 0.0, modes, plant)
                modes = (s.inflating_F, s.inflating_E)
    rms_foreign = float(np.sqrt(np.mean(np.square(errors))))
    cos = run_cosim(setup, str(fmu_dir), build=False)
    m = cos["time"] >= setup.metrics_start
    rms_cosim = float(np.sqrt(np.mean(np.degrees(cos["knee.theta"] - cos["reference.theta_ref"])[m] ** 2)))
    assert rms_foreign == pytest.approx(rms_cosim, rel=0.02)
    commands = np.asarray(commands)
    a_max = setup.controller.model.valve.A_max
    for i, name in enumerate(("controller.A_F", "controller.A_E")):
        # the same commands, within the co-simulation's coupling error (a few % of full scale)
        diff = commands[:, i] - cos[name]
        assert float(np.sqrt(np.mean(diff ** 2))) < 0.05 * a_max, name
        assert float(np.corrcoef(commands[:, i], cos[name])[0, 1]) > 0.9, name
    mono = run_monolithic(setup)  # the pure model's loop: same plant functions, same RK4, no FMU
    for i, name in enumerate(("controller.A_F", "controller.A_E")):
        assert commands[:, i] == pytest.approx(mono[name], abs=1e-6 * a_max), name
    if surface == "integral":
        assert commands[:, 2] == pytest.approx(mono["controller.e_integral"], abs=1e-9)
        z = cos["controller.e_integral"]
        assert float(np.max(np.abs(z))) > 1e-3  # the integral is at work, and the FMU carries it as the master does
        assert commands[:, 2] == pytest.approx(z, abs=0.05 * float(np.max(np.abs(z))))
    else:
        assert not np.any(commands[:, 2])
    # the two readings are far apart (the model reading is the J*lam^2 spring against the leg)
    assert (rms_cosim < 3.0) if acceleration == "measured" else (rms_cosim > 5.0)
