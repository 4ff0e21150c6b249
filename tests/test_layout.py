"""The house: modules and functions of a readable size, imports one way down, no circles.

Read from the source with ``ast`` (no import runs): every ``import rmpbench.x`` and
``from rmpbench.x import y``, at module level or inside a function, is an edge.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "rmpbench"
MAX_MODULE_LINES = 450
MAX_FUNCTION_LINES = 60
#: Data tables typed in from the paper, and struct layouts pinned to C headers: long by nature.
DATA_MODULES = {"rmpbench.paper"}
#: Who may import the renderers and the command line.
TOP = ("rmpbench.cli", "rmpbench.report")


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


MODULES = _modules()


def _resolve(name: str, module: str, node: ast.ImportFrom) -> str:
    if node.level:
        base = module.split(".")
        if not MODULES[module].name == "__init__.py":
            base = base[:-1]
        base = base[: len(base) - node.level + 1]
        return ".".join([*base, node.module] if node.module else base)
    return node.module or name


def _imports(module: str) -> set[str]:
    tree = ast.parse(MODULES[module].read_text())
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("rmpbench")}
        elif isinstance(node, ast.ImportFrom):
            target = _resolve("", module, node)
            if not target.startswith("rmpbench"):
                continue
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                found.add(sub if sub in MODULES else target)
    # a package's modules import their package's __init__ only by their own import lines
    return {m for m in found if m in MODULES and m != module}


GRAPH = {m: _imports(m) for m in MODULES}


def test_no_module_is_longer_than_450_lines():
    long = {
        m: n
        for m, p in MODULES.items()
        if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES and m not in DATA_MODULES
    }
    assert not long, long


def test_no_function_is_longer_than_60_lines():
    long = []
    for m, p in MODULES.items():
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long.append(f"{m}.{node.name}: {n} lines")
    assert not long, long


def _cycle_from(start: str) -> list[str] | None:
    stack, seen = [(start, [start])], set()
    while stack:
        node, path = stack.pop()
        for nxt in GRAPH[node]:
            if nxt == start:
                return [*path, start]
            if nxt not in seen:
                seen.add(nxt)
                stack.append((nxt, [*path, nxt]))
    return None


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_import_circle(module):
    assert _cycle_from(module) is None


def test_nothing_below_imports_the_report_or_the_command_line():
    upward = {
        f"{m} → {t}"
        for m, targets in GRAPH.items()
        for t in targets
        if t.startswith(TOP) and not m.startswith(TOP)
    }
    assert not upward, sorted(upward)


def test_the_report_does_not_import_the_command_line():
    assert not {
        f"{m} → {t}"
        for m, targets in GRAPH.items()
        if m.startswith("rmpbench.report")
        for t in targets
        if t.startswith("rmpbench.cli")
    }
