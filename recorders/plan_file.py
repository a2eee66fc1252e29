"""Recording plans: the (trial, reset seed) pairs a session records, in order, as one JSON file.

``patchdata suggest`` writes one (:mod:`eval.suggest`); ``patchdata record --plan FILE``
records exactly its episodes instead of the usual sequence (episodes cycling through the
trials, each with its own seed); everything else about recording is unchanged. The file::

    {
      "kind": "patchdata-recording-plan", "version": 1,
      "task": "shape-insertion-v0", "obstacle": false,
      "episodes": [{"trial": 7, "seed": 2000000, "score": 1.62, "why": "..."}, ...],
      ...                      (the writer's own provenance: bundle, sessions, scores)
    }

Only ``kind``, ``version``, ``task``, ``obstacle`` and each episode's ``trial`` and ``seed``
are read; the rest is for people.

Usage::

    write_plan(Path("runs/next.json"), RecordingPlan("shape-insertion-v0", False, ((7, 2000000),)))
    plan = read_plan(Path("runs/next.json"))
    RecorderConfig(task=plan.task, episodes=len(plan.episodes), plan=plan.episodes)
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

PLAN_KIND = "patchdata-recording-plan"
PLAN_VERSION = 1


class PlanFileError(ValueError):
    """A plan file that cannot be read or used; the message names the problem and the fix."""


@dataclass(frozen=True)
class RecordingPlan:
    """The episodes to record, in order, and the task they are meant for."""

    task: str
    obstacle: bool
    episodes: tuple[tuple[int, int], ...]
    """``(trial, reset seed)`` of each episode."""
    details: tuple[dict, ...] = ()
    """Per episode, what the writer adds to it (score, why): written beside trial and seed."""
    extra: dict = field(default_factory=dict)
    """Top-level provenance the writer keeps in the file (bundle, sessions, config)."""

    def to_dict(self) -> dict:
        """The JSON document."""
        details = self.details or tuple({} for _ in self.episodes)
        episodes = [{"trial": int(t), "seed": int(s), **d} for (t, s), d in zip(self.episodes, details)]
        return {"kind": PLAN_KIND, "version": PLAN_VERSION, "task": self.task, "obstacle": bool(self.obstacle), **self.extra, "episodes": episodes}


def write_plan(path: Path, plan: RecordingPlan) -> Path:
    """Write ``plan`` to ``path`` atomically (a temporary file, then renamed)."""
    from patchdata.files import atomic_write

    path = Path(path)
    return atomic_write(path, json.dumps(plan.to_dict(), indent=1) + "\n", temp=path.with_name(f".{path.name}.tmp"))


def read_plan(path: Path) -> RecordingPlan:
    """The plan in ``path``; PlanFileError (one line) if it is missing, damaged or not a plan."""
    path = Path(path)
    fix = "give a file `patchdata suggest --out` wrote"
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise PlanFileError(f"no plan file at {path}; {fix}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise PlanFileError(f"cannot read the plan file {path} ({exc}); {fix}") from None
    except json.JSONDecodeError as exc:
        raise PlanFileError(f"the plan file {path} is not valid JSON ({exc}); {fix}, or write it again") from None
    if not isinstance(doc, dict) or doc.get("kind") != PLAN_KIND:
        raise PlanFileError(f'{path} is not a recording plan (no "kind": "{PLAN_KIND}"); {fix}')
    if doc.get("version") != PLAN_VERSION:
        raise PlanFileError(f"{path} is a version {doc.get('version')!r} plan, this patchdata reads version {PLAN_VERSION}; use the patchdata that wrote it")
    episodes = doc.get("episodes")
    if not isinstance(episodes, list) or not episodes:
        raise PlanFileError(f"{path} lists no episodes; {fix}")
    pairs = []
    for i, entry in enumerate(episodes):
        try:
            trial, seed = entry["trial"], entry["seed"]
            if isinstance(trial, bool) or isinstance(seed, bool) or int(trial) != trial or int(seed) != seed or trial < 0 or seed < 0:
                raise ValueError
        except (KeyError, TypeError, ValueError):
            raise PlanFileError(f"{path}: episode {i} needs a non-negative integer trial and seed, got {entry!r}; {fix}") from None
        pairs.append((int(trial), int(seed)))
    task = doc.get("task")
    if not isinstance(task, str) or not task:
        raise PlanFileError(f"{path} names no task; {fix}")
    details = tuple({k: v for k, v in e.items() if k not in ("trial", "seed")} for e in episodes)
    extra = {k: v for k, v in doc.items() if k not in ("kind", "version", "task", "obstacle", "episodes")}
    return RecordingPlan(task, bool(doc.get("obstacle", False)), tuple(pairs), details, extra)
