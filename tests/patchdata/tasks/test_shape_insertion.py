"""The shape-insertion scene: geometry, cameras aimed at the board, plugs and obstacle."""

from __future__ import annotations

import numpy as np

from patchdata.tasks import board
from patchdata.tasks.shape_insertion import PIECE_RGBA


def test_images_are_upright_and_show_the_piece(insertion_task):
    task = insertion_task
    task.reset(trial=3, seed=0)
    shape = task.trial.shape
    red, green, blue, _ = PIECE_RGBA[shape]
    assert red > max(green, blue) + 0.5, "this check needs a red piece in trial 3"
    centre = task.piece_pose(shape).position + [0, 0, board.PIECE_THICKNESS]
    for camera in ("overhead", "angled"):
        image = task.render(camera).astype(float)
        row, col = task.cameras.project(camera, centre)
        patch = image[max(row - 2, 0) : row + 3, max(col - 2, 0) : col + 3].reshape(-1, 3)
        # around the projected centre the image shows the red piece
        red_dominant = patch[:, 0] - patch[:, 1:].mean(axis=1)
        assert red_dominant.max() > 60, f"{camera}: piece not where projection says"
        # and the same pixels of the image flipped upside down do not
        flipped = image[::-1]
        patch_f = flipped[max(row - 2, 0) : row + 3, max(col - 2, 0) : col + 3].reshape(-1, 3)
        assert (patch_f[:, 0] - patch_f[:, 1:].mean(axis=1)).max() < red_dominant.max()


def test_only_the_goal_slot_is_open(insertion_task):
    task = insertion_task
    for trial in (0, 7, 14):
        task.reset(trial=trial, seed=0)
        model = task.sim.model._model
        for shape in board.SHAPES:
            contype = {int(model.geom_contype[g]) for g in task.env.plug_geom_ids[shape]}
            assert contype == ({0} if shape == task.trial.goal_cell else {1})


def test_piece_starts_flat_on_its_start_cell(insertion_task):
    task = insertion_task
    for trial in range(0, 21, 4):
        task.reset(trial=trial, seed=3)
        t = task.trials[trial]
        pose = task.piece_pose(t.shape)
        expected = board.cell_center(t.start_cell)
        assert np.linalg.norm(pose.position[:2] - expected) < 0.01
        assert abs(pose.position[2] - (0.8 + board.BOARD_HEIGHT)) < 0.002
        assert task.outcome().reason == "not_in_slot"


def test_obstacle_stands_between_start_and_goal(obstacle_task):
    task = obstacle_task
    task.reset(trial=4, seed=0)
    pose = task.obstacle_pose()
    placement = board.obstacle_placement(task.trial)
    assert np.allclose(pose.position[:2], np.array(placement.center_xy), atol=1e-6)
    assert abs(pose.position[2] - (0.8 + board.BOARD_HEIGHT + board.OBSTACLE_SIZE[2] / 2)) < 1e-6
    assert "obstacle/box" in task.observe().objects


def test_pushing_into_the_obstacle_is_detected(obstacle_task):
    from patchdata.motion import move_to
    from patchdata.tasks.base import down_quat

    task = obstacle_task
    task.reset(trial=4, seed=0)
    assert not task.hit_obstacle
    target = task.obstacle_pose().position + [0, 0, 0.0]
    move_to(task, target + [0, 0, 0.12], down_quat(0.0), -1.0, max_steps=80)
    move_to(task, target, down_quat(0.0), -1.0, max_steps=60)
    assert task.hit_obstacle
    assert task.outcome().reason == "hit_obstacle"
