"""Rendering speed-ups: culling is exact; the coarse render copy follows the physics."""

from __future__ import annotations

import numpy as np
import pytest

from patchdata import speed
from patchdata.rendering import CameraRig
from patchdata.spaces import CAMERA_SOURCES, CAMERAS


def _moves(task, steps: int = 12):
    rng = np.random.default_rng(3)
    for _ in range(steps):
        action = task.hold_action()
        action[:3] = rng.normal(0.0, 0.01, 3)
        task.step(action)
        yield


def test_culling_leaves_every_image_bit_identical(obstacle_task):
    task = obstacle_task
    task.reset(trial=9, seed=0)
    culled_any = False
    for _ in _moves(task):
        for camera in CAMERAS:
            with speed.using(speed.REFERENCE):
                full = task.render(camera)
            assert np.array_equal(task.render(camera), full), camera
            model, data = task.cameras._drawn
            culled_any |= len(task.cameras._culled(model, data, camera, 1.0)) > 0
    assert culled_any, "no camera culled anything: the test shows nothing"


def test_the_coarse_copy_draws_the_scene_the_physics_is_in(obstacle_task):
    """The copy's pictures match full meshes drawn from the physics model itself, but for the
    robot's silhouette: the obstacle, the hidden plugs and the arm are where the physics has them."""
    import mujoco

    task = obstacle_task
    assert task.cameras.render_copy is not None and task.cameras.render_copy.faces < 120_000
    size = task.cameras.cameras["overhead"]
    full = CameraRig(task.sim.model._model, task.sim.data._data, {c: size for c in CAMERAS}, sources=CAMERA_SOURCES, antialiasing=task.cameras.antialiasing)
    try:
        for trial in (2, 16):
            task.reset(trial=trial, seed=1)
            for _ in _moves(task, 6):
                pass
            mujoco.mj_forward(task.sim.model._model, task.sim.data._data)  # body frames of the current qpos, as the copy computes them
            for camera in CAMERAS:
                coarse, exact = task.render(camera).astype(int), full.render(camera).astype(int)
                far = np.abs(coarse - exact).max(axis=2) > 48
                assert far.mean() < 0.02, f"trial {trial} {camera}: {far.mean():.3f} of the pixels differ"
    finally:
        full.close()


@pytest.mark.parametrize("antialiasing", ["supersample", "multisample"])
def test_both_antialiasing_modes_give_upright_images_of_the_size(insertion_task, antialiasing):
    task = insertion_task
    task.reset(trial=0, seed=0)
    rig = CameraRig(task.sim.model._model, task.sim.data._data, {"overhead": (24, 40)}, antialiasing=antialiasing)
    try:
        image = rig.render("overhead")
    finally:
        rig.close()
    assert image.shape == (24, 40, 3) and image.dtype == np.uint8 and image.std() > 5


def test_unknown_antialiasing_is_refused(insertion_task):
    with pytest.raises(ValueError, match="antialiasing"):
        CameraRig(insertion_task.sim.model._model, insertion_task.sim.data._data, {"overhead": (8, 8)}, antialiasing="fxaa")
