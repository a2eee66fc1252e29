"""Simulated Franka Panda tasks, behind an explicit versioned registry.

Usage::

    from patchdata.tasks import make, registered
    task = make("shape-insertion")
"""

from patchdata.tasks.registry import TaskSpec, UnknownTaskError, make, register, registered, spec

register(
    id="shape-insertion-v0",
    entry_point="patchdata.tasks.shape_insertion:ShapeInsertionTask",
    description="Knob-puzzle insertion: 3 shapes x 7 start cells into a 4x2 board (2 mm clearance), optional obstacle",
    n_trials=21,
    supports_obstacle=True,
)
register(
    id="door-opening-v0",
    entry_point="patchdata.tasks.door_opening:DoorOpeningTask",
    description="Open a hinged door by its curved, decorative handle (the planner's model has a plain bar)",
    n_trials=10,
)

__all__ = ["TaskSpec", "UnknownTaskError", "make", "register", "registered", "spec"]
