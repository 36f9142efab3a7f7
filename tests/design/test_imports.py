"""The package's import graph: dependencies point one way (docs/architecture.md).

Every ``import rheosim...`` of every module is read with ``ast`` — at module level and inside
functions (lazy imports), ``TYPE_CHECKING`` blocks left out — and two things are checked:
no module imports one that imports it back (no cycles, lazy or not), and no layer imports a
layer above it (physics ← fe ← fit ← io ← commands ← cli).
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "rheosim"
LAYERS = ("physics", "fe", "fit", "io", "commands", "cli")


def _graph() -> dict[str, set[str]]:
    modules = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        modules[name] = ast.parse(path.read_text(encoding="utf-8"))

    def resolve(name: str) -> str:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name

    graph = {}
    for name, tree in modules.items():
        deps = set()
        stack = list(tree.body)
        while stack:
            node = stack.pop()
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                continue
            if isinstance(node, ast.Import):
                deps |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module:
                deps.add(node.module)
                deps |= {f"{node.module}.{a.name}" for a in node.names}
            stack.extend(ast.iter_child_nodes(node))
        graph[name] = {resolve(d) for d in deps if d.startswith("rheosim")} - {name, ""}
    return graph


def test_no_import_cycles():
    graph = _graph()
    cycles = []
    for start in graph:
        seen, todo = set(), [(start, (start,))]
        while todo:
            node, path = todo.pop()
            for nxt in graph[node]:
                if nxt == start:
                    cycles.append(path)
                elif nxt not in seen:
                    seen.add(nxt)
                    todo.append((nxt, (*path, nxt)))
    assert not cycles, f"import cycles: {sorted(set(map(tuple, map(sorted, cycles))))[:5]}"


def test_layers_point_one_way():
    def layer(name: str) -> int | None:
        part = name.split(".")[1] if "." in name else ""
        return LAYERS.index(part) if part in LAYERS else None

    wrong = [(a, b) for a, deps in _graph().items() for b in deps
             if layer(a) is not None and layer(b) is not None and layer(b) > layer(a)]
    assert not wrong, f"a layer imports one above it: {wrong[:5]}"
