"""Nothing lost, nothing silent: run folders, interrupts, bounded work and faults named
by the FMU that raised them, run as a user runs them (real processes where it matters)."""

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time

import pytest

from orchestration.errors import CosimError, SystemDefinitionError
from orchestration.master import MAX_PLANS, Execution
from orchestration.system import Component, Experiment, System
from pmexo_fmu.engines.cosim import run_cosim
from pmexo_fmu.errors import ScenarioError
from pmexo_fmu.system.scenarios import build

PMEXO = os.path.join(os.path.dirname(sys.executable), "pmexo")


def pmexo(*args, **kw):
    return subprocess.run([PMEXO, *args], capture_output=True, text=True, timeout=300, **kw)


def whole_rows(path):
    lines = open(path).read().splitlines()
    n = len(lines[0].split(","))
    assert all(len(line.split(",")) == n for line in lines[1:])
    assert open(path).read().endswith("\n")
    return len(lines) - 1


def test_a_fault_is_named_by_the_fmu_that_raised_it(fmu_dir):
    """Every instance's messages reach that instance (fmpy's logger is process-wide)."""
    setup = build("gait", {"human": "obstruct", "obstruct_torque_nm": 1e6}, stop_time=5.0)
    with pytest.raises(CosimError) as info:
        run_cosim(setup, str(fmu_dir), build=False)
    e = info.value  # the knee leaves its speed bound (D26) before any other FMU sees it
    assert e.component == "knee" and e.function == "fmi2DoStep" and e.status == "discard"
    assert e.messages and all("KneeLoad 'knee'" in m for m in e.messages)
    assert "knee.dtheta" in str(e) and "at most 100 rad/s" in str(e)


def test_two_runs_into_one_folder_the_second_is_refused(fmu_dir, tmp_path):
    out = tmp_path / "run"
    # long enough (about 5 s) that the second run starts while the first still writes
    first = subprocess.Popen([PMEXO, "run", "gait", "--stop-time", "60", "--out", str(out), "--fmu-dir",
                              str(fmu_dir)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 60
        while not (out / ".pmexo.lock").exists() and time.time() < deadline:
            time.sleep(0.05)
        second = pmexo("run", "gait", "--stop-time", "1", "--out", str(out), "--fmu-dir", str(fmu_dir))
        assert second.returncode == 2
        assert "is being written by another run" in second.stderr and "Traceback" not in second.stderr
    finally:
        stdout, stderr = first.communicate(timeout=120)
    assert first.returncode == 0, stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["stop_time_s"] == 60.0
    assert whole_rows(out / "results.csv") == summary["rows"] == 6001
    # the lock was released with the run: the folder takes a new one (of another stop time: --overwrite)
    assert pmexo("run", "gait", "--stop-time", "1", "--out", str(out), "--fmu-dir", str(fmu_dir),
                 "--overwrite").returncode == 0


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130), (signal.SIGHUP, 129),
                                       (signal.SIGUSR1, 138)])
def test_a_signal_stops_the_run_and_the_folder_says_so(fmu_dir, tmp_path, sig, code):
    out = tmp_path / "run"
    # an earlier, complete run in the same folder, with other parameters
    assert pmexo("run", "gait", "--stop-time", "1", "--set", "lam=9", "--out", str(out), "--fmu-dir",
                 str(fmu_dir)).returncode == 0
    proc = subprocess.Popen([PMEXO, "run", "gait", "--out", str(out), "--fmu-dir", str(fmu_dir), "--overwrite"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while time.time() < deadline:
        s = json.loads((out / "summary.json").read_text()) if (out / "summary.json").exists() else {}
        if s.get("status") == "running" and (out / "results.csv").exists() and \
                (out / "results.csv").stat().st_size > 20000:
            break
        time.sleep(0.05)
    proc.send_signal(sig)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == code, stderr
    assert "Traceback" not in stderr and "interrupted by" in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["error"].startswith(f"interrupted by {sig.name} at t = ")
    assert summary["parameters"]["lam"] == 8.0  # this run's, not the earlier run's
    rows = whole_rows(out / "results.csv")
    assert rows == summary["rows_recorded"] > 0
    assert not (out / "tracking.png").exists()  # the earlier run's figure is gone


def test_a_refused_run_touches_no_file_and_no_figure_clears_a_stale_one(fmu_dir, tmp_path):
    out = tmp_path / "run"
    assert pmexo("run", "gait", "--stop-time", "1", "--out", str(out), "--fmu-dir", str(fmu_dir)).returncode == 0
    before = {f: (out / f).read_bytes() for f in ("results.csv", "summary.json", "tracking.png")}
    bad = pmexo("run", "gait", "--stop-time", "1", "--set", "lam=-1", "--out", str(out), "--fmu-dir", str(fmu_dir))
    assert bad.returncode == 2 and "lam" in bad.stderr
    assert {f: (out / f).read_bytes() for f in before} == before
    assert pmexo("run", "gait", "--stop-time", "1", "--no-figure", "--out", str(out), "--fmu-dir",
                 str(fmu_dir)).returncode == 0
    assert not (out / "tracking.png").exists()


@pytest.mark.parametrize("args, message", [
    (("--stop-time", "1e300"), "more than the limit of 1e+08"),
    (("--stop-time", "2", "--max-ticks", "1000"), "more than the limit of 1e+03"),
    (("--mechanics-step", "1e-9"), "more than the limit of 1e+08"),
    (("--engine", "monolithic", "--stop-time", "1e300"), "more than the limit of 1e+08"),
    (("--out", "/proc/pmexo"), "cannot create the output folder"),
    (("--engine", "monolithic", "--set", "settle_cycles=1000"), "settle_cycles = 1000"),
    (("--set", "supply_kpa=1e5"), "ValveParams.P_s"),
])
def test_bad_runs_end_in_one_line_that_names_what_to_change(fmu_dir, tmp_path, args, message):
    fmus = () if "monolithic" in args else ("--fmu-dir", str(fmu_dir))  # the monolithic engine uses none
    r = pmexo("run", "compliance" if "settle_cycles=1000" in args else "gait", *fmus,
              *(() if "--out" in args else ("--out", str(tmp_path / "x"))), *args)
    assert r.returncode == 2, r.stderr
    assert message in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "x").exists()


def test_garbage_is_a_failure_in_the_monolithic_engine_too(tmp_path):
    # lam=1e308 is refused before the run now (the controller's Nyquist frequency); a push of
    # 1e308 N m is finite input that the scenario takes, and the plant's state cannot: the knee,
    # which the push drives, is named as it leaves its bounds (D26), within the integrator's step
    # where it does, not the valve or the pressures that would overflow after it
    r = pmexo("run", "gait", "--engine", "monolithic", "--set", "human=obstruct", "--set", "obstruct_torque_nm=1e308",
              "--stop-time", "4", "--out", str(tmp_path / "m"))
    assert r.returncode == 1, r.stderr
    assert re.search(r"run failed: knee\.dtheta = -\S+e\+30\d at t = 3\.0005 s: the knee's speed must be at most "
                     r"100 rad/s", r.stderr), r.stderr
    assert json.loads((tmp_path / "m" / "summary.json").read_text())["status"] == "failed"


def test_a_step_pattern_with_a_huge_least_common_multiple_is_refused_at_once(probe_fmu):
    """Checked before a plan is made, in a process that could not even hold the plans."""
    code = f"""
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, (1 << 30, 1 << 30))
from orchestration.master import Execution
from orchestration.system import Component, Experiment, System
s = System("lcm", [Component("a", {probe_fmu!r}, 0.997), Component("b", {probe_fmu!r}, 0.991)], [],
           Experiment(0.0, 988.027, 0.001))
try:
    Execution(s)
except Exception as exc:
    print(type(exc).__name__, exc)
"""
    # refused before any plan: the process could not hold them in its 1 GiB (the timeout only guards a hang)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert "SystemDefinitionError" in r.stdout and f"more than {MAX_PLANS} plans" in r.stdout, r.stderr


def test_the_step_pattern_bound_counts_the_least_common_multiple(probe_fmu):
    ok = System("ok", [Component("a", probe_fmu, 0.01), Component("b", probe_fmu, 0.025)], [],
                Experiment(0.0, 1.0, 0.005))
    Execution.check(ok)
    with pytest.raises(SystemDefinitionError, match="least common multiple"):
        Execution.check(System("bad", [Component("a", probe_fmu, 0.997), Component("b", probe_fmu, 0.991)], [],
                               Experiment(0.0, 988.027, 0.001)))


def test_settling_that_leaves_nothing_to_measure_is_refused():
    with pytest.raises(ScenarioError, match="settle_cycles = 1000"):
        build("compliance", {"settle_cycles": 1000})
    assert build("gait", stop_time=0.2).metrics_start == 0.0  # a short run without settling is measured whole


@pytest.mark.parametrize("args, message", [
    (("converge", "gait", "--window", "50:60"), "--window 50:60 s is not inside the run"),
    (("sweep", "compliance", "--grid", "p0_kpa=180", "--scheduler", "nonsense"),
     "cannot reach the Dask scheduler 'nonsense'"),
])
def test_study_options_that_cannot_work_are_refused_in_one_line(fmu_dir, tmp_path, args, message):
    r = pmexo(*args, "--fmu-dir", str(fmu_dir), "--out", str(tmp_path / "s"))
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_an_interrupted_sweep_keeps_the_runs_that_finished(fmu_dir, tmp_path):
    import glob
    import tempfile

    out = tmp_path / "sweep"
    before = set(glob.glob(os.path.join(tempfile.gettempdir(), "pmexo_*")))
    proc = subprocess.Popen([PMEXO, "sweep", "compliance", "--grid", "p0_kpa=180,200,220,240,260,280,300,320",
                             "--set", "cycles=1", "--set", "settle_cycles=0", "--jobs", "1", "--out", str(out),
                             "--fmu-dir", str(fmu_dir)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120

    def worker_folders():
        return [d for d in set(glob.glob(os.path.join(tempfile.gettempdir(), "cosim_fmus_*"))) - before
                if os.path.basename(d).split("_")[2] != str(proc.pid)]

    while time.time() < deadline:  # two runs done, and a worker busy with the next one
        if (out / "sweep.csv").exists() and len((out / "sweep.csv").read_text().splitlines()) >= 3 \
                and worker_folders():
            break
        time.sleep(0.02)
    assert worker_folders()
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    kept = json.loads((out / "sweep.json").read_text())
    assert 2 <= len(kept) < 8 and all(k["status"] == "ok" for k in kept)
    assert whole_rows(out / "sweep.csv") == len(kept)
    # the killed workers' private folders went with them
    after = set(glob.glob(os.path.join(tempfile.gettempdir(), "pmexo_*")))
    for d in after - before:
        pid = os.path.basename(d).split("_")[2]
        if pid.isdigit():  # a private folder (pmexo_KIND_PID_*), not another process's build folder
            os.kill(int(pid), 0)  # raises if a folder of a dead process was left


def test_the_private_folders_of_a_killed_process_are_removed_at_the_next_start(tmp_path):
    import tempfile

    from orchestration.fmi import private_tempdir

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    left = tempfile.mkdtemp(prefix=f"cosim_fmus_{dead.pid}_")
    recent = tempfile.mkdtemp(prefix=f"cosim_fmus_{dead.pid}_")
    open(os.path.join(left, "KneeLoad.fmu"), "w").close()
    os.utime(left, (time.time() - 7200, time.time() - 7200))  # left two hours ago
    mine = private_tempdir()
    assert not os.path.exists(left) and os.path.isdir(mine)
    assert os.path.isdir(recent)  # an hour's grace: the number may be a live process of another namespace
    os.rmdir(recent)
    assert os.path.basename(mine).startswith(f"cosim_fmus_{os.getpid()}_")
    os.rmdir(mine)


def test_two_processes_cleaning_the_same_dead_folder_do_not_fail(monkeypatch):
    """Two workers starting at once both find a dead process's folder; the one that looks
    second finds it gone. That is no error (it failed a Dask sweep's run before)."""
    import tempfile

    from orchestration import fmi

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    left = tempfile.mkdtemp(prefix=f"cosim_shipped_{dead.pid}_")
    real_getmtime = os.path.getmtime

    def removed_meanwhile(path):
        if path == left:
            os.rmdir(left)  # the other process got there first
        return real_getmtime(path)

    monkeypatch.setattr(fmi.os.path, "getmtime", removed_meanwhile)
    mine = fmi.private_tempdir("shipped")
    assert os.path.isdir(mine) and not os.path.exists(left)
    os.rmdir(mine)


def test_a_full_disk_keeps_whole_rows_and_says_so(tmp_path):
    disk = tmp_path / "small"
    disk.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=300k", "tmpfs", str(disk)],
                      capture_output=True).returncode != 0:
        pytest.skip("cannot mount a small tmpfs here")
    try:
        r = pmexo("run", "gait", "--engine", "monolithic", "--out", str(disk / "run"))
        assert r.returncode == 2 and "No space left on device" in r.stderr and "whole rows" in r.stderr
        assert "Traceback" not in r.stderr
        rows = whole_rows(disk / "run" / "results.csv")
        summary = json.loads((disk / "run" / "summary.json").read_text())
        assert summary["status"] == "failed" and summary["rows_recorded"] == rows > 0
        assert "No space left on device" in summary["error"]
    finally:
        subprocess.run(["umount", str(disk)], capture_output=True)


def test_a_recording_too_large_for_memory_is_refused_before_it_starts(probe_fmu, monkeypatch):
    from orchestration.errors import OrchestrationError
    from orchestration.run import run_system

    s = System("long", [Component("a", probe_fmu, 1e-3)], [], Experiment(0.0, 5e4, 1e-3))
    with monkeypatch.context() as m:  # before it starts: no FMU is instantiated, no tick run
        m.setattr(Execution, "_instantiate", lambda self: pytest.fail("instantiated before the refusal"))
        with pytest.raises(OrchestrationError, match="GiB in memory is more than the limit of 1 GiB"):
            run_system(s)
    run_system(System("short", [Component("a", probe_fmu, 1e-3)], [], Experiment(0.0, 0.01, 1e-3)))


def test_a_signal_to_a_command_that_never_checks_still_ends_it_as_interrupted():
    from pmexo_fmu.runs.folders import Interrupted, StopRequest

    with pytest.raises(Interrupted) as info:
        with StopRequest():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.01)
    assert info.value.exit_code == 143
    with pytest.raises(Interrupted):  # a second signal stops at once
        with StopRequest():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.01)
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1)
            pytest.fail("the second signal did not stop")


def test_an_unreported_error_still_marks_the_summary(tmp_path):
    from pmexo_fmu.runs.folders import RunFolder

    with pytest.raises(RuntimeError):
        with RunFolder(str(tmp_path / "r"), {"scenario": "x"}):
            raise RuntimeError("figure could not be drawn")
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert s["status"] == "failed" and s["error"] == "figure could not be drawn"


def test_setting_an_output_is_refused(fmu_dir):
    from helpers import InProcess

    from pmexo_fmu.components.sensors.slave import Sensors

    s = InProcess(Sensors)
    vr = s.by_name["theta_meas"].value_reference
    s.slave.set_real([vr], [2.5])
    assert s.get("theta_meas") == 0.0
    assert any("'theta_meas' is an output: it cannot be set" in m for m in s.messages)


def test_a_signal_during_an_ssp_extraction_stops_it_at_once_and_writes_nothing(fmu_dir, tmp_path, monkeypatch):
    """No FMU is instantiated while an SSP is extracted and checked: a stop signal ends the
    command at once (not after the extraction, parsing and checks, which for a large archive
    take seconds), and no run folder is made."""
    import orchestration.ssp as ossp
    from pmexo_fmu.interfaces.cli import main
    from pmexo_fmu.engines.cosim import scenario_system

    ssp = ossp.export_ssp(scenario_system(build("gait", {}, 1.0), str(fmu_dir)), tmp_path / "gait.ssp")
    copied = []
    real = ossp._copy_at_most

    def copy_and_signal(src, out, size):
        copied.append(size)
        real(src, out, size)
        if len(copied) == 1:
            os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr(ossp, "_copy_at_most", copy_and_signal)
    out = tmp_path / "run"
    assert main(["run", "--ssp", str(ssp), "--out", str(out)]) == 143
    assert len(copied) == 1  # the next member was never extracted
    assert not out.exists()


def test_an_ignored_hangup_stays_ignored(fmu_dir, tmp_path):
    """Under nohup (SIGHUP ignored), the terminal going away does not stop a run."""
    out = tmp_path / "run"
    proc = subprocess.Popen([PMEXO, "run", "gait", "--stop-time", "3", "--out", str(out), "--fmu-dir", str(fmu_dir),
                             "--no-figure"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGHUP, signal.SIG_IGN))
    deadline = time.time() + 60
    while time.time() < deadline and not (out / "results.csv").exists():
        time.sleep(0.05)
    proc.send_signal(signal.SIGHUP)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0, stderr
    assert json.loads((out / "summary.json").read_text())["status"] == "ok"


def test_ctrl_c_while_the_command_line_interface_is_imported_ends_without_a_traceback(monkeypatch, capsys):
    """The ``pmexo`` entry point imports the CLI (a tenth of a second) where Ctrl-C is answered."""
    from pmexo_fmu.interfaces import entry

    class Interrupting:
        def find_spec(self, name, path=None, target=None):
            if name == "pmexo_fmu.interfaces.cli":
                raise KeyboardInterrupt
            return None

    monkeypatch.delitem(sys.modules, "pmexo_fmu.interfaces.cli", raising=False)
    monkeypatch.setattr(sys, "meta_path", [Interrupting()] + sys.meta_path)
    assert entry.main() == 130
    assert capsys.readouterr().err.strip() == "pmexo: interrupted"


def test_a_stop_signal_during_a_dask_sweep_is_heard_at_once_and_cancels_what_is_pending(fmu_dir):
    """The Dask batch looks at the stop signals every fifth of a second, not only when a run
    comes back: after the first of three runs a SIGTERM ends the batch, and the cluster is left
    with no task of it."""
    distributed = pytest.importorskip("distributed")
    from pmexo_fmu.runs.folders import Interrupted, StopRequest
    from pmexo_fmu.studies.sweep import Task, run_batch

    tasks = [Task(f"lam{v}", "gait", {"lam": float(v)}, stop_time=2.0 if v == 6 else 20.0) for v in (6, 7, 8)]
    seen = []

    def progress(outcome, done, total):
        seen.append(outcome.name)
        os.kill(os.getpid(), signal.SIGTERM)

    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as c, \
            distributed.Client(c) as client:
        t0 = time.perf_counter()
        with pytest.raises(Interrupted):
            with StopRequest():
                run_batch(tasks, fmu_dir=str(fmu_dir), progress=progress, client=client)
        assert seen == ["lam6"]  # the two 20 s runs were not waited for
        def left():  # the batch's runs the scheduler still holds (lam6's result stays with its future)
            return client.run_on_scheduler(lambda dask_scheduler: sorted(
                k.split("-")[1] for k in dask_scheduler.tasks if str(k).startswith("pmexo-")))

        deadline = time.time() + 10
        while time.time() < deadline and left() != ["lam6"]:
            time.sleep(0.1)
        assert left() == ["lam6"]  # the two others cancelled, not left running on the cluster


def test_a_scheduler_address_that_is_not_dask_is_refused_after_the_connect_timeout(monkeypatch, tmp_path):
    """A server that accepts the connection and never speaks Dask's protocol (here: one that
    says nothing) is named after CONNECT_TIMEOUT, not waited for as long as it stays open."""
    import socket
    import threading

    import pmexo_fmu.studies.sweep as sw
    from pmexo_fmu.errors import PmexoError

    pytest.importorskip("distributed")
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    held = []
    threading.Thread(target=lambda: held.append(server.accept()), daemon=True).start()
    monkeypatch.setattr(sw, "CONNECT_TIMEOUT", 1.0)
    address = f"tcp://127.0.0.1:{server.getsockname()[1]}"
    tasks = [sw.Task("a", "gait", {}, stop_time=0.1, engine="monolithic")]
    with pytest.raises(PmexoError, match=rf"the Dask scheduler '{address}' did not answer within 1 s"):
        sw.run_batch(tasks, scheduler=address)
    server.close()



def test_a_scheduler_address_that_answers_http_is_refused_by_name(monkeypatch):
    """A server that answers in another protocol (a web proxy's "HTTP/1.1 ..."): distributed reads
    those bytes as a frame length and asks for exabytes (a MemoryError). The batch refuses the
    address by name instead."""
    import socket
    import threading

    import pmexo_fmu.studies.sweep as sw
    from pmexo_fmu.errors import PmexoError

    pytest.importorskip("distributed")
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()

    def answer():
        while True:
            try:
                conn, _ = server.accept()
                conn.sendall(b"HTTP/1.1 403 Forbidden\r\nContent-Length: 0\r\n\r\n")
            except OSError:
                return

    threading.Thread(target=answer, daemon=True).start()
    monkeypatch.setattr(sw, "CONNECT_TIMEOUT", 20.0)
    address = f"tcp://127.0.0.1:{server.getsockname()[1]}"
    tasks = [sw.Task("a", "gait", {}, stop_time=0.1, engine="monolithic")]
    with pytest.raises(PmexoError, match=rf"the server at '{address}' does not answer as a Dask scheduler "
                                         r"\(MemoryError: .*\(give --scheduler"):
        sw.run_batch(tasks, scheduler=address)
    server.close()

def _interrupted_at_the_first(monkeypatch, module, name):
    """Wrap ``module.name`` to count its calls and send SIGTERM to this process in the first; return the counter."""
    calls = []
    real = getattr(module, name)

    def wrapped(*a, **k):
        calls.append(name)
        if len(calls) == 1:
            os.kill(os.getpid(), signal.SIGTERM)
        return real(*a, **k)

    monkeypatch.setattr(module, name, wrapped)
    return calls


def test_a_convergence_study_stops_inside_its_first_run(fmu_dir, tmp_path, monkeypatch):
    """Every run of the study hears a stop signal at its next controller sample: the study ends in
    its first run (the monolithic reference), not after the whole study."""
    import pmexo_fmu.studies.converge as cv
    from pmexo_fmu.runs.folders import Interrupted, StopRequest

    calls = _interrupted_at_the_first(monkeypatch, cv, "run_monolithic")
    cosim = _interrupted_at_the_first(monkeypatch, cv, "run_cosim")
    with pytest.raises(Interrupted):
        with StopRequest():
            cv.run_study("gait", str(tmp_path / "cv"), stop_time=2.0, steps=(1e-3, 2e-3), fmu_dir=str(fmu_dir))
    assert calls == ["run_monolithic"] and cosim == []
    assert json.loads((tmp_path / "cv" / "study.json").read_text())["status"] == "interrupted"


def test_a_cross_check_stops_inside_libcosims_run(fmu_dir, tmp_path, monkeypatch):
    """libcosim runs in slices, with the stop signals looked at between two: the cross-check ends
    inside libcosim's run, before this master's runs."""
    pytest.importorskip("libcosimpy")
    import pmexo_fmu.studies.crosscheck as cc
    from pmexo_fmu.runs.folders import Interrupted, StopRequest

    ran = []
    real_system = cc.run_system
    monkeypatch.setattr(cc, "run_system", lambda *a, **k: (ran.append("master"), real_system(*a, **k))[1])
    from libcosimpy.CosimExecution import CosimExecution

    targets = []
    real_until = CosimExecution.simulate_until

    def until(self, t):
        targets.append(t)
        os.kill(os.getpid(), signal.SIGTERM)
        return real_until(self, t)

    monkeypatch.setattr(CosimExecution, "simulate_until", until)
    with pytest.raises(Interrupted):
        with StopRequest():
            cc.crosscheck("gait", str(tmp_path / "cc"), stop_time=2.0, fmu_dir=str(fmu_dir))
    assert len(targets) == 1 and targets[0] < 2e9 and ran == []  # libcosim stopped within its 2 s run


def test_a_build_stops_at_once_and_leaves_no_partial_file(tmp_path, monkeypatch):
    """pmexo build loads no FMU: a stop signal ends it at once, with the FMUs built so far whole
    and no partial file beside them."""
    import pmexo_fmu.build.fmu_build as fb
    from pmexo_fmu.interfaces.cli import main

    calls = _interrupted_at_the_first(monkeypatch, fb.os, "replace")  # the first FMU's file written, not renamed
    out = tmp_path / "fmus"
    assert main(["build", "--out", str(out), "-q"]) == 143
    assert calls == ["replace"]  # the second FMU was never started
    assert sorted(p.name for p in out.iterdir()) == []  # and the first's partial file is gone


def test_a_stop_signal_ends_a_run_that_an_fmu_call_holds(probe_fmu, tmp_path):
    """An FMU whose step never returns: SIGTERM still ends the run soon after the watchdog's
    grace, with summary.json saying interrupted and naming the call that held it."""
    import signal
    import time as _time

    from orchestration import ssp as ossp
    from orchestration.system import Component, Experiment, System
    from pmexo_fmu.runs.folders import STUCK_AFTER_S

    system = System("stuck", [Component("probe", probe_fmu, 0.01, parameters={"hang_at": 0.05})], [],
                    Experiment(0.0, 10.0, 0.01))
    path = ossp.export_ssp(system, tmp_path / "stuck.ssp")
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "pmexo_fmu.interfaces.cli", "run", "--ssp", str(path), "--out", str(out),
                             "--no-figure", "-q"], stderr=subprocess.PIPE, text=True)
    try:
        deadline = _time.monotonic() + 60
        while _time.monotonic() < deadline and not (out / "results.csv").exists():
            _time.sleep(0.1)
        _time.sleep(1.0)  # the probe is past t = 0.05 s and spinning in its step
        assert proc.poll() is None
        sent = _time.monotonic()
        proc.send_signal(signal.SIGTERM)
        err = proc.communicate(timeout=STUCK_AFTER_S + 30)[1]
        took = _time.monotonic() - sent
    finally:
        proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert took >= STUCK_AFTER_S - 0.5  # the run had its grace to stop at a check first
    assert "probe: fmi2DoStep at t = 0.05 s had not returned" in err, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert summary["error"].startswith("interrupted by SIGTERM") and "probe: fmi2DoStep at t = 0.05 s" in summary["error"]
    assert summary["rows_recorded"] >= 5  # what was recorded before is kept


def test_a_second_ctrl_c_while_the_extraction_folders_go_is_ignored(fmu_dir, tmp_path):
    """At exit the FMUs' extraction folders are removed; a Ctrl-C in the middle neither stops the
    removal (no folder left) nor prints a traceback."""
    code = (
        "import shutil, sys, time\n"
        "import orchestration.fmi as f\n"
        "f.unzipped(sys.argv[1])\n"
        "real = shutil.rmtree\n"
        "def slow(p, **k):\n"
        "    print('cleaning', flush=True); time.sleep(1.0); real(p, **k)\n"
        "f.shutil.rmtree = slow\n"
        "print(f._ROOT[0], flush=True)\n")
    proc = subprocess.Popen([sys.executable, "-c", code, str(fmu_dir / "KneeLoad.fmu")], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    root = proc.stdout.readline().strip()
    assert proc.stdout.readline().strip() == "cleaning"
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert root and not os.path.exists(root)


def test_an_fmu_whose_model_exits_the_interpreter_fails_the_run_by_name(probe_fmu, tmp_path):
    """A model that raises SystemExit inside its step: the run fails naming the component, the call,
    the time and the exit, with what was recorded kept; the host process goes on."""
    from orchestration import ssp as ossp
    from orchestration.system import Component, Experiment, System

    system = System("exits", [Component("probe", probe_fmu, 0.01, parameters={"exit_at": 0.05})], [],
                    Experiment(0.0, 1.0, 0.01))
    path = ossp.export_ssp(system, tmp_path / "exits.ssp")
    r = pmexo("run", "--ssp", str(path), "--out", str(tmp_path / "run"), "--no-figure", "-q")
    assert r.returncode == 1, r.stderr
    assert re.search(r"probe: fmi2DoStep at t = 0\.05 s returned fatal: .*SystemExit\(7\)", r.stderr, re.S), r.stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "failed" and "SystemExit(7)" in summary["error"] and summary["rows_recorded"] >= 5


def test_a_dask_cluster_that_loses_every_worker_fails_what_is_pending_by_name(fmu_dir, monkeypatch):
    """The only worker dies after the first run: the batch does not wait for ever, it fails the runs
    still pending saying why, and keeps the one that came back."""
    distributed = pytest.importorskip("distributed")
    import pmexo_fmu.studies.sweep as sw

    monkeypatch.setattr(sw, "WORKER_CHECK_S", 0.2)
    monkeypatch.setattr(sw, "NO_WORKER_S", 1.0)
    tasks = [sw.Task(f"lam{v}", "gait", {"lam": float(v)}, stop_time=2.0 if v == 6 else 60.0) for v in (6, 7, 8)]
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as c, \
            distributed.Client(c) as client:
        def progress(outcome, done, total):
            if done == 1:
                c.scale(0)  # the cluster's one worker goes, with the runs it holds

        outcomes = sw.run_batch(tasks, fmu_dir=str(fmu_dir), progress=progress, client=client)
    assert [o.status for o in outcomes] == ["ok", "failed", "failed"]
    # the scheduler forgets the runs its last worker held (or, where it keeps them, none runs for 1 s)
    assert all(o.error.startswith("lost on the Dask cluster: FuturesCancelledError") or
               o.error == "the Dask cluster has had no worker for 1 s: run not done" for o in outcomes[1:]), outcomes


def test_a_dask_scheduler_lost_mid_batch_fails_what_is_pending_by_name(fmu_dir, monkeypatch):
    """The scheduler's connection drops while runs are pending: each pending run fails naming the
    loss, and the batch returns (a sweep then writes sweep.json) instead of a traceback."""
    distributed = pytest.importorskip("distributed")
    import pmexo_fmu.studies.sweep as sw

    real = distributed.wait
    calls = []

    def wait(*a, **k):
        calls.append(1)
        if len(calls) > 3:
            raise OSError("Timed out trying to connect to tcp://127.0.0.1:1")
        return real(*a, **k)

    monkeypatch.setattr(distributed, "wait", wait)
    tasks = [sw.Task(f"lam{v}", "gait", {"lam": float(v)}, stop_time=60.0) for v in (7, 8)]
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as c, \
            distributed.Client(c) as client:
        outcomes = sw.run_batch(tasks, fmu_dir=str(fmu_dir), client=client)
    assert [o.status for o in outcomes] == ["failed", "failed"]
    assert all(o.error.startswith("lost on the Dask cluster: OSError: Timed out") for o in outcomes)
