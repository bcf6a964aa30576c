"""The import graph of renderer/ follows the layers of docs/architecture.md: every module is in
its table, and each imports (at module level or inside a function) only modules of lower layers."""
from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "renderer"


def documented_layers() -> dict[str, int]:
    text = (ROOT / "docs" / "architecture.md").read_text()
    rows = re.findall(r"^\| (\d+) \| (`\w+`(?:, `\w+`)*) \|", text, re.M)   # | layer | `a`, `b` | ...
    return {module: int(layer) for layer, cell in rows for module in re.findall(r"`(\w+)`", cell)}


def imported_modules(path: Path, modules: set[str]) -> set[str]:
    """The package modules a file imports anywhere in it (relative or absolute)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level == 1:
                found |= {node.module.split(".")[0]} if node.module else {a.name for a in node.names}
            elif node.level == 0 and node.module and node.module.split(".")[0] == "renderer":
                parts = node.module.split(".")
                found |= {parts[1]} if len(parts) > 1 else {a.name for a in node.names}
        elif isinstance(node, ast.Import):
            found |= {a.name.split(".")[1] for a in node.names if a.name.startswith("renderer.")}
    return found & modules


def test_every_module_imports_only_lower_layers():
    layers = documented_layers()
    modules = {p.stem for p in PACKAGE.glob("*.py")} - {"__init__", "__main__"}
    assert modules == set(layers), f"modules missing from docs/architecture.md: {sorted(modules ^ set(layers))}"
    upward = [(m, other) for m in modules for other in imported_modules(PACKAGE / f"{m}.py", modules) - {m}
              if layers[other] >= layers[m]]
    assert upward == [], f"imports of a module in the same or a higher layer: {sorted(upward)}"


def test_the_checker_sees_function_level_imports(tmp_path):
    source = tmp_path / "x.py"
    source.write_text("def f():\n    from .prepare import prepare_frame\n    import renderer.gl\n")
    assert imported_modules(source, {"prepare", "gl", "scene"}) == {"prepare", "gl"}


def test_no_test_imports_benchmark_code():
    """The benchmark is a command the tests run (tests/test_bench.py), never a library they import."""
    importing = []
    for path in (ROOT / "tests").rglob("*.py"):
        text = path.read_text()
        if "benchmarks" not in text:
            continue
        for node in ast.walk(ast.parse(text)):
            names = ([node.module or ""] if isinstance(node, ast.ImportFrom) else
                     [a.name for a in node.names] if isinstance(node, ast.Import) else [])
            if any(name.split(".")[0] == "benchmarks" for name in names):
                importing.append(path.name)
    assert importing == []
