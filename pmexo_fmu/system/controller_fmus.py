"""Which FMU is the closed loop's controller: the scenario parameter ``controller``.

``python`` (the default): ``SlidingModeController``, the pythonfmu FMU; ``c``:
``SlidingModeControllerC``, the same law in C with no Python (:mod:`pmexo_fmu.build.c_controller`,
components/sliding_mode_controller_c/SlidingModeControllerC.md). Both have the same ports, parameters and value
references, so the system's wiring and parameter values are the same for either. The
monolithic engine runs the Python law itself and refuses ``c``; where it is the reference a
co-simulation is judged against (``pmexo crosscheck``, ``pmexo converge``), it runs the Python
law for either (:func:`reference_setup`), which the C controller equals.

Standard library only.
"""

from __future__ import annotations

from dataclasses import replace

from pmexo_fmu.errors import ScenarioError

CONTROLLER_FMUS = {"python": "SlidingModeController", "c": "SlidingModeControllerC"}
"""Value of the scenario parameter ``controller`` -> the FMU model that implements it."""
DEFAULT = "python"


def controller_choice(setup) -> str:
    return setup.values.get("controller", DEFAULT)


def controller_fmu(setup) -> str:
    """The FMU model of a scenario's controller."""
    return CONTROLLER_FMUS[controller_choice(setup)]


def refuse_in_monolithic(setup) -> None:
    """The monolithic engine has no FMUs: a controller other than its own Python law is refused."""
    choice = controller_choice(setup)
    if choice != DEFAULT:
        raise ScenarioError(
            f"scenario {setup.name!r}: controller = {choice!r} selects an FMU ({CONTROLLER_FMUS[choice]}), which only "
            f"the co-simulation engine runs; the monolithic engine integrates the Python law itself (use --engine "
            f"cosim, or controller={DEFAULT})")


def reference_setup(setup):
    """The setup the monolithic engine runs as the reference of a co-simulation of ``setup``:
    the same, with the Python law as its controller (the C controller's equal:
    tests/test_c_controller.py, tests/test_c_host.py)."""
    if controller_choice(setup) == DEFAULT:
        return setup
    return replace(setup, values={**setup.values, "controller": DEFAULT})
