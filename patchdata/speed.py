"""Switches for patchdata's exact speed-ups, so that benchmarks and tests can run the reference paths.

Every speed-up listed here gives bit-identical results to the path it replaces (the same
``(trial, seed)`` gives the same episode); the reference path stays in the code so that a test
can prove it and ``benchmarks/profile_episode.py --compare`` can measure the ratio in one
run. Changes that alter what is simulated or drawn are task settings instead
(:class:`patchdata.tasks.base.TaskConfig`), recorded with every session.

Usage::

    from patchdata import speed
    with speed.using(speed.REFERENCE):
        ...                         # robosuite's own step, no camera culling, ...
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass, replace


@dataclass(frozen=True)
class SpeedSettings:
    """Which exact speed-ups are on (all on by default)."""

    cull_cameras: bool = True
    """Cameras skip the geoms wholly outside their view (:mod:`patchdata.render_model`)."""
    lean_substeps: bool = True
    """Tasks step robosuite's controller with fewer Python layers (:mod:`patchdata.tasks.substeps`)."""
    fast_rotations: bool = True
    """Single rotations skip scipy's array-API layer (:mod:`patchdata.rotations`)."""
    fast_forest: bool = True
    """Forests average their trees directly (:mod:`patchdata.models.forest_predict`)."""
    lean_ik: bool = True
    """The planner's inverse kinematics reuses its buffers and the target's rotation between
    iterations and calls numpy's 6 x 6 solvers without their wrappers (:mod:`patchdata.planning.ik`)."""
    ik_stall: bool = True
    """An inverse-kinematics attempt that has settled in a local minimum away from its target
    ends there instead of creeping to its iteration limit (``IKConfig.stall_step_rad``). The one
    switch here that is not exact by construction: an attempt could in principle leave such a
    minimum later. Measured plan-identical instead (``benchmarks/planning_speed.py --compare``,
    docs/performance.md); off, every attempt runs to the limit."""
    skip_empty_embedding: bool = True
    """lerobot's writer skips its per-frame image embedding when no column holds images
    (:mod:`patchdata.dataset.lerobot_embed`)."""


SHIPPED = SpeedSettings()
"""What patchdata runs."""
REFERENCE = SpeedSettings(
    cull_cameras=False, lean_substeps=False, fast_rotations=False, fast_forest=False, lean_ik=False, ik_stall=False, skip_empty_embedding=False
)
"""Every speed-up off: the paths the speed-ups are checked against."""

_current = SHIPPED


def current() -> SpeedSettings:
    """The settings in force."""
    return _current


@contextlib.contextmanager
def using(settings: SpeedSettings) -> Iterator[SpeedSettings]:
    """Run the block with ``settings`` (restored afterwards)."""
    global _current
    previous, _current = _current, settings
    try:
        yield settings
    finally:
        _current = previous


def task_overrides(settings: SpeedSettings) -> dict:
    """Task settings that go with ``settings`` in a before/after comparison: the reference run
    also renders the full-detail meshes with MuJoCo's multisampling (changes to the images, so
    task settings)."""
    return {} if settings == SHIPPED else {"render_mesh_cell_m": 0.0, "antialiasing": "multisample"}


__all__ = ["REFERENCE", "SHIPPED", "SpeedSettings", "current", "replace", "task_overrides", "using"]
