"""The one "module:attr" loader, used by the task registry, the bundle's model types and the Ray runners."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from patchdata.entry_points import load_entry_point

ROOT = Path(__file__).resolve().parents[2]


def test_it_loads_what_the_string_names():
    from patchdata.models.bundle import MODEL_TYPES

    assert load_entry_point("pathlib:Path") is Path
    for entry in filter(None, MODEL_TYPES.values()):  # "": loaded otherwise (lerobot, parts)
        assert callable(load_entry_point(entry)), entry


@pytest.mark.parametrize("bad", ["pathlib", "pathlib:", ":Path", ""])
def test_a_malformed_string_is_refused(bad):
    with pytest.raises(ValueError, match="must look like 'package.module:attribute'"):
        load_entry_point(bad)


def test_no_other_module_splits_an_entry_point_itself():
    """importlib.import_module appears only in the loader (and the CLI, which imports its command modules)."""
    users = []
    for package in ("patchdata", "recorders", "trainers", "eval"):
        for path in (ROOT / package).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Attribute) and node.attr == "import_module":
                    users.append(str(path.relative_to(ROOT)))
    assert sorted(set(users)) == ["patchdata/cli.py", "patchdata/entry_points.py"]
