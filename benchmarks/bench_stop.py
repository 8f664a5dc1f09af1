"""How fast each ``pmexo`` command stops on a signal: the time from the signal to its
``pmexo: interrupted`` message, and to the end of its process.

Run: ``python benchmarks/bench_stop.py`` (``--signal SIGTERM``, ``--delay SECONDS``). Each
case starts a real ``pmexo`` process in a fresh folder, waits ``--delay`` s (the command is
then importing, building, extracting or running, depending on the case), sends the signal
and reads its stderr as it comes. The FMUs are built once, into the folder's ``fmus``, and an
SSP exported from them; a large SSP (a 300 MB member of random bytes) is made for the
extraction case. The time after the message is the interpreter's shutdown with what the
command loaded. Not a test: nothing here gates CI.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
import zipfile

PMEXO = [sys.executable, "-m", "pmexo_fmu.interfaces.cli"]


def stop_times(argv: list[str], cwd: str, sig: int, delay: float) -> tuple[float | None, float | None, int]:
    """(seconds from the signal to the message (None: no message), to the exit (None: the command
    had ended before the signal, so nothing was measured), exit status)."""
    proc = subprocess.Popen(PMEXO + argv, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    sent: list[float] = []
    said: list[float] = []

    def read():
        for line in proc.stderr:
            if sent and not said and "interrupted" in line:
                said.append(time.perf_counter() - sent[0])

    reader = threading.Thread(target=read)
    reader.start()
    time.sleep(delay)
    if proc.poll() is not None:  # done already: a faster machine than the delay was chosen for
        reader.join()
        return None, None, proc.returncode
    sent.append(time.perf_counter())
    proc.send_signal(sig)
    proc.wait()
    ended = time.perf_counter() - sent[0]
    reader.join()
    return (said[0] if said else None), ended, proc.returncode


def _large_ssp(src: str, dest: str, megabytes: int) -> None:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for name in zin.namelist():
            zout.writestr(name, zin.read(name))
        with zout.open("resources/blob.bin", "w", force_zip64=True) as out:
            block = os.urandom(1 << 20)
            for i in range(megabytes):
                out.write(block[i % 7:] + block[:i % 7])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--signal", default="SIGINT", choices=("SIGINT", "SIGTERM", "SIGHUP"))
    ap.add_argument("--delay", type=float, default=1.0, help="seconds from the start to the signal")
    ap.add_argument("--json", help="also write each command's times (s from the signal) to this file (docs/cli.md "
                                   "cites it through python -m pmexo_fmu.docgen.figures)")
    args = ap.parse_args()
    sig = getattr(signal, args.signal)
    # a signal this benchmark was started with ignored (a job started with & in a shell without job
    # control ignores SIGINT) would be ignored by every command it starts: deliver it to them
    if signal.getsignal(sig) is signal.SIG_IGN:
        signal.signal(sig, signal.default_int_handler if sig == signal.SIGINT else signal.SIG_DFL)
    with tempfile.TemporaryDirectory(prefix="bench_stop_") as ws:
        subprocess.run(PMEXO + ["build", "--out", "fmus", "-q"], cwd=ws, check=True)
        subprocess.run(PMEXO + ["export-ssp", "gait", "--out", "gait.ssp", "--fmu-dir", "fmus", "-q"], cwd=ws,
                       check=True)
        _large_ssp(os.path.join(ws, "gait.ssp"), os.path.join(ws, "large.ssp"), 300)
        f = ["--fmu-dir", "fmus"]
        cases = {
            "run gait (co-simulation)": ["run", "gait", "--stop-time", "300", "--out", "r1", *f],
            "run gait --engine monolithic": ["run", "gait", "--stop-time", "300", "--engine", "monolithic", "--out", "r2"],
            "run --ssp large.ssp (extracting)": ["run", "--ssp", "large.ssp", "--out", "r3"],
            "sweep gait (2 local processes)": ["sweep", "gait", "--grid", "lam=6,7,8", "--jobs", "2", "--out", "r4", *f],
            "converge gait": ["converge", "gait", "--stop-time", "10", "--out", "r5", *f],
            "crosscheck gait (libcosim)": ["crosscheck", "gait", "--stop-time", "10", "--out", "r6", *f],
            "reproduce --only fig4": ["reproduce", "--only", "fig4", "--out", "r7", *f],
            "build (into a new folder)": ["build", "--out", "fmus2", "-q"],
            "export-ssp (building its FMUs)": ["export-ssp", "gait", "--out", "x.ssp", "--fmu-dir", "fmus3", "-q"],
        }
        print(f"{args.signal} {args.delay:g} s after the start; seconds from the signal")
        print(f"  {'command':36s} {'message':>8s} {'exit':>7s}  status")
        measured, early = {}, []
        for label, argv in cases.items():
            said, ended, code = stop_times(argv, ws, sig, args.delay)
            if ended is None:
                print(f"  {label:36s} ended (exit {code}) before the signal: not measured; try a shorter --delay")
                early.append(label)
                continue
            said_text = f"{said:8.3f}" if said is not None else "    none"
            print(f"  {label:36s} {said_text} {ended:7.3f}  {code}")
            if code == 0:  # it ran on to its end: the signal never reached it
                print(f"  {label:36s} ended normally after the signal: it did not hear it; not measured")
                early.append(label)
                continue
            measured[label] = {"message_s": said, "end_s": ended, "exit": code}
    if early:
        print(f"not measured: {', '.join(early)}", file=sys.stderr)
    if args.json and early:
        sys.exit(f"{args.json} not written: {len(early)} command(s) ended before the signal or did not hear it")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"signal": args.signal, "delay_s": args.delay, "commands": measured}, fh, indent=1)


if __name__ == "__main__":
    main()
