"""Imports go one way: eval -> trainers -> recorders -> patchdata (DESIGN section 2).

Every module's imports, at the top and inside functions, are parsed; a module may import its
own layer and the layers below it. The CLI (``patchdata/cli.py`` and ``patchdata/commands``)
is the one roof allowed to import every layer, and only lazily (inside functions). No two
modules import each other.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = {"patchdata": 0, "recorders": 1, "trainers": 2, "eval": 3}
CLI = ("patchdata/cli.py", "patchdata/commands/")
ENTRY_POINT = re.compile(r"^([a-z_][a-z0-9_]*(?:\.[a-z_][a-z0-9_]*)+):[A-Za-z_][A-Za-z0-9_.]*$")
"""A ``"package.module:attribute"`` string (patchdata.entry_points loads them): an import made at run time."""


def entry_point_modules(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, dotted module) of every entry-point string in ``tree``."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and (match := ENTRY_POINT.match(node.value)):
            out.append((node.lineno, match.group(1)))
    return out


def imported_packages(tree: ast.AST) -> list[tuple[int, str, bool]]:
    """(line, top-level package, at module level) of every import in ``tree``."""
    out = []
    top_level = {id(node) for node in getattr(tree, "body", [])}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        for name in names:
            out.append((node.lineno, name.split(".")[0], id(node) in top_level))
    out += [(line, name.split(".")[0], False) for line, name in entry_point_modules(tree)]  # loaded lazily, when called
    return out


def upward_imports(sources: dict[str, str]) -> list[str]:
    """Violations in ``sources`` (repository-relative path -> module source)."""
    problems = []
    for rel, text in sorted(sources.items()):
        layer = LAYERS[rel.split("/", 1)[0]]
        is_cli = rel.startswith(CLI)
        for line, package, at_top in imported_packages(ast.parse(text, rel)):
            if package not in LAYERS or LAYERS[package] <= layer:
                continue
            if is_cli and not at_top:
                continue
            why = "at module level (the CLI imports upper layers lazily)" if is_cli else f"{rel.split('/')[0]} may not import {package}"
            problems.append(f"{rel}:{line}: imports {package} {why}")
    return problems


def project_sources() -> dict[str, str]:
    """Every Python module of the four packages."""
    out = {}
    for package in LAYERS:
        for path in (ROOT / package).rglob("*.py"):
            out[str(path.relative_to(ROOT))] = path.read_text()
    return out


def test_no_module_imports_an_upper_layer():
    assert upward_imports(project_sources()) == []


@pytest.mark.parametrize(
    "path, source, flagged",
    [
        ("patchdata/bad.py", "from recorders.record import record_session\n", True),
        ("patchdata/bad.py", "def f():\n    import eval.planner_baseline\n", True),
        ("recorders/bad.py", "from trainers import data\n", True),
        ("trainers/ok.py", "from recorders.config import RecorderConfig\nimport patchdata\n", False),
        ("patchdata/commands/bad.py", "from eval import planner_baseline\n", True),
        ("patchdata/commands/ok.py", "def run(args):\n    from eval import planner_baseline\n", False),
        ("eval/ok.py", "import numpy\nfrom trainers import data\n", False),
        ("recorders/bad.py", 'RUNNER = "eval.ray_eval:EvalRunner"\n', True),
        ("eval/ok.py", 'RUNNER = "recorders.ray_record:RecordRunner"\n', False),
    ],
)
def test_the_check_catches_an_upward_import(path, source, flagged):
    sources = project_sources()
    sources[path] = source
    found = [p for p in upward_imports(sources) if p.startswith(path)]
    assert bool(found) == flagged, found


def test_cli_says_it_is_the_roof():
    doc = ast.get_docstring(ast.parse((ROOT / "patchdata/commands/__init__.py").read_text())) or ""
    assert "every layer" in doc and "lazily" in doc


def module_imports(sources: dict[str, str]) -> dict[str, set[str]]:
    """Project modules each module imports (at the top or inside functions), by dotted name;
    ``from package import module`` counts as importing the module."""
    names = {rel[:-3].replace("/", ".").removesuffix(".__init__"): rel for rel in sources}

    def resolve(name: str) -> str | None:
        while name and name not in names:
            name = name.rpartition(".")[0]
        return name or None

    out: dict[str, set[str]] = {}
    for module, rel in names.items():
        found = set()
        for node in ast.walk(ast.parse(sources[rel], rel)):
            if isinstance(node, ast.Import):
                found |= {resolve(alias.name) for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found |= {resolve(f"{node.module}.{alias.name}") if f"{node.module}.{alias.name}" in names else resolve(node.module) for alias in node.names}
        found |= {resolve(name) for _, name in entry_point_modules(ast.parse(sources[rel], rel))}
        out[module] = found - {None, module}
    return out


def two_module_cycles(sources: dict[str, str]) -> set[tuple[str, str]]:
    """Pairs of modules that import each other."""
    graph = module_imports(sources)
    return {(a, b) for a, targets in graph.items() for b in targets if a < b and a in graph.get(b, set())}


def test_no_two_modules_import_each_other():
    assert two_module_cycles(project_sources()) == set()


def test_the_cycle_check_sees_imports_inside_functions():
    sources = {"patchdata/a.py": "def f():\n    from patchdata import b\n", "patchdata/b.py": "import patchdata.a\n", "patchdata/__init__.py": ""}
    assert two_module_cycles(sources) == {("patchdata.a", "patchdata.b")}


def test_the_cycle_check_sees_entry_point_strings():
    sources = {"patchdata/a.py": 'LOADER = "patchdata.b:Thing"\n', "patchdata/b.py": "import patchdata.a\n", "patchdata/__init__.py": ""}
    assert two_module_cycles(sources) == {("patchdata.a", "patchdata.b")}
