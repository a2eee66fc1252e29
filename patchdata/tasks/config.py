"""The simulation settings every task shares (:class:`TaskConfig`).

Its own module, apart from :mod:`patchdata.tasks.base` (robosuite, rendering), so that the
registry's :func:`patchdata.tasks.make` builds a config without importing the task interface;
``patchdata.tasks.base.TaskConfig`` names the same class.

Usage::

    from patchdata.tasks.config import TaskConfig
    config = dataclasses.replace(TaskConfig(), camera_height=64, camera_width=64)
"""

from __future__ import annotations

from dataclasses import dataclass, field

from patchdata.config import DictConfig
from patchdata.perception import PerceptionConfig


@dataclass(frozen=True)
class TaskConfig(DictConfig):
    """Simulation settings shared by all tasks."""

    obstacle: bool = False
    control_freq: int = 20
    camera_height: int = 128
    camera_width: int = 128
    max_step_m: float = 0.03
    """Largest end-effector translation one action may ask for."""
    max_lead_m: float = 0.02
    """Largest distance of the commanded position from the measured one."""
    settle_steps: int = 10
    """Control steps run after a reset so that objects come to rest."""
    gripper_kp: float = 3500.0
    """Stiffness (N/m) of each finger's position servo. robosuite's 1000 N/m closes a finger on
    a 12 mm knob with about 6 N, under which a piece pressed on the board turns and creeps in the
    fingers; 3500 N/m gives about 20 N a finger, within the Panda hand's 70 N continuous grasp."""
    gripper_force_limit_n: float = 35.0
    """Largest force of one finger (the Panda hand: 70 N continuous for both)."""
    noslip_iterations: int = 5
    """MuJoCo's no-slip solver iterations: without them soft contacts let a grasped object
    creep under a steady load (millimetres per second), which a real grasp does not."""
    render_mesh_cell_m: float = 0.004
    """Cameras draw the robot's visual meshes coarsened by vertex clustering to this cell size
    (0: robosuite's full meshes, 167k triangles); physics is unaffected
    (:mod:`patchdata.render_model`)."""
    antialiasing: str = "supersample"
    """``supersample`` (render at twice the size, average 2 x 2 blocks) or ``multisample``
    (MuJoCo's 4x MSAA, what sessions recorded before had; :mod:`patchdata.rendering`)."""
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
