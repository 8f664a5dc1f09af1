"""The command answers at once: its start imports only what the parser needs.

(How long that takes is measured by benchmarks/bench_startup.py, not here.)
"""

import subprocess
import sys

import pytest

HEAVY = ("numpy", "scipy", "matplotlib", "fmpy", "pythonfmu", "tqdm", "pmexo_fmu.runs.runner", "orchestration.master")
COMMANDS = ("run", "scenarios", "build", "validate", "export-ssp", "converge", "crosscheck", "sweep", "reproduce",
            "compare", "study")


@pytest.mark.parametrize("argv", [["--version"], ["--help"]] + [[c, "--help"] for c in COMMANDS])
def test_version_and_help_import_nothing_heavy(argv):
    code = ("import sys\n"
            "from pmexo_fmu.interfaces.cli import main\n"
            "try:\n"
            f"    main({argv!r})\n"
            "except SystemExit:\n"
            "    pass\n"
            f"print('loaded:', *[m for m in {HEAVY!r} if m in sys.modules])\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "loaded:"


def test_the_parsers_choices_are_the_modules_values():
    from orchestration.master import ALGORITHMS, MAX_TICKS

    from pmexo_fmu.interfaces import cli, cli_parser
    from pmexo_fmu.engines import monolithic
    from pmexo_fmu.runs import runner
    from pmexo_fmu.studies import sweep

    assert cli_parser.ALGORITHMS == tuple(ALGORITHMS) and cli_parser.MAX_TICKS == MAX_TICKS
    assert cli_parser.ENGINES == runner.ENGINES and cli_parser.INTEGRATORS == monolithic.INTEGRATORS
    assert cli.USER_ERRORS == runner.USER_ERRORS and cli_parser.MAX_RUNS == sweep.MAX_RUNS
