"""Simulated Franka Panda tasks, behind an explicit versioned registry.

Usage::

    from patchdata.tasks import make, make_task, registered
    task = make("shape-insertion")
    task = make_task("door-opening", camera_size=64, obstacle=True)  # the obstacle where supported
"""

from patchdata.tasks.registry import TaskSpec, TrialObjects, UnknownTaskError, load_entry_point, make, make_task, register, registered, spec, unregister

register(
    id="shape-insertion-v0",
    entry_point="patchdata.tasks.shape_insertion:ShapeInsertionTask",
    description="Knob-puzzle insertion: 3 shapes x 7 start cells into a 4x2 board (2 mm clearance), optional obstacle",
    n_trials=21,
    supports_obstacle=True,
    planner="patchdata.planning.shape_insertion_planner:InsertionPlanner",
    expert="patchdata.experts.scripted:ScriptedInsertionExpert",
    observed_expert="patchdata.experts.observed:ObservedInsertionExpert",
    outcome="patchdata.tasks.shape_insertion:judge",
    pick_phases=("approach", "descend", "grasp", "lift"),
    probe="patchdata.probes:open_loop_insertion",
    viewer_scene="patchdata.viewer.board_scene:log_board",
    objects="patchdata.tasks.board:trial_objects",
)
register(
    id="door-opening-v0",
    entry_point="patchdata.tasks.door_opening:DoorOpeningTask",
    description="Open a hinged door by its curved, decorative handle (the planner's model has a plain bar)",
    n_trials=10,
    planner="patchdata.planning.door_planner:DoorPlanner",
    expert="patchdata.experts.door_scripted:ScriptedDoorExpert",
    outcome="patchdata.tasks.door_opening:judge",
    pick_phases=("approach", "reach", "grasp"),
    objects="patchdata.tasks.door_opening:trial_objects",
)

__all__ = ["TaskSpec", "TrialObjects", "UnknownTaskError", "load_entry_point", "make", "make_task", "register", "registered", "spec", "unregister"]
