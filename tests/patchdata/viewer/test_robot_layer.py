"""The robot in the viewer: link meshes and poses from the recorded state, the planner's arm, the arms at a surprise.

The poses in the saved file are checked against MuJoCo's forward kinematics of the task's
own simulator model on the recorded state, and the planner's arm against the planner's own
world model (:class:`patchdata.planning.world_model.WorldModel`) at the plan's waypoints.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from rrd_tools import rrd_column, rrd_rows, rrd_static

from patchdata.viewer import entities as E
from patchdata.viewer.robot_cache import panda
from patchdata.viewer.robot_model import ARM_DETAIL, GHOST_DETAIL

MOVING_LINKS = (
    "robot0_link1",
    "robot0_link2",
    "robot0_link3",
    "robot0_link4",
    "robot0_link5",
    "robot0_link6",
    "robot0_link7",
    "gripper0_right_right_gripper",
    "gripper0_right_leftfinger",
    "gripper0_right_rightfinger",
)
FIXED_LINKS = ("robot0_link0", "fixed_mount0_torso", "fixed_mount0_pedestal")
TOLERANCE_M = 1e-6


def _poses(path, entity: str, static: bool = False) -> dict:
    """frame -> (translation, quaternion xyzw) of a Transform3D entity in an .rrd file."""
    translations = dict(rrd_column(path, entity, "Transform3D:translation", static))
    quaternions = dict(rrd_column(path, entity, "Transform3D:quaternion", static))
    assert translations.keys() == quaternions.keys()
    return {f: (np.array(translations[f][0]), np.array(quaternions[f][0])) for f in translations}


def _assert_pose(translation, quat_xyzw, xpos, xquat_wxyz, what: str) -> None:
    np.testing.assert_allclose(translation, xpos, atol=TOLERANCE_M, err_msg=what)
    q = np.asarray(xquat_wxyz)[[1, 2, 3, 0]]
    q = q if np.dot(q, quat_xyzw) >= 0 else -q  # q and -q are the same rotation
    np.testing.assert_allclose(quat_xyzw, q, atol=TOLERANCE_M, err_msg=what)


def _sample(n: int, k: int = 12) -> list[int]:
    return sorted(set(np.linspace(0, n - 1, k).round().astype(int).tolist()))


def test_viewer_robot_is_the_simulators_robot_in_both_tasks(task_model):
    robot = panda()
    assert robot.link_names == (FIXED_LINKS[0], *MOVING_LINKS, *FIXED_LINKS[1:])
    rng = np.random.default_rng(0)
    for task_id in ("shape-insertion-v0", "door-opening-v0"):
        m = task_model(task_id)
        d = mujoco.MjData(m)
        for name, address in zip(robot.joint_names, robot.qpos_address):
            assert m.jnt_qposadr[m.joint(name).id] == address, (task_id, name)  # the robot's joints lead qpos
        bodies = [m.body(name).id for name in robot.link_names]
        for _ in range(5):
            q = np.concatenate([rng.uniform(m.jnt_range[:7, 0], m.jnt_range[:7, 1]), [0.02, -0.02]])
            d.qpos[:] = m.qpos0
            d.qpos[robot.qpos_address] = q
            mujoco.mj_kinematics(m, d)
            pos, quat = robot.link_poses(q)
            np.testing.assert_array_equal(pos[0], d.xpos[bodies])
            np.testing.assert_array_equal(quat[0], d.xquat[bodies][:, [1, 2, 3, 0]])


def test_saved_rrd_holds_every_link_of_the_arm_and_the_planners_arm(saved_rrd, episode):
    static, rows = rrd_static(saved_rrd), rrd_rows(saved_rrd)
    n = episode.n_frames
    for link in MOVING_LINKS + FIXED_LINKS:
        assert f"/{E.ROBOT_ARM}/{link}" in static, link
    for link in MOVING_LINKS:
        assert rows[f"/{E.ROBOT_ARM}/{link}"] == list(range(n)), link
    shown, hidden = _ghost_frames(episode)
    assert len(shown) > 1 and shown[0] == 0 and len(hidden) == 1  # the plan from frame 0, then the expert
    for link in MOVING_LINKS:
        assert f"/{E.ROBOT_GHOST}/{link}" in static, link
        assert rows[f"/{E.ROBOT_GHOST}/{link}"] == sorted(shown + hidden), link
    assert rows[f"/{E.PLAN_GRIP_PATH}"] == [r["frame_index"] for r in episode.plans]
    surprises = [r["frame_index"] for r in episode.transitions if r["transition"]["label"] != "expected" and r["frame_index"] < n]
    for entity in (E.ROBOT_UNEXPECTED_EXPECTED, E.ROBOT_UNEXPECTED_OBSERVED):
        assert rows.get(f"/{entity}", []) == surprises, entity


def _ghost_frames(episode) -> tuple[list[int], list[int]]:
    """Where the ghost gets a pose (frame 0, every change of waypoint in the plan) and where it
    is hidden (outside the plan, from its first frame there); the recorder's episode has one plan."""
    shown, hidden, last = [], [], None
    for i in range(episode.n_frames):
        waypoint = int(episode.waypoint_index[i])
        if episode.phase[i] == "plan" and waypoint >= 0:
            if waypoint != last:
                shown.append(i)
                last = waypoint
        elif i == 0 or last is not None:
            hidden.append(i)
            last = None
    return shown, hidden


def test_link_poses_match_forward_kinematics_of_the_recorded_state(saved_rrd, episode, task_model):
    m = task_model(episode.metadata["task"])
    d = mujoco.MjData(m)
    assert episode.sim_states.shape[1] == 1 + m.nq + m.nv  # time, qpos, qvel
    frames = _sample(episode.n_frames)
    for link in MOVING_LINKS:
        poses = _poses(saved_rrd, f"{E.ROBOT_ARM}/{link}")
        assert sorted(poses) == list(range(episode.n_frames))
        for f in frames:
            d.qpos[:] = episode.sim_states[f, 1 : 1 + m.nq]
            mujoco.mj_kinematics(m, d)
            body = m.body(link).id
            _assert_pose(*poses[f], d.xpos[body], d.xquat[body], f"{link} at frame {f}")
    d.qpos[:] = episode.sim_states[0, 1 : 1 + m.nq]
    mujoco.mj_kinematics(m, d)
    for link in FIXED_LINKS:
        ((translation, quat),) = _poses(saved_rrd, f"{E.ROBOT_ARM}/{link}", static=True).values()
        _assert_pose(translation, quat, d.xpos[m.body(link).id], d.xquat[m.body(link).id], link)


def test_link_meshes_sit_where_the_simulators_visual_geoms_are(saved_rrd, task_model, episode):
    m = task_model(episode.metadata["task"])
    for link in MOVING_LINKS:
        (vertices,) = [v for _, v in rrd_column(saved_rrd, f"{E.ROBOT_ARM}/{link}", "Mesh3D:vertex_positions", static=True)]
        vertices = np.array(vertices)
        body = m.body(link).id
        original = []
        for g in range(m.ngeom):
            if m.geom_bodyid[g] == body and m.geom_group[g] == 1 and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
                mesh = m.geom_dataid[g]
                v = m.mesh_vert[m.mesh_vertadr[mesh] : m.mesh_vertadr[mesh] + m.mesh_vertnum[mesh]]
                rot = np.zeros(9)
                mujoco.mju_quat2Mat(rot, m.geom_quat[g])
                original.append(v @ rot.reshape(3, 3).T + m.geom_pos[g])
        original = np.concatenate(original)
        # clustering moves a vertex by less than a cell (at most a few millimetres here)
        np.testing.assert_allclose(vertices.min(axis=0), original.min(axis=0), atol=0.01, err_msg=link)
        np.testing.assert_allclose(vertices.max(axis=0), original.max(axis=0), atol=0.01, err_msg=link)


def test_meshes_keep_to_their_triangle_budget():
    robot = panda()
    for detail in (ARM_DETAIL, GHOST_DETAIL):
        meshes = robot.meshes(detail)
        assert [mesh.body for mesh in meshes] == list(robot.link_names)
        for mesh in meshes:
            assert 0 < mesh.n_triangles <= detail.max_triangles, (detail, mesh.body)
            assert mesh.faces.max() < len(mesh.vertices) == len(mesh.normals) == len(mesh.colors)
            np.testing.assert_allclose(np.linalg.norm(mesh.normals, axis=1), 1.0, atol=1e-5)
    assert sum(m.n_triangles for m in robot.meshes(ARM_DETAIL)) < 0.25 * 167_876  # robosuite's visual meshes


def _planner_world():
    from patchdata.planning.world_model import Scene, WorldModel

    return WorldModel(Scene())


def _model_link_pose(world, q, fingers: float, link: str):
    world.fingers = fingers
    world.set_config(np.asarray(q, dtype=float))
    body = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_BODY, link)
    return world.data.xpos[body].copy(), world.data.xquat[body].copy()


def test_ghost_is_the_planners_model_at_the_current_waypoint(saved_rrd, episode):
    from patchdata.viewer.robot_log import HIDDEN_SCALE

    world = _planner_world()
    plan = episode.plans[0]["plan"]
    waypoints = {wp["index"]: wp for wp in plan["waypoints"]}
    assert episode.plans[0]["frame_index"] == 0 and episode.phase[0] == "plan"
    shown, hidden = _ghost_frames(episode)
    for link in ("robot0_link4", "gripper0_right_right_gripper", "gripper0_right_leftfinger"):
        poses = _poses(saved_rrd, f"{E.ROBOT_GHOST}/{link}")
        scales = dict(rrd_column(saved_rrd, f"{E.ROBOT_GHOST}/{link}", "Transform3D:scale"))
        for frame in shown:
            wp = waypoints[int(episode.waypoint_index[frame])]
            fingers = 0.04 if wp["gripper"] <= 0 else episode.sim_states[frame, 1 + 7]
            _assert_pose(*poses[frame], *_model_link_pose(world, wp["q"], fingers, link), f"ghost {link} at frame {frame}")
            np.testing.assert_array_equal(scales[frame], [[1.0, 1.0, 1.0]])
        for frame in hidden:
            np.testing.assert_allclose(scales[frame], [[HIDDEN_SCALE] * 3])


def test_grip_path_runs_through_the_models_grip_site_at_each_waypoint(saved_rrd, episode):
    world = _planner_world()
    ((frame, strips),) = rrd_column(saved_rrd, E.PLAN_GRIP_PATH, "LineStrips3D:strips")
    assert frame == episode.plans[0]["frame_index"]
    expected = [world.grip_pose(np.array(wp["q"])).position for wp in episode.plans[0]["plan"]["waypoints"]]
    np.testing.assert_allclose(np.array(strips[0]), np.array(expected), atol=TOLERANCE_M)


def _posed_vertices(robot, xpos, xmat_of) -> np.ndarray:
    """The ghost-detail meshes of the moving links placed at the given link poses, concatenated."""
    out = []
    for mesh, name, moves in zip(robot.meshes(GHOST_DETAIL), robot.link_names, robot.moving):
        if moves:
            out.append(mesh.vertices @ xmat_of(name).T + xpos(name))
    return np.concatenate(out)


def test_unexpected_transition_shows_the_expected_arm_beside_the_observed_one(saved_rrd, episode, task_model):
    surprises = [r for r in episode.transitions if r["transition"]["label"] != "expected" and r["frame_index"] < episode.n_frames]
    if not surprises:
        pytest.skip("this episode had no unexpected transition")
    robot, world = panda(), _planner_world()
    m = task_model(episode.metadata["task"])
    d = mujoco.MjData(m)
    waypoints = {wp["index"]: wp for wp in episode.plans[0]["plan"]["waypoints"]}
    expected = dict(rrd_column(saved_rrd, E.ROBOT_UNEXPECTED_EXPECTED, "Mesh3D:vertex_positions"))
    observed = dict(rrd_column(saved_rrd, E.ROBOT_UNEXPECTED_OBSERVED, "Mesh3D:vertex_positions"))
    for record in surprises:
        f = record["frame_index"]
        wp = waypoints[record["waypoint_index"]]
        world.fingers = 0.04 if wp["gripper"] <= 0 else episode.sim_states[f, 1 + 7]
        world.set_config(np.array(wp["q"]))
        wm, wd = world.model, world.data

        def body(name, model=wm):
            return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)

        model_arm = _posed_vertices(robot, lambda n: wd.xpos[body(n)], lambda n: wd.xmat[body(n)].reshape(3, 3))
        np.testing.assert_allclose(np.array(expected[f]), model_arm, atol=1e-5)  # float32 vertices
        d.qpos[:] = episode.sim_states[f, 1 : 1 + m.nq]
        mujoco.mj_kinematics(m, d)
        recorded_arm = _posed_vertices(robot, lambda n: d.xpos[m.body(n).id], lambda n: d.xmat[m.body(n).id].reshape(3, 3))
        np.testing.assert_allclose(np.array(observed[f]), recorded_arm, atol=1e-5)
    ((_, factor),) = rrd_column(saved_rrd, E.ROBOT_UNEXPECTED_EXPECTED, "Mesh3D:albedo_factor")[:1]
    assert len(factor) == 1 and (factor[0] & 0xFF) < 255  # translucent (RGBA packed, alpha in the low byte)


def test_blueprint_has_a_robot_layer_to_switch(saved_rrd):
    from rerun.chunk import RrdReader

    reader = RrdReader(saved_rrd)
    switches = []
    for chunk in reader.stream(store=reader.blueprints()[0]):
        if "/overrides/world/robot" in chunk.entity_path:
            batch = chunk.to_record_batch()
            if "EntityBehavior:visible" in batch.schema.names:
                switches += batch.column("EntityBehavior:visible").to_pylist()
    assert switches == [[True]]
