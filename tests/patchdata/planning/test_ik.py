"""Inverse kinematics of the grip site on the approximate model."""

from __future__ import annotations

import numpy as np
import pytest

from patchdata.geometry import Pose
from patchdata.planning.ik import IKConfig, ik_error, solve_ik
from patchdata.planning.world_model import Scene, WorldModel
from patchdata.tasks.base import down_quat


@pytest.fixture(scope="module")
def world() -> WorldModel:
    return WorldModel(Scene())


def test_reaches_poses_of_random_configurations(world):
    rng = np.random.default_rng(0)
    cfg = IKConfig()
    for _ in range(15):
        q_true = rng.uniform(world.limits[:, 0] * 0.8, world.limits[:, 1] * 0.8)
        target = world.grip_pose(q_true)
        q = solve_ik(world, target, world.home, rng, cfg)
        assert q is not None
        pos_err, rot_err = ik_error(world, q, target)
        assert pos_err < cfg.pos_tol_m and rot_err < cfg.rot_tol_rad
        assert world.within_limits(q)


def test_reaches_top_down_poses_over_the_board(world):
    rng = np.random.default_rng(1)
    for x in (-0.05, 0.05):
        for y in (-0.15, 0.0, 0.15):
            for yaw in (-2.0, 0.0, 1.5):
                target = Pose.of([x, y, 0.86], down_quat(yaw))
                q = solve_ik(world, target, world.home, rng)
                assert q is not None, (x, y, yaw)
                assert ik_error(world, q, target)[0] < 5e-4


def test_unreachable_target_gives_none(world):
    target = Pose.of([1.8, 0.0, 1.0], down_quat(0.0))
    assert solve_ik(world, target, world.home, np.random.default_rng(0), IKConfig(restarts=3)) is None


def test_seeded_solutions_repeat(world):
    target = Pose.of([0.05, 0.1, 0.9], down_quat(0.3))
    a = solve_ik(world, target, world.home, np.random.default_rng(5))
    b = solve_ik(world, target, world.home, np.random.default_rng(5))
    assert np.array_equal(a, b)


def test_validity_test_rejects_solutions(world):
    target = Pose.of([0.05, 0.1, 0.9], down_quat(0.3))
    assert solve_ik(world, target, world.home, np.random.default_rng(0), IKConfig(restarts=2), valid=lambda q: False) is None


def test_the_lean_path_gives_the_reference_paths_numbers(world):
    """``speed.lean_ik`` (buffers reused, the target normalised once, LAPACK called directly):
    the same solutions, bit for bit, from the same seeds -- also where an attempt fails."""
    from dataclasses import replace

    from patchdata import speed

    cfg = IKConfig(restarts=3)
    rng = np.random.default_rng(5)
    targets = [world.grip_pose(rng.uniform(world.limits[:, 0] * 0.8, world.limits[:, 1] * 0.8)) for _ in range(8)]
    targets.append(Pose.of([1.5, 0.0, 0.9], down_quat(0.0)))  # out of reach: every attempt fails
    solved = {}
    for lean in (False, True):
        with speed.using(replace(speed.SHIPPED, lean_ik=lean)):
            solved[lean] = [solve_ik(world, t, world.home, np.random.default_rng(i), cfg) for i, t in enumerate(targets)]
    assert solved[True][-1] is None and solved[False][-1] is None
    for a, b in zip(solved[False][:-1], solved[True][:-1]):
        assert a is not None and np.array_equal(a, b)


def test_a_stalled_attempt_ends_early_and_solutions_do_not_change(world, monkeypatch):
    """``speed.ik_stall``: an attempt settled away from its target (here a hand yaw the wrist
    cannot turn to from the home posture, a joint against its limit) stops long before its
    iteration limit, and the solutions of reachable targets are those of attempts run to the
    limit."""
    from dataclasses import replace

    from patchdata import speed
    from patchdata.planning import ik

    calls: list[int] = []
    real = WorldModel.site_jacobian_into

    def counted(self, q, jac):
        calls.append(1)
        return real(self, q, jac)

    monkeypatch.setattr(WorldModel, "site_jacobian_into", counted)
    cfg = IKConfig(restarts=0)
    far = Pose.of([0.05, 0.1, 0.9], down_quat(-2.58))
    iterations = {}
    for stall in (False, True):
        with speed.using(replace(speed.SHIPPED, ik_stall=stall)):
            calls.clear()
            assert ik._attempt(world, far, world.home, world.home, cfg) is None
            iterations[stall] = len(calls)
    assert iterations[False] == cfg.max_iterations
    assert iterations[True] < cfg.max_iterations // 2

    rng = np.random.default_rng(9)
    targets = [world.grip_pose(rng.uniform(world.limits[:, 0] * 0.8, world.limits[:, 1] * 0.8)) for _ in range(8)]
    solved = {}
    for stall in (False, True):
        with speed.using(replace(speed.SHIPPED, ik_stall=stall)):
            solved[stall] = [solve_ik(world, t, world.home, np.random.default_rng(i), IKConfig(restarts=3)) for i, t in enumerate(targets)]
    for a, b in zip(solved[False], solved[True]):
        assert a is not None and np.array_equal(a, b)
