"""The layers of docs/architecture.md and the length of functions and modules, read from the
source with :mod:`ast` (every import counts, also one inside a function).

The layer rule is a table: for every package, the packages it may import. Inside the planner the
modules are ordered (scenario -> model -> design -> solvers -> plan -> certify/flight_ready ->
cli); a module may import only from its own layer or below.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAX_FUNCTION_LINES = 60
MAX_MODULE_LINES = 450
LENGTH_CHECKED = ("foundation", "planner", "linksim", "verify")

#: Our packages, most specific first (a module belongs to the first that contains it).
PACKAGES = ("foundation", "planner", "linksim.mavproto", "linksim.mock_autopilot", "linksim.montecarlo",
            "linksim.flight", "linksim", "verify")
#: What each package may import besides itself; of the mock autopilot the bridge imports only
#: its launcher (:data:`SINGLE_MODULES`).
ALLOWED = {
    "foundation": set(),
    "planner": {"foundation"},
    "linksim.mavproto": {"foundation"},
    "linksim.mock_autopilot": {"foundation", "linksim.mavproto"},
    "linksim.montecarlo": {"foundation", "planner"},
    "linksim.flight": {"foundation", "planner", "linksim.mavproto"},
    "linksim": {"foundation", "planner", "linksim.mavproto", "linksim.mock_autopilot", "linksim.montecarlo",
                "linksim.flight"},
    "verify": {"foundation", "planner", "linksim.mavproto", "linksim.mock_autopilot", "linksim.montecarlo",
               "linksim.flight", "linksim"},
}
#: Single modules a package may import from a package it may not import otherwise.
SINGLE_MODULES = {"linksim.flight": {"linksim.mock_autopilot.launch"}}
#: Modules only their own package may import (the command-line helpers every package shares
#: live in foundation.cli).
PRIVATE_MODULES = ("planner.cli",)
#: The planner's layers, lowest first (the package ``planner`` itself is the lowest); a module is
#: in the layer of its longest listed prefix.
PLANNER_LAYERS = (("planner.scenario",), ("planner.model",), ("planner.design",),
                  ("planner.solvers",), ("planner.plan",), ("planner.certify", "planner.flight_ready"),
                  ("planner.cli", "planner.__main__"))


def _within(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")


def _module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, root: Path) -> set[str]:
    """Every module of ours ``path`` imports: ``from a.b import c`` gives ``a.b.c`` if that is a
    module of the tree under ``root``, else ``a.b``; relative imports are resolved."""
    package = _module_name(path, root).split(".")
    if path.name != "__init__.py":
        package = package[:-1]
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package[:len(package) - node.level + 1] + ([base] if base else []))
            for alias in node.names:
                full = f"{base}.{alias.name}"
                is_module = any((root / full.replace(".", "/")).with_suffix(s).exists() for s in (".py", ""))
                names.add(full if is_module else base)
    return {name for name in names if any(_within(name, p) for p in PACKAGES)}


def import_map(root: Path = ROOT) -> dict[str, set[str]]:
    """Module name -> the modules of ours it imports, for every module of our packages."""
    out = {}
    for top in ("foundation", "planner", "linksim", "verify"):
        for path in sorted((root / top).rglob("*.py")):
            out[_module_name(path, root)] = _imports(path, root)
    return out


def package_of(module: str) -> str:
    return next(p for p in PACKAGES if _within(module, p))


def planner_layer(module: str) -> int:
    """Index of ``module``'s layer in :data:`PLANNER_LAYERS` (the longest matching prefix)."""
    if module == "planner":  # the package itself holds only its version
        return 0
    matches = [(len(prefix), layer) for layer, prefixes in enumerate(PLANNER_LAYERS)
               for prefix in prefixes if _within(module, prefix)]
    if not matches:
        raise AssertionError(f"{module} is in no layer of the planner: add it to PLANNER_LAYERS")
    return max(matches)[1]


def layer_violations(imports: dict[str, set[str]]) -> list[str]:
    """Every import of ``imports`` (module -> imported modules) the layer rule forbids."""
    out = []
    for module, names in sorted(imports.items()):
        own = package_of(module)
        for name in sorted(names):
            other = package_of(name)
            if other != own and other not in ALLOWED[own] and name not in SINGLE_MODULES.get(own, ()):
                out.append(f"{module} ({own}) imports {name} ({other})")
            elif other != own and any(_within(name, private) for private in PRIVATE_MODULES):
                out.append(f"{module} ({own}) imports {name}, private to {other}")
            elif own == other == "planner" and planner_layer(name) > planner_layer(module):
                out.append(f"{module} imports {name}, a layer above it")
    return out


def test_every_package_imports_only_its_layer_or_below():
    assert layer_violations(import_map()) == []


@pytest.mark.parametrize("module, imported", [
    ("planner.scenario", "planner.model.covertness"),  # the scenario below the model
    ("planner.solvers.schemes", "planner.plan"),  # solvers below the plan file
    ("planner.plan", "planner.cli"),
    ("foundation.io", "planner.scenario"),
    ("planner.design", "linksim.montecarlo.check"),
    ("linksim.mavproto.mission_items", "linksim.flight.session"),
    ("linksim.mock_autopilot.vehicle", "planner.plan"),
    ("linksim.flight.session", "linksim.mock_autopilot.vehicle"),  # only the launcher is allowed
    ("linksim.montecarlo.check", "linksim.flight.session"),
    ("linksim.montecarlo.check", "verify.report"),
    ("linksim.montecarlo.cli", "planner.cli"),  # command-line helpers come from foundation.cli
])
def test_the_checker_reports_a_planted_back_import(module, imported):
    assert layer_violations({module: {imported}}) != []


def test_the_checker_allows_what_the_table_allows():
    allowed = {"linksim.flight.session": {"linksim.mock_autopilot.launch", "planner.plan", "foundation.io"},
               "planner.cli": {"planner.certify", "planner.plan", "planner.scenario"},
               "verify.report": {"linksim.montecarlo.check", "planner.plan"}}
    assert layer_violations(allowed) == []


def test_the_checker_reads_a_back_import_inside_a_function(tmp_path):
    (tmp_path / "planner" / "solvers").mkdir(parents=True)
    (tmp_path / "planner" / "__init__.py").write_text("")
    (tmp_path / "planner" / "plan.py").write_text("X = 1\n")
    (tmp_path / "planner" / "solvers" / "__init__.py").write_text("")
    (tmp_path / "planner" / "solvers" / "schemes.py").write_text(
        "def solve():\n    from planner import plan\n    from ..plan import X\n    return plan, X\n")
    found = layer_violations(import_map(tmp_path))
    assert found == ["planner.solvers.schemes imports planner.plan, a layer above it"]


def _too_long(package: str) -> list[str]:
    out = []
    for path in sorted((ROOT / package).rglob("*.py")):
        source = path.read_text(encoding="utf-8")
        where = path.relative_to(ROOT)
        if len(source.splitlines()) > MAX_MODULE_LINES:
            out.append(f"{where}: {len(source.splitlines())} lines")
        for node in ast.walk(ast.parse(source)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    out.append(f"{where}:{node.lineno} {node.name} ({lines} lines)")
    return out


@pytest.mark.parametrize("package", LENGTH_CHECKED)
def test_no_function_over_60_lines_and_no_module_over_450(package):
    assert _too_long(package) == []
