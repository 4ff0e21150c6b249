"""The house: modules and functions of a readable size, imports one way down, no circles.

Read from the source with ``ast`` (no import runs): every ``import rmpbench.x`` and
``from rmpbench.x import y``, at module level or inside a function, is an edge. The layer
order is read from docs/architecture.md, so the order stated there is the one enforced.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "rmpbench"
MAX_MODULE_LINES = 450
MAX_FUNCTION_LINES = 60
#: The stated layer order, read from its table.
ARCHITECTURE = PACKAGE.parent / "docs" / "architecture.md"
#: Imports that run against the stated layer order, in modules being reworked elsewhere; each
#: is a ``(module, imported)`` pair, to be removed as its import moves. A new upward import
#: fails, and so does an entry here whose import has gone (the set only shrinks).
KNOWN_EXCEPTIONS: frozenset[tuple[str, str]] = frozenset()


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
        if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES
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


def _layers() -> list[tuple[str, list[str]]]:
    """The layers of docs/architecture.md, top first: (name, the files and folders named)."""
    text = ARCHITECTURE.read_text()
    body = text[text.index("- **words and data**") : text.index("- Settings are data")]
    bullets = re.split(r"\n(?=- \*\*)", body.strip())
    out = []
    for bullet in bullets:
        name = re.match(r"- \*\*(.+?)\*\*", bullet).group(1)
        named = re.findall(r"`([\w/]+\.py|\w+/)`", bullet.replace("\n", " "))
        out.append((name, named))
    return out


def _module_of(named: str) -> str:
    """``scheme.py`` → rmpbench.scheme, ``plpe/`` → rmpbench.plpe, ``__init__.py`` → rmpbench."""
    if named == "__init__.py":
        return "rmpbench"
    return "rmpbench." + named.removesuffix(".py").removesuffix("/").replace("/", ".")


LAYERS = _layers()


def _layer_index() -> dict[str, int]:
    """Every module's layer (0 = the top of the list); a folder's modules share its layer."""
    owner = {_module_of(n): i for i, (_, named) in enumerate(LAYERS) for n in named}
    out = {"rmpbench": owner["rmpbench"]}
    for module in set(MODULES) - {"rmpbench"}:
        parts = module.split(".")
        for k in range(len(parts), 1, -1):
            if ".".join(parts[:k]) in owner:
                out[module] = owner[".".join(parts[:k])]
                break
    return out


LAYER = _layer_index()


def test_the_layers_are_read_from_the_architecture_page():
    names = [name for name, _ in LAYERS]
    assert names[0] == "words and data" and names[-1] == "command line", names
    assert len(names) == 8, names


def test_every_module_has_a_layer():
    assert not sorted(set(MODULES) - set(LAYER))


def test_every_name_of_the_architecture_page_is_a_module():
    named = {_module_of(n) for _, ns in LAYERS for n in ns}
    assert not sorted(named - set(MODULES))


def _upward() -> set[tuple[str, str]]:
    # a module without a layer fails test_every_module_has_a_layer, not here
    layer = {m: LAYER.get(m, -1) for m in MODULES}
    return {(m, t) for m, targets in GRAPH.items() for t in targets if layer[t] > layer[m]}


def test_each_layer_imports_only_from_its_own_and_those_above():
    def where(m: str) -> str:
        return f"{m} ({LAYERS[LAYER[m]][0]})"

    new = sorted(_upward() - KNOWN_EXCEPTIONS)
    assert not new, [f"{where(m)} imports {where(t)}" for m, t in new]


def test_the_known_exceptions_are_still_exceptions():
    assert not sorted(KNOWN_EXCEPTIONS - _upward())


#: Bare ``raise ValueError(`` left in the package (126 before configuration errors became
#: ConfigError and problem data errors InvalidProblem). The number may only go down: an
#: error rmpbench raises on purpose is typed (rmpbench.errors), a ConfigError where a
#: setting, a file or a name is wrong.
MAX_BARE_VALUE_ERRORS = 11


def test_bare_value_errors_only_go_down():
    found = [
        f"{m}:{node.lineno}"
        for m, p in MODULES.items()
        for node in ast.walk(ast.parse(p.read_text()))
        if isinstance(node, ast.Raise)
        and isinstance(node.exc, ast.Call)
        and isinstance(node.exc.func, ast.Name)
        and node.exc.func.id == "ValueError"
    ]
    assert len(found) <= MAX_BARE_VALUE_ERRORS, found


#: ``except`` clauses of the command line that catch ValueError: each turns a bare ValueError
#: of rmpbench.scenario, rmpbench.stream or rmpbench.export into a usage error (everything
#: typed is caught once, as RmpbenchError, in rmpbench.cli). Only goes down.
MAX_CLI_VALUE_ERROR_HANDLERS = 3


def test_the_command_line_translates_value_errors_in_few_places():
    def catches_value_error(handler: ast.ExceptHandler) -> bool:
        names = handler.type.elts if isinstance(handler.type, ast.Tuple) else [handler.type]
        return any(isinstance(n, ast.Name) and n.id == "ValueError" for n in names)

    found = [
        f"{m}:{node.lineno}"
        for m, p in MODULES.items()
        if m.startswith("rmpbench.cli")
        for node in ast.walk(ast.parse(p.read_text()))
        if isinstance(node, ast.ExceptHandler) and node.type and catches_value_error(node)
    ]
    assert len(found) <= MAX_CLI_VALUE_ERROR_HANDLERS, found
