"""The planner on the approximate model (paper section IV-B; docs/planner.md).

Usage::

    from patchdata.planning import make_planner
    planner = make_planner("shape-insertion", seed=0)
    plan = planner.plan(task.observe())
"""

from __future__ import annotations


def make_planner(task_name: str, seed: int = 0):
    """The planner of a task, by unversioned task name (``shape-insertion``, ``door-opening``)."""
    if task_name == "shape-insertion":
        from patchdata.planning.shape_insertion_planner import InsertionPlanner

        return InsertionPlanner(seed=seed)
    if task_name == "door-opening":
        from patchdata.planning.door_planner import DoorPlanner

        return DoorPlanner(seed=seed)
    raise ValueError(f"no planner for task {task_name!r}; planners exist for shape-insertion and door-opening")
