"""An explicit, versioned registry of tasks, after Gymnasium's.

Ids carry a version (``shape-insertion-v0``); an id without one resolves to the newest
registered version. Entry points are strings, imported only when a task is made, so
listing tasks never loads the simulator.

Usage::

    from patchdata.tasks import make, registered
    for spec in registered():
        print(spec.id, spec.n_trials, spec.description)
    task = make("shape-insertion", obstacle=True)
"""

from __future__ import annotations

import importlib
import re
from dataclasses import dataclass, field, replace

_ID = re.compile(r"^(?P<name>[a-z][a-z0-9-]*?)(?:-v(?P<version>\d+))?$")


class UnknownTaskError(KeyError):
    """Raised for an id that names no registered task."""

    def __str__(self) -> str:
        return str(self.args[0])


@dataclass(frozen=True)
class TaskSpec:
    """How to build one registered task."""

    id: str
    entry_point: str
    description: str
    n_trials: int
    supports_obstacle: bool = False
    kwargs: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        """The id without its version."""
        return _ID.match(self.id).group("name")

    @property
    def version(self) -> int:
        """The version number."""
        return int(_ID.match(self.id).group("version"))


_REGISTRY: dict[str, TaskSpec] = {}


def register(id: str, entry_point: str, description: str, n_trials: int, supports_obstacle: bool = False, **kwargs) -> TaskSpec:
    """Register a task under a versioned id such as ``"door-opening-v0"``."""
    match = _ID.match(id)
    if match is None or match.group("version") is None:
        raise ValueError(f"task id {id!r} must look like 'name-v0'")
    if id in _REGISTRY:
        raise ValueError(f"task {id!r} is already registered")
    spec = TaskSpec(id, entry_point, description, n_trials, supports_obstacle, kwargs)
    _REGISTRY[id] = spec
    return spec


def registered() -> list[TaskSpec]:
    """Every registered task, sorted by id."""
    return [_REGISTRY[k] for k in sorted(_REGISTRY)]


def spec(task_id: str) -> TaskSpec:
    """The spec of ``task_id``; an unversioned id means its newest version."""
    if task_id in _REGISTRY:
        return _REGISTRY[task_id]
    match = _ID.match(task_id or "")
    if match and match.group("version") is None:
        versions = [s for s in _REGISTRY.values() if s.name == match.group("name")]
        if versions:
            return max(versions, key=lambda s: s.version)
    valid = ", ".join(sorted({s.name for s in _REGISTRY.values()} | set(_REGISTRY)))
    raise UnknownTaskError(f"unknown task {task_id!r}; valid tasks: {valid}")


def make(task_id: str, **overrides):
    """Build a task. Keyword arguments override fields of its :class:`TaskConfig`."""
    from patchdata.tasks.base import TaskConfig

    s = spec(task_id)
    if overrides.get("obstacle") and not s.supports_obstacle:
        raise ValueError(f"task {s.id} has no obstacle option")
    module_name, class_name = s.entry_point.split(":")
    cls = getattr(importlib.import_module(module_name), class_name)
    config = overrides.pop("config", None) or TaskConfig()
    config = replace(config, **{**s.kwargs, **overrides})
    return cls(config)
