"""The one loader of ``"package.module:attribute"`` entry points.

Registries name what they build by such a string and import it only when it is used, after
Gymnasium's ``register(id=..., entry_point="module:Class")``: the task registry
(:mod:`patchdata.tasks.registry`), the bundle's model types (:data:`patchdata.models.bundle.MODEL_TYPES`)
and the Ray actors' runners (:mod:`recorders.ray_pool`).

Usage::

    from patchdata.entry_points import load_entry_point
    Task = load_entry_point("patchdata.tasks.shape_insertion:ShapeInsertionTask")
"""

from __future__ import annotations

import importlib
from typing import Any


def load_entry_point(entry_point: str) -> Any:
    """The object an entry point string ``"package.module:attribute"`` names."""
    module_name, _, attribute = entry_point.partition(":")
    if not module_name or not attribute:
        raise ValueError(f"entry point {entry_point!r} must look like 'package.module:attribute'")
    return getattr(importlib.import_module(module_name), attribute)
