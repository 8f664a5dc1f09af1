"""Per-FMU documentation: equations, port table and a reference result (the equations and the
reference input from each stage's row of :data:`pmexo_fmu.system.loop.LOOP`).

``python -m pmexo_fmu.docgen.fmu_pages [ROOT]`` builds the FMUs into a temporary
folder, runs each on its reference input with fmpy, and writes each FMU's page and reference
result into its own folder, ``pmexo_fmu/components/<fmu>/<Name>.md`` and ``<Name>_ref.csv``,
and the index of the pages, ``docs/fmus/README.md`` (under ``ROOT``, by default the checkout).
The test suite checks that the committed files match the code.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

import numpy as np
from fmpy import simulate_fmu

from pmexo_fmu.build.fmu_build import snake_name
from pmexo_fmu.build.fmu_set import NATIVE_FMUS, build_fmus
from pmexo_fmu.components import FMU_CLASSES, fmu_class
from pmexo_fmu.system.loop import LOOP, Page, Stage

PAGES = (*FMU_CLASSES, *NATIVE_FMUS)
"""Every FMU with a page."""
ROOT = Path(__file__).resolve().parents[2]
"""The checkout: the pages live in the FMUs' folders, the index in docs/fmus."""
INDEX = Path("docs") / "fmus" / "README.md"


def folder(name: str) -> Path:
    """An FMU's folder, relative to the checkout: ``pmexo_fmu/components/<snake_name>``."""
    return Path("pmexo_fmu") / "components" / snake_name(name)


def page_path(name: str) -> Path:
    return folder(name) / f"{name}.md"


def csv_path(name: str) -> Path:
    return folder(name) / f"{name}_ref.csv"


def _stage_of(name: str) -> Stage:
    for st in LOOP:
        if name in st.models:
            return st
    raise KeyError(f"no stage of the loop names the FMU {name!r}")


def page(name: str) -> Page:
    """The FMU page data of a model: its stage's row in :data:`pmexo_fmu.system.loop.LOOP` (every model a
    row names fills the same role, so shares its equations and reference run)."""
    st = _stage_of(name)
    if st.page is None:
        raise KeyError(f"the stage {st.instance!r} of the FMU {name!r} has no page")
    return st.page


NATIVE = {
    "SlidingModeControllerC": """\
The sliding-mode controller of [SlidingModeController](SlidingModeController.md) in C (C99, no
dependency beyond libm, no Python): the same law, both sliding surfaces, both acceleration
readings, the three saturation readings, the 100 Hz sampling with zero-order hold and its
warning of a communication step that does not divide the period, and the same answers to bad
input (the same messages, a discard at the next step). Its ports, value references, units,
ranges, start values and default experiment are those of the Python FMU, generated from the
same declarations (`pmexo_fmu/build/c_controller.py`); the test suite compares the two model
descriptions port by port and the two FMUs' outputs on recorded inputs (equal to 1e-9
relative at every sample), and the closed loop of 30 s of `gait` with either (equal to 1e-6°
RMS). Chosen in a scenario with `--set controller=c`.

It carries:

- `sources/` (listed in the model description's `<SourceFiles>`): `smc_fmu.c` (the FMI
  functions), `smc_law.c` (the law), `smc_law.h`, `pmexo_fmi2.h` (the FMI 2.0 types),
  `pmexo_fmi2_common.h` (what it shares with the project's other C FMU: the registry of live
  instances, the status functions and the unsupported capabilities) and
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
    """The slave class whose declarations (ports, parameters) an FMU has: its row's default model's
    (a C FMU takes the Python FMU's)."""
    return fmu_class(_stage_of(name).model)


def _summary(name: str) -> str:
    if name in NATIVE:
        return ("The MIMO sliding-mode controller (eq 31-51) in C with no Python: the same law, ports and "
                "parameters as SlidingModeController.")
    return " ".join((fmu_class(name).__doc__ or "").split("\n\n")[0].split())


def reference_result(fmu_path: str, name: str) -> np.ndarray:
    """Run an FMU on its reference input with fmpy and return the recorded outputs."""
    spec = page(name).reference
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
    spec = page(name).reference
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

{page(name).equations}

## Ports

{port_table(name)}

## Reference result

[`{name}_ref.csv`]({name}_ref.csv): fmpy's `simulate_fmu` to {spec['stop']:g} s with
communication step {spec['step']:g} s, parameters {starts}, inputs {inputs} as defined in
its stage's row of `LOOP` in `pmexo_fmu/system/loop.py`. The test suite re-runs it on every build.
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
        lines.append(f"- [{name}](../../{page_path(name).as_posix()}): {_summary(name)}")
    lines.append("- [Delay](../../pmexo_fmu/components/delay/Delay.md): a transport delay with jitter, sample-and-hold "
                 "and packet loss on N channels, in C, for any connection of any master (`python -m "
                 "pmexo_fmu.docgen.delay_page` writes its page)")
    return "\n".join(lines) + "\n"


def write_docs(root: str | os.PathLike, fmu_dir: str) -> None:
    root = Path(root)
    (root / INDEX).parent.mkdir(parents=True, exist_ok=True)
    (root / INDEX).write_text(index())
    for name in PAGES:
        (root / folder(name)).mkdir(parents=True, exist_ok=True)
        (root / page_path(name)).write_text(document(name))
        write_csv(str(root / csv_path(name)), reference_result(os.path.join(fmu_dir, f"{name}.fmu"), name))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pmexo_fmu.docgen.fmu_pages",
                                 description="Build the FMUs and write their pages and reference results.")
    ap.add_argument("root", nargs="?", default=str(ROOT),
                    help="the checkout to write the pages into (default: this one): each page into its FMU's "
                         "folder, the index into docs/fmus/README.md")
    root = ap.parse_args(argv).root
    with tempfile.TemporaryDirectory() as tmp:
        build_fmus(tmp)
        write_docs(root, tmp)
    print(f"wrote the pages into {root}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
