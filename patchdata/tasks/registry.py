"""An explicit, versioned registry of tasks, after Gymnasium's.

Ids carry a version (``shape-insertion-v0``); an id without one resolves to the newest
registered version. A spec names every part that goes with its task as an entry point
string (``"module:attribute"``), imported only when used, so listing tasks never loads the
simulator: the task class, its planner, its default (scripted) expert, its outcome
classifier, and optionally its open-loop probe and its viewer scene. Adding a task is one
module and one :func:`register` call; nothing outside the registry asks a task's name.

Usage::

    from patchdata.tasks import make, registered, spec
    for s in registered():
        print(s.id, s.n_trials, s.description)
    task = make("shape-insertion", obstacle=True)
    task.spec.id                                 # 'shape-insertion-v0'
    planner = task.spec.make_planner(seed=(0, 3))
    expert = task.spec.make_expert(task)
    task.outcome()                               # task.spec's outcome classifier
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

from patchdata.entry_points import load_entry_point

_ID = re.compile(r"^(?P<name>[a-z][a-z0-9-]*?)(?:-v(?P<version>\d+))?$")


class UnknownTaskError(KeyError):
    """Raised for an id that names no registered task."""

    def __str__(self) -> str:
        return str(self.args[0])


class TrialObjects(NamedTuple):
    """The perceived objects a trial is about: what every recorded episode's metadata names
    (``target_key``; ``held_object`` and ``held_yaw_period``) and what learned models express
    poses relative to (:meth:`patchdata.tasks.base.Task.target_key`, ``held_object``)."""

    target: str
    """The object the trial's goal is defined on (e.g. ``"slot/circle"``)."""
    held: tuple[str, float] | None
    """The object carried to the target and the turn (radians) that maps it onto itself, or None."""

    def metadata(self) -> dict[str, str]:
        """The episode metadata entries that record them (MCAP metadata values are strings)."""
        out = {"target_key": self.target}
        if self.held is not None:
            out.update(held_object=self.held[0], held_yaw_period=repr(float(self.held[1])))
        return out

    @classmethod
    def from_metadata(cls, metadata: dict[str, str]) -> "TrialObjects | None":
        """The objects an episode's metadata records (None for an episode recorded before it did)."""
        if "target_key" not in metadata:
            return None
        held = (metadata["held_object"], float(metadata["held_yaw_period"])) if "held_object" in metadata else None
        return cls(metadata["target_key"], held)


@dataclass(frozen=True)
class TaskSpec:
    """How to build one registered task, and the parts that go with it."""

    id: str
    entry_point: str
    """The task class (a :class:`~patchdata.tasks.base.Task` subclass)."""
    description: str
    n_trials: int
    supports_obstacle: bool = False
    planner: str | None = None
    """Planner class, constructed as ``Planner(seed=...)``; it has ``plan(obs, goal=None)``."""
    expert: str | None = None
    """Default scripted expert class, constructed as ``Expert(task, config=None)``; its
    ``actions()`` yields ``(intended action, segment)`` (see :mod:`patchdata.control`)."""
    observed_expert: str | None = None
    """An expert whose skill segment acts only on what the learned skill observes (constructed
    like ``expert``); where a task has one it is the default demonstrator, because a skill can
    imitate only what its inputs can explain."""
    outcome: str | None = None
    """Outcome classifier: a function ``judge(task) -> Outcome`` on the true state."""
    pick_phases: tuple[str, ...] = ()
    """Plan phases a full-demo episode keeps before the expert takes over (the grasp)."""
    probe: str | None = None
    """Optional open-loop probe ``probe(task, poses=...)`` (``patchdata trial``)."""
    viewer_scene: str | None = None
    """Optional ``log_scene(rec, ...)`` drawing the task's static scene in Rerun."""
    objects: str | None = None
    """Function ``objects(trial) -> TrialObjects``: the perceived objects of a trial."""
    kwargs: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        """The id without its version."""
        return _ID.match(self.id).group("name")

    @property
    def version(self) -> int:
        """The version number."""
        return int(_ID.match(self.id).group("version"))

    def task_class(self) -> type:
        """The task class."""
        return load_entry_point(self.entry_point)

    def make_planner(self, seed: Any = 0):
        """A new planner for this task, or ValueError if the task has none."""
        if self.planner is None:
            raise ValueError(f"task {self.id} has no planner")
        return load_entry_point(self.planner)(seed=seed)

    def make_expert(self, task, config=None):
        """The task's scripted expert on ``task``, or ValueError if it has none."""
        if self.expert is None:
            raise ValueError(f"task {self.id} has no scripted expert")
        return load_entry_point(self.expert)(task, config)

    @property
    def default_expert(self) -> str:
        """``observed`` where the task has such an expert, else ``scripted``."""
        return "observed" if self.observed_expert is not None else "scripted"

    def make_observed_expert(self, task, config=None, search: Any = None):
        """The task's observation-only expert on ``task`` (``search``: its
        :class:`~patchdata.experts.observed.SearchConfig`, None for the defaults), or ValueError
        if it has none."""
        if self.observed_expert is None:
            raise ValueError(f"task {self.id} has no observation-only expert; use the scripted one")
        return load_entry_point(self.observed_expert)(task, config, search)

    def trial_objects(self, trial: int) -> TrialObjects:
        """The perceived objects of ``trial`` (ValueError if the task names none)."""
        if self.objects is None:
            raise ValueError(f"task {self.id} names no target object")
        return load_entry_point(self.objects)(trial)

    def judge(self, task):
        """The outcome of ``task``'s current true state."""
        if self.outcome is None:
            raise ValueError(f"task {self.id} has no outcome classifier")
        return load_entry_point(self.outcome)(task)


_REGISTRY: dict[str, TaskSpec] = {}


def register(id: str, entry_point: str, description: str, n_trials: int, supports_obstacle: bool = False, **parts) -> TaskSpec:
    """Register a task under a versioned id such as ``"door-opening-v0"``.

    ``parts`` are the other :class:`TaskSpec` fields (``planner``, ``expert``, ``outcome``,
    ``pick_phases``, ``probe``, ``viewer_scene``, ``objects``) and ``kwargs`` for the task's config.
    """
    match = _ID.match(id)
    if match is None or match.group("version") is None:
        raise ValueError(f"task id {id!r} must look like 'name-v0'")
    if id in _REGISTRY:
        raise ValueError(f"task {id!r} is already registered")
    spec = TaskSpec(id, entry_point, description, n_trials, supports_obstacle, **parts)
    _REGISTRY[id] = spec
    return spec


def unregister(id: str) -> None:
    """Remove a registered task (for throwaway tasks in tests)."""
    _REGISTRY.pop(id, None)


def spec_of_class(cls: type) -> TaskSpec | None:
    """The registered spec whose entry point is ``cls`` (None if there is none)."""
    name = f"{cls.__module__}:{cls.__qualname__}"
    matches = [s for s in _REGISTRY.values() if s.entry_point == name]
    return max(matches, key=lambda s: s.version) if matches else None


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


def make_task(task_id: str, camera_size: int | None = None, obstacle: bool = False, **overrides):
    """The task the recorder, the evaluator and the commands build: square cameras of
    ``camera_size`` pixels (None: the :class:`TaskConfig` default) and ``obstacle`` where the
    task supports one (a task without an obstacle option ignores it).

    Other keyword arguments override :class:`TaskConfig` fields, as in :func:`make`.
    """
    if camera_size is not None:
        overrides.update(camera_height=camera_size, camera_width=camera_size)
    if spec(task_id).supports_obstacle:
        overrides["obstacle"] = obstacle
    return make(task_id, **overrides)


def make(task_id: str, **overrides):
    """Build a task, with its spec stamped on it as ``task.spec`` (Gymnasium's ``env.spec``).

    Keyword arguments override fields of its :class:`TaskConfig`.
    """
    from patchdata.tasks.config import TaskConfig

    s = spec(task_id)
    if overrides.get("obstacle") and not s.supports_obstacle:
        raise ValueError(f"task {s.id} has no obstacle option")
    cls = s.task_class()
    config = overrides.pop("config", None) or TaskConfig()
    config = replace(config, **{**s.kwargs, **overrides})
    return cls(config, spec=s)
