"""The import graph of ``mca_server`` by subpackage, and the checks of its layering.

    python tools/import_graph.py            # print the subpackage graph and any violation

Every ``import``/``from`` of an ``mca_server`` module, at any depth of a file (function-level
imports count), is an edge from the importing file's unit to the imported module's unit. A
unit is a subpackage (``offline``, ``service``, ...) or a top-level module (``config``,
``errors``, ...). ``LAYERS`` lists the units from the bottom up; a unit may import only
units of a lower layer, or itself. ``tests/test_layout.py`` runs these checks.
"""

from __future__ import annotations

import ast
import sys
from collections import defaultdict
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "python" / "mca_server"

#: Units from the bottom layer up. Units of one layer do not import each other.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("errors", "version"),
    ("config_keys", "_core", "files"),
    ("config_read",),
    ("config", "native"),
    ("table", "wire", "kinematics"),
    ("offline", "drives"),
    ("online",),
    ("log", "fidelity"),
    ("service",),
    ("commands",),
    ("cli", "__init__"),
    ("__main__",),
)


def unit_of(module: str) -> str:
    """``mca_server.offline.mpqp`` → ``offline``; ``mca_server`` → ``__init__``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def module_of(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1] if len(parts) > 1 else parts
    return ".".join(parts) if parts != ["mca_server", "__init__"] else "mca_server"


def imports_of(path: Path) -> set[str]:
    """The ``mca_server`` modules imported anywhere in the file."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "mca_server"}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.split(".")[0] != "mca_server":
                continue
            if node.module == "mca_server":  # from mca_server import x: x may be a module
                found |= {f"mca_server.{a.name}" for a in node.names}
            else:
                found.add(node.module)
    return found


def unit_graph() -> dict[str, set[str]]:
    """unit → the other units it imports."""
    graph: dict[str, set[str]] = defaultdict(set)
    for path in sorted(PACKAGE.rglob("*.py")):
        src = unit_of(module_of(path)) if path.parent != PACKAGE else path.stem
        graph.setdefault(src, set())
        for mod in imports_of(path):
            dst = unit_of(mod)
            if dst not in (src, "__version__"):
                graph[src].add(dst)
    return graph


def layer_of(unit: str) -> int:
    for level, units in enumerate(LAYERS):
        if unit in units:
            return level
    raise KeyError(f"unit '{unit}' is in no layer of LAYERS")


def violations(graph: dict[str, set[str]]) -> list[str]:
    """Every edge that does not point to a lower layer."""
    out = []
    for src, dsts in sorted(graph.items()):
        for dst in sorted(dsts):
            if layer_of(dst) >= layer_of(src):
                out.append(f"{src} (layer {layer_of(src)}) imports {dst} (layer {layer_of(dst)})")
    return out


def module_graph() -> dict[str, set[str]]:
    """module → the ``mca_server`` names its top-level ``from`` imports name (those run at
    import time; a name may be a submodule)."""
    graph: dict[str, set[str]] = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        deps: set[str] = set()
        for node in ast.parse(path.read_text(), str(path)).body:
            if (
                isinstance(node, ast.ImportFrom)
                and node.module
                and node.level == 0
                and node.module.split(".")[0] == "mca_server"
            ):
                deps.add(node.module)
                deps |= {f"{node.module}.{a.name}" for a in node.names}
        graph[module_of(path)] = deps
    return graph


def module_cycles(graph: dict[str, set[str]] | None = None) -> list[list[str]]:
    """Import cycles between modules, each as the path that closes it."""
    graph = module_graph() if graph is None else graph
    cycles: list[list[str]] = []
    state: dict[str, int] = {}  # 1 = on the stack, 2 = done

    def visit(m: str, stack: list[str]) -> None:
        state[m] = 1
        for d in sorted(graph.get(m, ())):
            if d not in graph or d == m or m.startswith(d + "."):
                continue  # not a module, or a module importing its own package
            if state.get(d) == 1:
                cycles.append([*stack[stack.index(d) :], d])
            elif d not in state:
                visit(d, [*stack, d])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    return cycles


def main() -> int:
    graph = unit_graph()
    for src in sorted(graph, key=layer_of):
        print(f"{layer_of(src)} {src:12s} -> {', '.join(sorted(graph[src])) or '-'}")
    bad = violations(graph) + [" -> ".join(c) for c in module_cycles()]
    for line in bad:
        print("violation:", line)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
