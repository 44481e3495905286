"""The packages' import directions (docs/architecture.md) and the length of functions, read from
the source with :mod:`ast` (every import counts, also one inside a function)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAX_FUNCTION_LINES = 80


def _modules(package: str) -> list[Path]:
    return sorted((ROOT / package.replace(".", "/")).rglob("*.py"))


def _imports(path: Path) -> set[str]:
    """Every module ``path`` imports (``from a.b import c`` gives ``a.b``)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
    return names


def _offending(package: str, forbidden) -> list[str]:
    return [f"{path.relative_to(ROOT)} imports {name}" for path in _modules(package)
            for name in sorted(_imports(path)) if forbidden(name)]


def _within(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")


@pytest.mark.parametrize("package", ["linksim.mock_autopilot", "linksim.mavproto"])
def test_the_mock_and_the_protocol_import_nothing_from_planner(package):
    assert _offending(package, lambda name: _within(name, "planner")) == []


def test_the_protocol_module_imports_neither_side():
    sides = ("linksim.mock_autopilot", "linksim.flight")
    assert _offending("linksim.mavproto", lambda name: any(_within(name, s) for s in sides)) == []


def test_the_bridge_imports_no_server_module_but_the_launcher():
    allowed = {"linksim.mock_autopilot.launch"}
    assert _offending("linksim.flight",
                      lambda name: _within(name, "linksim.mock_autopilot") and name not in allowed) == []


def test_montecarlo_imports_nothing_from_flight():
    assert _offending("linksim.montecarlo", lambda name: _within(name, "linksim.flight")) == []


def test_no_function_is_longer_than_80_lines():
    long = []
    for package in ("planner", "linksim", "verify"):
        for path in _modules(package):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    lines = node.end_lineno - node.lineno + 1
                    if lines > MAX_FUNCTION_LINES:
                        long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({lines} lines)")
    assert long == []


def test_foundation_imports_nothing_of_ours():
    ours = ("planner", "linksim", "verify")
    assert _offending("foundation", lambda name: any(_within(name, p) for p in ours)) == []


@pytest.mark.parametrize("package", ["linksim", "verify", "foundation"])
def test_only_the_planner_imports_its_command_line(package):
    assert _offending(package, lambda name: _within(name, "planner.cli")) == []
