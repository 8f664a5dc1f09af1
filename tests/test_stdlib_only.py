"""The model travels inside FMUs: it must import and run with the standard library alone."""

import subprocess
import sys
import textwrap


def test_model_and_scenarios_need_only_the_standard_library():
    code = textwrap.dedent("""
        import sys
        for mod in ("numpy", "scipy", "matplotlib"):
            sys.modules[mod] = None  # any import of these now fails
        from pmexo_fmu.components.sliding_mode_controller.model import ControllerParams, Reference, smc_control
        from pmexo_fmu.components.shared.plant import PlantParams, PlantState, plant_signals
        from pmexo_fmu.components.gait_reference.model import GaitReference
        from pmexo_fmu.components.sensors.model import SensorParams, sense
        from pmexo_fmu.system.scenarios import build
        s = build("gait")
        m, _ = sense(None, *s.initial_state[:2], 0.1, *s.initial_state[2:], SensorParams(mode="realistic"))
        u = smc_control(m.theta, m.dtheta, m.P_F, m.P_E, Reference(*s.reference(0.0), 200e3, 0.0), s.controller,
                        ddtheta_measured=m.ddtheta)
        sig = plant_signals(s.initial_state, u.A_F, u.A_E, 0.0, (True, True), s.plant)
        print(abs(u.A_F) <= 2.84e-5, sig.mdot_F == sig.mdot_F)
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["True", "True"]
