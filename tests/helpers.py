"""Test helpers: drive a pmexo slave class in-process, as a host would through FMI."""

from __future__ import annotations


class InProcess:
    """A slave class instantiated in this process, driven by variable name.

    ``params`` are set before initialization, as a master would.
    """

    def __init__(self, cls, start_time: float = 0.0, **params):
        self.slave = cls(instance_name="under_test")
        self.by_name = {v.name: v for v in self.slave.vars.values()}
        self.set(**params)
        self.slave.setup_experiment(start_time)
        self.slave.enter_initialization_mode()
        self.slave.exit_initialization_mode()
        self.time = start_time

    def set(self, **values) -> None:
        for name, value in values.items():
            self.by_name[name].setter(value)

    def get(self, *names):
        vals = [self.by_name[n].getter() for n in names]
        return vals[0] if len(vals) == 1 else vals

    def step(self, h: float) -> bool:
        ok = self.slave.do_step(self.time, h)
        if ok:
            self.time += h
        return ok

    @property
    def messages(self) -> list[str]:
        return [m.msg for m in self.slave.log_queue]


def run_or_die(task, fmu_dir=None, fmu_bundle=None):
    """A batch runner for tests: a task named ``die*`` kills its worker process."""
    import os

    from pmexo_fmu.sweep import run_task

    if task.name.startswith("die"):
        os._exit(13)
    return run_task(task, fmu_dir, fmu_bundle)
