"""pmexo-fmu: FMI co-simulation of a pneumatic-muscle knee exoskeleton and its MIMO
sliding-mode controller.

The pure model (``pmexo_fmu.components``) needs only the Python standard library, so
that it can travel inside FMUs; importing this package imports nothing else. The
Python API (:mod:`pmexo_fmu.interfaces.api`: ``run``, ``run_ssp``, ``load``, ``compare``,
``scenarios``, ``Result``) is imported on first use::

    import pmexo_fmu as pm
    r = pm.run("gait", stop_time=5)
"""

import sys as _sys
import types as _types

__version__ = "0.1.0"

_API = {"run": "interfaces.api", "run_ssp": "interfaces.api", "load": "interfaces.api", "scenarios": "interfaces.api",
        "Result": "interfaces.api", "default_fmu_dir": "interfaces.api", "compare": "interfaces.api",
        "build_fmus": "build.fmu_set"}


def __getattr__(name):
    # The API needs numpy and matplotlib; the FMUs carry this package without them.
    if name in _API:
        import importlib

        return getattr(importlib.import_module(f".{_API[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(_API))


class _Package(_types.ModuleType):
    """The package, whose API functions are never replaced by a submodule of the same
    name: importing ``pmexo_fmu.runs.compare`` or ``pmexo_fmu.system.scenarios`` would otherwise bind
    the module to ``pmexo_fmu.runs.compare``, and ``pm.compare([...])`` would call a module.
    The submodules stay importable by name (``from pmexo_fmu.system.scenarios import SCENARIOS``)."""

    def __setattr__(self, name, value):
        if name in _API and isinstance(value, _types.ModuleType):
            return
        super().__setattr__(name, value)


_sys.modules[__name__].__class__ = _Package
