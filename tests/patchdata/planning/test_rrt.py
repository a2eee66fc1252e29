"""Bidirectional RRT with restarts and smoothing, in synthetic spaces and on the robot."""

from __future__ import annotations

import numpy as np
import pytest

from patchdata.geometry import Pose
from patchdata.planning.ik import solve_ik
from patchdata.planning.rrt import interpolate, RRTConfig, birrt, edge_free, path_is_free, path_length, rrt_connect, smooth
from patchdata.planning.world_model import Scene, Shape, WorldModel
from patchdata.tasks.base import down_quat

LIMITS_2D = np.array([[-1.0, 1.0], [-1.0, 1.0]])


def wall_with_gap(q: np.ndarray) -> bool:
    """A wall at x = 0 from y = -1 to 0.6; the only way round is near the top."""
    return bool(abs(q[0]) < 0.1 and q[1] < 0.6)


def test_finds_a_free_path_around_a_wall():
    cfg = RRTConfig(step_rad=0.2, resolution_rad=0.01)
    path = birrt(np.array([-0.6, -0.6]), np.array([0.6, -0.6]), wall_with_gap, LIMITS_2D, cfg, np.random.default_rng(0))
    assert path is not None
    assert np.allclose(path[0], [-0.6, -0.6]) and np.allclose(path[-1], [0.6, -0.6])
    assert path_is_free(path, wall_with_gap, 0.002)
    assert max(q[1] for q in path) > 0.6  # it went round the top


def test_reports_failure_when_the_goal_is_enclosed():
    goal = np.array([0.5, 0.5])

    def shell(q: np.ndarray) -> bool:
        return bool(0.15 < np.linalg.norm(q - goal) < 0.3)

    assert not shell(goal)
    cfg = RRTConfig(restarts=2, iterations=100, step_rad=0.1, resolution_rad=0.01)
    assert birrt(np.array([-0.6, -0.6]), goal, shell, LIMITS_2D, cfg, np.random.default_rng(0)) is None


def test_start_or_goal_in_collision_gives_none():
    cfg = RRTConfig()
    blocked = lambda q: bool(q[0] > 0.5)  # noqa: E731
    assert birrt(np.array([0.0, 0.0]), np.array([0.9, 0.0]), blocked, LIMITS_2D, cfg, np.random.default_rng(0)) is None


def test_smoothing_keeps_paths_free_and_no_longer():
    rng = np.random.default_rng(3)
    cfg = RRTConfig(step_rad=0.1, resolution_rad=0.005)

    def two_walls(q: np.ndarray) -> bool:
        return bool((abs(q[0] + 0.3) < 0.05 and q[1] < 0.5) or (abs(q[0] - 0.3) < 0.05 and q[1] > -0.5))

    for _ in range(5):
        raw = rrt_connect(np.array([-0.8, -0.8]), np.array([0.8, 0.8]), two_walls, LIMITS_2D, cfg, rng)
        assert raw is not None
        smoothed = smooth(raw, two_walls, 100, cfg, rng)
        assert path_is_free(smoothed, two_walls, 0.001)
        assert path_length(smoothed) <= path_length(raw) + 1e-9
        assert np.allclose(smoothed[0], raw[0]) and np.allclose(smoothed[-1], raw[-1])


def test_plans_round_a_box_on_the_robot():
    rng = np.random.default_rng(0)
    free_world = WorldModel(Scene())
    a = solve_ik(free_world, Pose.of([0.0, -0.2, 0.9], down_quat(0.0)), free_world.home, rng)
    b = solve_ik(free_world, Pose.of([0.0, 0.2, 0.9], down_quat(0.0)), a, rng)
    box = Shape.box("wall", (0.12, 0.02, 0.15), Pose.of([0.0, 0.0, 0.9]))
    world = WorldModel(Scene(static=(box,)))
    assert not world.in_collision(a) and not world.in_collision(b)
    assert not edge_free(a, b, world.in_collision, 0.015)
    cfg = RRTConfig()
    path = birrt(a, b, world.in_collision, world.limits, cfg, rng)
    assert path is not None
    assert path_is_free(path, world.in_collision, cfg.resolution_rad)
    # Between two checks at the planner's resolution a finger can graze an unpadded wall by
    # about a millimetre (seen on some CPUs, not others); the planners pad every obstacle by
    # at least 2 mm for this reason. Checked four times finer, nothing goes deeper than that.
    deepest = 0.0
    for q0, q1 in zip(path[:-1], path[1:]):
        for q in interpolate(q0, q1, cfg.resolution_rad / 4):
            deepest = min([deepest] + [c.dist for c in world.contacts(q, penetrating_only=True)])
    assert deepest > -0.002


@pytest.mark.parametrize("resolution", [0.05, 0.01])
def test_edge_check_ends_included(resolution):
    hits = []
    edge_free(np.zeros(2), np.ones(2), lambda q: hits.append(q.copy()) or False, resolution)
    assert np.allclose(hits[-1], [1.0, 1.0])
    assert all(np.max(np.abs(b - a)) <= resolution + 1e-12 for a, b in zip(hits[:-1], hits[1:]))
