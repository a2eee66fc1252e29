"""The viewer's Panda comes from its cache file as it was built; a damaged file is rebuilt."""

from __future__ import annotations

import mujoco
import numpy as np

from patchdata.viewer.robot_cache import cache_key, cached_robot, load_robot
from patchdata.viewer.robot_meshes import ARM_DETAIL, GHOST_DETAIL


def _assert_same_robot(a, b, detail) -> None:
    assert a.link_names == b.link_names and a.joint_names == b.joint_names
    for x, y in zip(a.meshes(detail), b.meshes(detail)):
        assert x.body == y.body
        for name in ("vertices", "faces", "normals", "colors"):
            np.testing.assert_array_equal(getattr(x, name), getattr(y, name))
    q = np.random.default_rng(1).uniform(a.model.jnt_range[:, 0], a.model.jnt_range[:, 1], size=(5, a.model.nq))
    for pa, pb in zip(a.link_poses(q), b.link_poses(q)):
        np.testing.assert_array_equal(pa, pb)
    np.testing.assert_array_equal(a.grip_positions(q), b.grip_positions(q))


def test_cached_robot_is_the_built_one_and_is_read_back(tmp_path, monkeypatch):
    import patchdata.planning.world_model as world_model

    monkeypatch.setenv("PATCHDATA_VIEWER_CACHE", str(tmp_path))
    built = cached_robot((GHOST_DETAIL,))
    (path,) = tmp_path.glob("panda-*.npz")
    assert path.name == f"panda-{cache_key((GHOST_DETAIL,))}.npz"
    monkeypatch.setattr(world_model, "robot_xml", lambda *a: (_ for _ in ()).throw(AssertionError("rebuilt instead of read")))
    loaded = cached_robot((GHOST_DETAIL,))
    _assert_same_robot(built, loaded, GHOST_DETAIL)
    assert isinstance(loaded.model, mujoco.MjModel) and loaded.moving.tolist() == built.moving.tolist()
    assert cache_key((GHOST_DETAIL,)) != cache_key((ARM_DETAIL, GHOST_DETAIL))


def test_a_damaged_cache_file_is_rebuilt(tmp_path, monkeypatch):
    monkeypatch.setenv("PATCHDATA_VIEWER_CACHE", str(tmp_path))
    path = tmp_path / f"panda-{cache_key((GHOST_DETAIL,))}.npz"
    path.write_bytes(b"not a zip file")
    robot = cached_robot((GHOST_DETAIL,))
    _assert_same_robot(robot, load_robot(path), GHOST_DETAIL)


def test_cache_can_be_switched_off(tmp_path, monkeypatch):
    monkeypatch.setenv("PATCHDATA_VIEWER_CACHE", "off")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cached_robot((GHOST_DETAIL,)).meshes(GHOST_DETAIL)
    assert not any(tmp_path.rglob("*.npz"))
