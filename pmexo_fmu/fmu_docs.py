"""Per-FMU documentation: equations, port table and a reference result.

``python -m pmexo_fmu.fmu_docs [DOCS_DIR]`` builds the FMUs into a temporary
folder, runs each on its reference input with fmpy, and writes
``DOCS_DIR/<Name>.md`` and ``DOCS_DIR/<Name>_ref.csv`` (default ``docs/fmus``).
The test suite checks that the committed files match the code.
"""

from __future__ import annotations

import os
import sys
import tempfile

import numpy as np
from fmpy import simulate_fmu

from .fmu_build import NATIVE_FMUS, build_fmus
from .fmus import FMU_CLASSES, fmu_class

PORTS_OF = {"SlidingModeControllerC": "SlidingModeController"}
"""A C FMU -> the Python FMU whose declarations it takes (its ports, parameters, law)."""
PAGES = (*FMU_CLASSES, *NATIVE_FMUS)
"""Every FMU with a page."""

EQUATIONS = {
    "ValveFlow": """\
Per side, with the area saturated at ±A_max (eq 10-11, D8):

- A > 0 connects the muscles to the supply, A < 0 to the atmosphere; the flow runs from
  the higher to the lower absolute pressure: ṁ = |A|·Λ(P_u, P_d), signed into the muscles.
- choked (P_d/P_u ≤ C_r): Λ = C_f P_u √(γ/(RT)) (2/(γ+1))^((γ+1)/(2(γ−1)))
- unchoked: Λ = C_f P_u √(2γ/(RT(γ−1))) √((P_d/P_u)^(2/γ) − (P_d/P_u)^((γ+1)/γ)),
  linear to zero above P_d/P_u = `laminar_ratio`.
- with `deadband`, the area opened is that of the voltage of eq 51 through its outer
  branches, zero between 4.745 and 5.255 V.""",
    "MusclePressure": """\
States P_F, P_E (gauge), inputs held over each step (eq 2, 8, 9):

- x_F = r(θ − θ_F0), x_E = r(θ_E0 − θ); V = n(a₁x² + a₂x + a₃), V̇ = n(2a₁x + a₂)ẋ
- Ṗ = γ(RT·ṁ − P_abs·V̇)/V

Integrated with RK4 substeps of at most `max_step`.""",
    "MuscleForce": """\
Per muscle, P in gauge bar (eq 4-6, D2-D5):

- L = F(P) + B(P)ẋ + K(P)x, L ≥ 0 if `cable_slack`
- F = F0 + F1·P; K piecewise at `k_switch_bar` (or where the pieces meet, with
  `k_switch_continuous`); B with the inflation or deflation coefficients by the sign of
  the side's mass flow, the last mode kept while the flow is zero
- τ = n·r·(L_F − L_E) (eq 7)""",
    "KneeLoad": """\
States θ, θ̇, torques held over each step (eq 3, D6):

- J θ̈ = τ + τ_h − ξθ̇ − G sin(θ − θ_h) + τ_stop
- end stops (D20): τ_stop = max(0, k_s(θ_ext − θ) − c_s θ̇) below `stop_extension`,
  min(0, −k_s(θ − θ_flex) − c_s θ̇) above `stop_flexion`, 0 between (output `tau_stop`)

Integrated with RK4 substeps of at most `max_step`.""",
    "SlidingModeController": """\
Sampled every `period` (100 Hz) with zero-order hold (eq 31-51; derivation in
[docs/model.md](../model.md)):

- σ₁ = λ²e + 2λė + (θ̈ − θ̈_ref), e = θ − θ_ref, with θ̈ the input `ddtheta` (the measured
  acceleration, `acceleration_measured` = true, the default: D11) or the model's
  acceleration (`acceleration_measured` = false); σ₂ = (P_F + P_E)/2 − P0_ref
- `surface_integral` = true (off by default, D23): σ₁ = ë + 3λė + 3λ²e + λ³z with z the integral
  of e (forward Euler at `period`, clamped at ±`integral_limit` if that is > 0; output `e_integral`)
- mass flows ṁ = Q⁻¹(−H − S − [k₁ sat(σ₁/φ₁), k₂ sat(σ₂/φ₂)]), the flow directions resolved
  explicitly; areas A = ṁ/Λ saturated at ±A_max; voltages by eq 51, clipped to 0-10 V.
- a command the valves cannot give (beyond ±A_max through the flow function at the present
  pressures) is brought into their reach by `saturation` (D25): `pressure` (the default) meets
  σ₂'s equation first, so the average pressure stays on its set point, then σ₁'s as closely as
  the valves allow; `scale` scales both flows alike; `clip` clips each area on its own. Any other
  value is refused: the first step discards with a message that names the three.

Its outputs are direct feedthrough of its inputs at a sample instant: a master that
orders the exchange by the declared dependencies applies the command without delay.""",
    "Sensors": """\
Sampled every `period` (1 kHz) with zero-order hold (section IV, D21):

- ideal (`realistic` = false, the default): every output is its input at the sample.
- realistic: θ_q = `angle_quantum`·round(θ/`angle_quantum`); P_meas = P + `pressure_noise`·n,
  n standard normal, a pure function of (`seed`, sample, channel);
  v_raw = (θ_q[k] − θ_q[k−1])/T, v = LP(v_raw; `velocity_cutoff`);
  a_raw = (v[k] − v[k−1])/T, a = LP(a_raw; `acceleration_cutoff`), LP a second-order
  Butterworth low-pass (bilinear, pre-warped). The first sample starts the filters settled
  on the inputs `dtheta` and `ddtheta`.

Direct feedthrough at a sample: a master that orders the exchange passes the reading to
the controller at the same instant.""",
    "GaitReference": """\
- θ_ref(t) = c₀ + Σₖ aₖ cos(kωt) + bₖ sin(kωt), ω = 2π·`gait_frequency`: a least-squares
  Fourier fit with `harmonics` terms of the normative knee-flexion curve carried in the FMU
  (Schwartz et al. 2008); analytic derivatives to the third.
- P0_ref(t) from `p0_schedule` (`TIME_S:PA,...`): steps, or cosine ramps of `p0_ramp` s.""",
    "HumanTorque": """\
- relaxed: τ_h = 0
- `obstruct`: τ_h = −`magnitude`·w(phase), w = 1 inside [`window_start`, `window_end`] of
  each gait cycle with cosine ramps of `ramp` (fractions of the cycle), 0 outside.
- plus, if `active_gain` > 0 (D24): g(t)·(`leg_inertia`·θ̈_ref + `leg_gravity`·sin(θ_ref − `theta_h`)),
  g rising from 0 at `active_start` to `active_gain` at `active_end` (cosine blend), θ_ref the
  FMU's own fit of the reference with `harmonics` terms.""",
    "GaitAssessment": """\
Sampled every `period` (100 Hz) with zero-order hold (D24). Over each gait cycle (1/`gait_frequency`)
it takes e_rms, the RMS of θ − θ_ref, and at the cycle's last sample updates its target
T ← clamp(`P_min` + `forgetting`·(T − `P_min`) + `gain`·max(0, e_rms − `tolerance`), `P_min`, `P_max`)
(an error-based assist-as-needed law with a forgetting factor, Emken et al. 2005). The set point
P0_ref starts at `P_start` and moves towards T by at most `rate_limit`·`period` per sample;
dP0_ref is its slope to the next sample. Outputs depend on the state only (no direct feedthrough).""",
}

REFERENCE_RUNS = {
    "ValveFlow": dict(
        inputs={"A_F": lambda t: 2.84e-5 * np.sin(2 * np.pi * t), "A_E": lambda t: -2.84e-5 * np.sin(2 * np.pi * t),
                "P_F": lambda t: 300e3 + 250e3 * np.sin(np.pi * t), "P_E": lambda t: 300e3 - 250e3 * np.sin(np.pi * t)},
        outputs=["mdot_F", "mdot_E"], stop=1.0, step=1e-3, start={}),
    "MusclePressure": dict(
        inputs={"mdot_F": lambda t: 2e-3 * np.sin(2 * np.pi * t), "mdot_E": lambda t: -2e-3 * np.sin(2 * np.pi * t),
                "theta": lambda t: 0.6 + 0.5 * np.sin(2 * np.pi * t), "dtheta": lambda t: np.pi * np.cos(2 * np.pi * t)},
        outputs=["P_F", "P_E"], stop=1.0, step=1e-3, start={"P_F_start": 300e3, "P_E_start": 300e3}),
    "MuscleForce": dict(
        inputs={"P_F": lambda t: 100e3 + 400e3 * t, "P_E": lambda t: 500e3 - 400e3 * t,
                "theta": lambda t: 0.1 + 0.9 * t, "dtheta": lambda t: 0.9 + 0 * t,
                "mdot_F": lambda t: 1e-3 + 0 * t, "mdot_E": lambda t: -1e-3 + 0 * t},
        outputs=["F_F", "F_E", "tau"], stop=1.0, step=1e-3, start={}),
    "KneeLoad": dict(
        inputs={"tau": lambda t: 10.0 * np.sin(2 * np.pi * t), "tau_h": lambda t: 0 * t},
        outputs=["theta", "dtheta", "ddtheta"], stop=1.0, step=1e-3, start={"theta_start": 0.3}),
    "SlidingModeController": dict(
        inputs={"theta": lambda t: 0.3 + 0.1 * t, "dtheta": lambda t: 0.1 + 0 * t,
                "P_F": lambda t: 320e3 + 0 * t, "P_E": lambda t: 300e3 + 0 * t,
                "theta_ref": lambda t: 0.3 + 0.2 * np.sin(2 * np.pi * t),
                "dtheta_ref": lambda t: 0.4 * np.pi * np.cos(2 * np.pi * t),
                "ddtheta_ref": lambda t: -0.8 * np.pi ** 2 * np.sin(2 * np.pi * t),
                "dddtheta_ref": lambda t: -1.6 * np.pi ** 3 * np.cos(2 * np.pi * t),
                "P0_ref": lambda t: 300e3 + 0 * t, "dP0_ref": lambda t: 0 * t, "ddtheta": lambda t: 0 * t},
        outputs=["A_F", "A_E", "U_F", "U_E", "sigma1", "sigma2"], stop=1.0, step=0.01, start={}),
    "Sensors": dict(
        inputs={"theta": lambda t: 0.6 + 0.5 * np.sin(2 * np.pi * t), "dtheta": lambda t: np.pi * np.cos(2 * np.pi * t),
                "ddtheta": lambda t: -2 * np.pi ** 2 * np.sin(2 * np.pi * t),
                "P_F": lambda t: 300e3 + 0 * t, "P_E": lambda t: 250e3 + 0 * t},
        outputs=["theta_meas", "dtheta_meas", "ddtheta_meas", "P_F_meas", "P_E_meas"], stop=1.0, step=1e-3,
        start={"realistic": True}),
    "GaitReference": dict(
        inputs={}, outputs=["theta_ref", "dtheta_ref", "ddtheta_ref", "dddtheta_ref", "P0_ref", "dP0_ref"],
        stop=5.0, step=0.01, start={"p0_schedule": "0:200000,2:320000", "p0_ramp": 1.0}),
    "HumanTorque": dict(
        inputs={}, outputs=["tau_h"], stop=5.0, step=0.01, start={"obstruct": True}),
    "GaitAssessment": dict(
        inputs={"theta": lambda t: 0.5 + 0.03 * (t > 5.0), "theta_ref": lambda t: 0.5 + 0 * t},
        outputs=["P0_ref", "dP0_ref", "P0_target", "error_rms"], stop=20.0, step=0.01, start={"P_start": 270e3}),
}


REFERENCE_RUNS["SlidingModeControllerC"] = REFERENCE_RUNS["SlidingModeController"]
EQUATIONS["SlidingModeControllerC"] = EQUATIONS["SlidingModeController"]

NATIVE = {
    "SlidingModeControllerC": """\
The sliding-mode controller of [SlidingModeController](SlidingModeController.md) in C (C99, no
dependency beyond libm, no Python): the same law, both sliding surfaces, both acceleration
readings, the three saturation readings, the 100 Hz sampling with zero-order hold and its
warning of a communication step that does not divide the period, and the same answers to bad
input (the same messages, a discard at the next step). Its ports, value references, units,
ranges, start values and default experiment are those of the Python FMU, generated from the
same declarations (`pmexo_fmu/c_controller.py`); the test suite compares the two model
descriptions port by port and the two FMUs' outputs on recorded inputs (equal to 1e-9
relative at every sample), and the closed loop of 30 s of `gait` with either (equal to 1e-6°
RMS). Chosen in a scenario with `--set controller=c`.

It carries:

- `sources/` (listed in the model description's `<SourceFiles>`): `smc_fmu.c` (the FMI
  functions), `smc_law.c` (the law), `smc_law.h`, `pmexo_fmi2.h` (the FMI 2.0 types) and
  `smc_model.h` (generated: the variables and the parameter table). A tool that imports
  source FMUs compiles the two `.c` files for its own platform (fmpy's `build_platform_binary`,
  CMake with the FMI standard's headers, builds it from the sources alone: tested); by hand,
  `cc -shared -fPIC -O2 -std=c99 -ffp-contract=off -o SlidingModeControllerC.so smc_fmu.c smc_law.c -lm`.
  They compile warning-free with `-std=c99 -pedantic -Wall -Wextra -Werror` under gcc and clang.
- `binaries/linux64/SlidingModeControllerC.so`, compiled by `pmexo build` with the machine's
  C compiler (`$CC`, `cc`, `gcc` or `clang`; without one the FMU carries its sources alone
  and the build warns);
- `binaries/win64/SlidingModeControllerC.dll` where the build machine has mingw-w64
  (`x86_64-w64-mingw32-gcc`): cross-compiled, built and checked as a PE32+ DLL exporting the
  FMI functions, not run here.

`needsExecutionTool` is false; it cannot get or set its state (as the Python FMU).""",
}
"""What a C FMU's page says of its form, before its equations."""


def _cls(name: str):
    return fmu_class(PORTS_OF.get(name, name))


def _summary(name: str) -> str:
    if name in NATIVE:
        return ("The MIMO sliding-mode controller (eq 31-51) in C with no Python: the same law, ports and "
                "parameters as SlidingModeController.")
    return " ".join((fmu_class(name).__doc__ or "").split("\n\n")[0].split())


def reference_result(fmu_path: str, name: str) -> np.ndarray:
    """Run an FMU on its reference input with fmpy and return the recorded outputs."""
    spec = REFERENCE_RUNS[name]
    inp = None
    if spec["inputs"]:
        t = np.arange(0.0, spec["stop"] + spec["step"] / 2, spec["step"])
        inp = np.zeros(len(t), dtype=[("time", float)] + [(k, float) for k in spec["inputs"]])
        inp["time"] = t
        for k, f in spec["inputs"].items():
            inp[k] = f(t)
    return simulate_fmu(fmu_path, stop_time=spec["stop"], step_size=spec["step"],
                        output_interval=max(spec["step"], 0.01), input=inp, output=spec["outputs"],
                        start_values=spec["start"])


def port_table(name: str) -> str:
    """Markdown table of an FMU's ports."""
    cls = _cls(name)
    rows = ["| name | causality | type | unit | start | range | meaning |", "|---|---|---|---|---|---|---|"]
    order = {"input": 0, "output": 1, "local": 2, "parameter": 3}
    for p in sorted(cls.PORTS, key=lambda p: order[p.causality]):
        rng = ""
        if p.min is not None or p.max is not None:
            rng = f"[{'' if p.min is None else f'{p.min:g}'}, {'' if p.max is None else f'{p.max:g}'}]"
        start = "" if p.causality in ("output", "local") else (f"{p.start:g}" if isinstance(p.start, float)
                                                               else str(p.start))
        deps = cls.DEPENDENCIES.get(p.name)
        meaning = p.description
        if p.causality == "output":
            meaning += f" — depends directly on: {', '.join(deps)}" if deps else " — no direct input dependency"
        rows.append(f"| `{p.name}` | {p.causality} | {p.type} | {p.unit or '-'} | {start} | {rng} | {meaning} |")
    return "\n".join(rows)


def document(name: str) -> str:
    """The Markdown page of one FMU."""
    cls = _cls(name)
    spec = REFERENCE_RUNS[name]
    summary = _summary(name)
    starts = ", ".join(f"`{k}` = {v!r}" for k, v in spec["start"].items()) or "defaults"
    inputs = ", ".join(f"`{k}`" for k in spec["inputs"]) or "none"
    form = f"\n\n## The C FMU\n\n{NATIVE[name]}" if name in NATIVE else ""
    kind = "source FMU in C" if name in NATIVE else "FMU"
    return f"""# {name}

{summary}

FMI 2.0 co-simulation {kind}, built by `pmexo build` (model identifier `{name}`). Default
communication step {cls.DEFAULT_STEP:g} s. Units are SI; pressures are gauge.{form}

## Equations

{EQUATIONS[name]}

## Ports

{port_table(name)}

## Reference result

[`{name}_ref.csv`]({name}_ref.csv): fmpy's `simulate_fmu` to {spec['stop']:g} s with
communication step {spec['step']:g} s, parameters {starts}, inputs {inputs} as defined in
`pmexo_fmu/fmu_docs.py` (`REFERENCE_RUNS`). The test suite re-runs it on every build.
"""


def write_csv(path: str, result: np.ndarray) -> None:
    names = result.dtype.names
    with open(path, "w") as fh:
        fh.write(",".join(names) + "\n")
        for row in result:
            fh.write(",".join(repr(float(v)) for v in row) + "\n")


def index() -> str:
    """The Markdown index of the FMU pages."""
    lines = ["# The pmexo FMUs", "",
             "FMI 2.0 co-simulation FMUs built with pythonfmu by `pmexo build`, one per stage of the",
             "plant, the controller and the scenario sources, and the controller again as a source FMU",
             "in C. Each page gives the equations, the port table (name, causality, unit, range,",
             "meaning, direct dependencies) and a reference result.", ""]
    for name in PAGES:
        lines.append(f"- [{name}]({name}.md): {_summary(name)}")
    return "\n".join(lines) + "\n"


def write_docs(docs_dir: str, fmu_dir: str) -> None:
    os.makedirs(docs_dir, exist_ok=True)
    with open(os.path.join(docs_dir, "README.md"), "w") as fh:
        fh.write(index())
    for name in PAGES:
        with open(os.path.join(docs_dir, f"{name}.md"), "w") as fh:
            fh.write(document(name))
        write_csv(os.path.join(docs_dir, f"{name}_ref.csv"),
                  reference_result(os.path.join(fmu_dir, f"{name}.fmu"), name))


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    docs_dir = argv[0] if argv else os.path.join("docs", "fmus")
    with tempfile.TemporaryDirectory() as tmp:
        build_fmus(tmp)
        write_docs(docs_dir, tmp)
    print(f"wrote {docs_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
