"""The house: the application imports the master, never the other way; the modules import each
other without a cycle; the master knows nothing of the knee (docs/architecture.md)."""

import ast
import pathlib

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _module(path: pathlib.Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: pathlib.Path, module: str, top_level_only: bool) -> set[str]:
    """The project modules ``path`` imports (at module level only, if asked)."""
    tree = ast.parse(path.read_text())
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = set()
    for node in nodes:
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            names = [f"{target}.{a.name}" for a in node.names]
            out.update(n for n in names + [target] if n.split(".")[0] in ("pmexo_fmu", "orchestration"))
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.split(".")[0] in ("pmexo_fmu", "orchestration"))
    return out


def _graph(top_level_only=True):
    files = {_module(p): p for pkg in ("pmexo_fmu", "orchestration") for p in (ROOT / pkg).rglob("*.py")}
    graph = {}
    for mod, path in files.items():
        graph[mod] = {t for t in _imports(path, mod, top_level_only) if t in files and t != mod}
    return graph


def test_the_module_level_imports_have_no_cycle():
    graph = _graph()
    state: dict[str, int] = {}

    def visit(m, trail):
        if state.get(m) == 1:
            raise AssertionError("import cycle: " + " -> ".join(trail[trail.index(m):] + [m]))
        if state.get(m) == 2:
            return
        state[m] = 1
        for n in sorted(graph[m]):
            visit(n, trail + [m])
        state[m] = 2

    for m in sorted(graph):
        visit(m, [])
    assert "pmexo_fmu.loop" in graph["pmexo_fmu.cosim"]  # the walk sees the imports


def test_the_master_imports_nothing_of_the_application_and_knows_no_knee():
    for path in (ROOT / "orchestration").rglob("*.py"):
        assert not any(t.startswith("pmexo_fmu") for t in _imports(path, _module(path), False)), path
        assert "knee" not in path.read_text().lower(), path


def test_the_architecture_page_lists_the_imports_the_code_has():
    from pmexo_fmu import doc_architecture

    block = doc_architecture.BLOCK.search(doc_architecture.DOC.read_text())
    assert block, "docs/architecture.md has no <!-- imports --> block"
    assert block.group(2) == doc_architecture.table(), "run python -m pmexo_fmu.doc_architecture"
    # the table is the code's: a module's row names what it imports
    rows = {line.split(" | ")[1]: line for line in block.group(2).splitlines()[2:]}
    assert "`fmu_build`" in rows["`c_controller`"] and "`c_controller`" not in rows["`fmu_build`"]
    assert "`assembly`" in rows["`monolithic`"]
