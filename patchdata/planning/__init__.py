"""The planner on the approximate model (paper section IV-B; docs/planner.md).

Each task's registry entry names its planner (:attr:`patchdata.tasks.TaskSpec.planner`).

Usage::

    from patchdata.planning import make_planner
    planner = make_planner("shape-insertion", seed=(0, 3))
    plan = planner.plan(task.observe())
    to_goal = planner.plan(task.observe(), goal=pose)   # to a grip-site pose instead
"""

from __future__ import annotations

from typing import Any


def make_planner(task_id: str, seed: Any = 0):
    """The registered planner of ``task_id`` (versioned or not)."""
    from patchdata.tasks import spec

    return spec(task_id).make_planner(seed=seed)
