"""docs/architecture.md's import layers, from the code: ``python -m pmexo_fmu.docgen.architecture``.

Each module of ``pmexo_fmu`` (``components/``, the FMUs' folders, counts as one) is listed with
the project modules it imports at module level; a module's layer is one above the highest
layer among those it imports, so the table reads bottom-up and a cycle cannot be written
down (it is refused). The block between ``<!-- imports -->`` and ``<!-- /imports -->`` is
rewritten; ``tests/test_import_graph.py`` fails when it differs from the code.
"""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "architecture.md"
BLOCK = re.compile(r"(<!-- imports -->\n)(.*?)(<!-- /imports -->)", re.S)
FOLDERS = ("components", "build", "system", "engines", "runs", "studies", "interfaces", "docgen")
"""The package's folders, bottom-up: a module imports only from its own folder, the folders before
it, and the package's root modules (``errors``, ``units``)."""
SUBPACKAGES = ("components",)
"""Folders listed as one unit (their modules import each other relatively, as the FMUs need)."""


def _unit(module: str) -> str | None:
    """The unit a dotted module belongs to (``pmexo_fmu.components.valve_flow.model`` -> ``components``,
    ``pmexo_fmu.engines.cosim`` -> ``engines.cosim``), or None."""
    parts = module.split(".")
    if parts[0] == "orchestration":
        return "orchestration"
    if parts[0] != "pmexo_fmu" or len(parts) < 2:
        return None
    if parts[1] in SUBPACKAGES or parts[1] not in FOLDERS or len(parts) < 3:
        return parts[1]
    return f"{parts[1]}.{parts[2]}"


def folder_of(unit: str) -> str | None:
    """The folder of a unit (``engines.cosim`` -> ``engines``), or None for a root module."""
    head = unit.split(".")[0]
    return head if head in FOLDERS else None


def module_imports(path: Path, module: str, top_level_only: bool = True) -> set[str]:
    """Every dotted name the module ``module`` (at ``path``) imports: the modules, and the names
    it takes from them as ``module.name``; at module level only (the layers: the commands' imports
    inside functions are deferred), or everywhere."""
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
            out.add(target)
            out.update(f"{target}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return out


def unit_graph() -> dict[str, set[str]]:
    """Unit -> the units it imports at module level (``orchestration`` as one unit)."""
    pkg = ROOT / "pmexo_fmu"
    units = ({p.stem for p in pkg.glob("*.py") if p.stem != "__init__"} | set(SUBPACKAGES)
             | {f"{f}.{p.stem}" for f in FOLDERS if f not in SUBPACKAGES for p in (pkg / f).glob("*.py")
                if p.stem != "__init__"})
    graph: dict[str, set[str]] = {u: set() for u in units}
    for path in pkg.rglob("*.py"):
        rel = path.relative_to(ROOT).with_suffix("").parts
        module = ".".join(rel[:-1] if rel[-1] == "__init__" else rel)
        unit = _unit(module)
        if unit not in units:
            continue
        for target in module_imports(path, module):
            u = _unit(target)
            if u is not None and u != unit and (u in units or u == "orchestration"):
                graph[unit].add(u)
    return graph


def folder_faults(graph: dict[str, set[str]]) -> list[str]:
    """Every import of a unit from a folder above its own (by :data:`FOLDERS`), as text."""
    rank = {f: i for i, f in enumerate(FOLDERS)}
    faults = []
    for u, deps in sorted(graph.items()):
        for d in sorted(deps):
            fu, fd = folder_of(u), folder_of(d)
            if fd is not None and (fu is None or rank[fd] > rank[fu]):
                faults.append(f"{u} ({fu or 'root'}) imports {d} ({fd})")
    return faults


def layers(graph: dict[str, set[str]]) -> dict[str, int]:
    """Unit -> its layer (0: imports no other unit of the package); a cycle is refused by name."""
    level: dict[str, int] = {}

    def visit(u, trail):
        if u in trail:
            raise SystemExit("import cycle: " + " -> ".join(trail[trail.index(u):] + (u,)))
        if u not in level:
            deps = [d for d in graph.get(u, ()) if d != "orchestration"]
            level[u] = 1 + max((visit(d, trail + (u,)) for d in deps), default=-1)
        return level[u]

    for u in sorted(graph):
        visit(u, ())
    return level


def table() -> str:
    """The Markdown table of the layers, bottom-up."""
    graph = unit_graph()
    level = layers(graph)
    rows = ["| layer | module | imports (module level) |", "|---|---|---|"]
    for u in sorted(graph, key=lambda u: (level[u], u)):
        deps = sorted(graph[u], key=lambda d: (level.get(d, -1), d))
        name = f"`{u}/`" if u in SUBPACKAGES else f"`{u}`"
        rows.append(f"| {level[u]} | {name} | {', '.join(f'`{d}`' for d in deps) or '(standard library only)'} |")
    return "\n".join(rows) + "\n"


def main(argv=None) -> int:
    faults = folder_faults(unit_graph())
    if faults:
        print("imports against the folders' order " + " < ".join(FOLDERS) + ":\n  " + "\n  ".join(faults),
              file=sys.stderr)
        return 1
    text = DOC.read_text()
    if not BLOCK.search(text):
        print(f"{DOC}: no <!-- imports --> block", file=sys.stderr)
        return 1
    DOC.write_text(BLOCK.sub(lambda m: m.group(1) + table() + m.group(3), text))
    print(f"wrote the import layers into {DOC.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
