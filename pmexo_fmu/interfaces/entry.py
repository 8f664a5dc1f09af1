"""The ``pmexo`` command's entry point: the command-line interface imported where a Ctrl-C
during start-up ends the command with its message and exit status, not a traceback."""

import sys


def main() -> int:
    try:
        from pmexo_fmu.interfaces.cli import main as cli_main
    except KeyboardInterrupt:
        print("\npmexo: interrupted", file=sys.stderr)
        return 130
    return cli_main()
