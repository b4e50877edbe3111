"""The package's layout keeps its promises: units import only lower layers, no module
imports itself back at import time, and no source file outgrows one job (500 lines)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[1]
MAX_LINES = 500


def _import_graph() -> ModuleType:
    spec = importlib.util.spec_from_file_location("import_graph", ROOT / "tools/import_graph.py")
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    sys.modules["import_graph"] = module
    spec.loader.exec_module(module)
    return module


def test_every_unit_imports_only_lower_layers() -> None:
    g = _import_graph()
    graph = g.unit_graph()
    assert {"table", "offline", "online", "log", "fidelity", "service", "wire"} <= set(graph)
    assert g.violations(graph) == []


def test_a_layer_violation_is_reported() -> None:
    g = _import_graph()
    assert g.violations({"table": {"service"}, "service": {"table"}}) == [
        "table (layer 4) imports service (layer 8)"
    ]


def test_no_import_cycle_between_modules() -> None:
    g = _import_graph()
    assert g.module_cycles() == []
    found = g.module_cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}})
    assert found == [["a", "b", "c", "a"]]


def test_no_source_file_over_500_lines() -> None:
    sources = [
        *(ROOT / "python").rglob("*.py"),
        *(ROOT / "tests").rglob("*.py"),
        *(ROOT / "tools").rglob("*.py"),
        *(ROOT / "crates").glob("*/src/**/*.rs"),
        *(ROOT / "crates").glob("*/tests/**/*.rs"),
        *(ROOT / "crates").glob("*/benches/**/*.rs"),
    ]
    long = {
        str(p.relative_to(ROOT)): n
        for p in sources
        if (n := len(p.read_text().splitlines())) > MAX_LINES
    }
    assert long == {}
