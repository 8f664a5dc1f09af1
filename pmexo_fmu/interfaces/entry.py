"""The ``pmexo`` command's entry point: the command-line interface imported where a Ctrl-C
during start-up ends the command with its message and exit status, not a traceback; a Ctrl-C
after the command has done its work and said so (while the interpreter shuts down) is ignored,
so the exit status stays the command's own."""

import signal
import sys


def main() -> int:
    try:
        from pmexo_fmu.interfaces.cli import main as cli_main
    except KeyboardInterrupt:
        print("\npmexo: interrupted", file=sys.stderr)
        return 130
    return finished(cli_main())


def finished(code: int) -> int:
    """``code``, with a later Ctrl-C ignored: the command has done its work and said how it ended
    (``python -m pmexo_fmu.interfaces.cli`` ends the same way)."""
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    return code
