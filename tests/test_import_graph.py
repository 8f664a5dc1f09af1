"""The house: the application imports the master, never the other way; the modules import each
other without a cycle; the master knows nothing of the knee (docs/architecture.md)."""

import pathlib

from pmexo_fmu.docgen.architecture import module_imports

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _module(path: pathlib.Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: pathlib.Path, module: str, top_level_only: bool) -> set[str]:
    """The project modules ``path`` imports (at module level only, if asked)."""
    return {n for n in module_imports(path, module, top_level_only) if n.split(".")[0] in ("pmexo_fmu", "orchestration")}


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
    assert "pmexo_fmu.system.loop" in graph["pmexo_fmu.engines.cosim"]  # the walk sees the imports


def test_the_master_imports_nothing_of_the_application_and_knows_no_knee():
    for path in (ROOT / "orchestration").rglob("*.py"):
        assert not any(t.startswith("pmexo_fmu") for t in _imports(path, _module(path), False)), path
        assert "knee" not in path.read_text().lower(), path


def test_the_architecture_page_lists_the_imports_the_code_has():
    from pmexo_fmu.docgen import architecture as doc_architecture

    block = doc_architecture.BLOCK.search(doc_architecture.DOC.read_text())
    assert block, "docs/architecture.md has no <!-- imports --> block"
    assert block.group(2) == doc_architecture.table(), "run python -m pmexo_fmu.docgen.architecture"
    # the table is the code's: a module's row names what it imports
    rows = {line.split(" | ")[1]: line for line in block.group(2).splitlines()[2:]}
    assert "`build.fmu_build`" in rows["`build.c_controller`"] and "`build.c_controller`" not in rows["`build.fmu_build`"]
    assert "`system.assembly`" in rows["`engines.monolithic`"]


def test_each_folder_imports_only_the_folders_below_it():
    from pmexo_fmu.docgen import architecture as doc_architecture

    graph = doc_architecture.unit_graph()
    assert doc_architecture.folder_faults(graph) == []
    assert "components" in graph["build.fmu_build"] and "system.loop" in graph["engines.cosim"]  # the graph is read
    planted = {**graph, "components": graph["components"] | {"system.loop"}}
    assert doc_architecture.folder_faults(planted) == ["components (components) imports system.loop (system)"]
