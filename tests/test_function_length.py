"""No function of the application or of the master is longer than 80 lines (a long function
is split into named parts, each said in its docstring), and no module longer than 600 (a long
module is split by what its parts do)."""

import ast
import pathlib

ROOT = pathlib.Path(__file__).resolve().parent.parent
LIMIT = 80
MODULE_LIMIT = 600


def _functions():
    for package in ("pmexo_fmu", "orchestration"):
        for path in sorted((ROOT / package).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    yield rel, node.name, node.end_lineno - node.lineno + 1


def test_no_function_is_longer_than_the_limit():
    long = [f"{rel}: {name} ({n} lines)" for rel, name, n in _functions() if n > LIMIT]
    assert not long, "split these: " + "; ".join(long)


def test_the_walk_sees_the_packages():
    found = {rel for rel, _, _ in _functions()}
    assert {"pmexo_fmu/interfaces/cli.py", "pmexo_fmu/system/loop.py", "pmexo_fmu/components/shared/base.py", "orchestration/system.py",
            "orchestration/master.py"} <= found


def test_no_module_is_longer_than_its_limit():
    modules = [p for package in ("pmexo_fmu", "orchestration") for p in sorted((ROOT / package).rglob("*.py"))]
    long = [f"{p.relative_to(ROOT).as_posix()} ({n} lines)" for p in modules
            if (n := len(p.read_text().splitlines())) > MODULE_LIMIT]
    assert len(modules) > 40 and not long, "split these: " + "; ".join(long)
