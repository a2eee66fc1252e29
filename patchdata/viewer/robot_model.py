"""The Panda as the viewer draws it: robosuite's own robot model, its link meshes and poses.

The model is the MJCF the planner's world model compiles
(:func:`patchdata.planning.world_model.robot_xml`: robosuite's Panda with its mount and
gripper at the tasks' base placement), here with its meshes left out for kinematics
(:func:`patchdata.viewer.robot_meshes.kinematic_spec`). Its link poses are those of the
tasks' simulator for the same joints, bit for bit, in both tasks
(``tests/patchdata/viewer/test_robot_layer.py`` checks it), so the recorded simulator state
through :func:`mujoco.mj_kinematics` places every link where the simulator had it. The link
meshes come from :mod:`patchdata.viewer.robot_meshes`.

Building it takes a few CPU seconds (importing robosuite, loading its meshes, clustering
them), so :func:`patchdata.viewer.robot_cache.panda` keeps the result in a small cache file
and loads it in milliseconds from then on.

Usage::

    from patchdata.viewer.robot_cache import panda
    robot = panda()
    meshes = robot.meshes(ARM_DETAIL)                    # one LinkMesh per link
    qpos = robot.qpos_from_sim_states(episode.sim_states, episode.joint_pos)
    pos, quat = robot.link_poses(qpos)                   # (frames, links, 3), (frames, links, 4) xyzw
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import mujoco
import numpy as np

from patchdata.viewer.robot_meshes import ARM_DETAIL, GHOST_DETAIL, LinkMesh, MeshDetail, VisualMeshes, kinematic_spec, visual_spec

__all__ = ["ARM_DETAIL", "GHOST_DETAIL", "LinkMesh", "MeshDetail", "RobotModel", "RobotStateError"]

GRIP_SITE = "gripper0_right_grip_site"
ARM_JOINTS = 7


class RobotStateError(ValueError):
    """The recorded simulator state does not hold the robot's joints where the viewer expects them."""


class RobotModel:
    """Kinematics (a mesh-free MuJoCo model) and the link meshes of robosuite's Panda.

    ``meshes`` holds link meshes already made, per detail; ``visual`` makes others (it
    builds the visual model when first asked).
    """

    def __init__(self, model: mujoco.MjModel, link_names: Sequence[str], meshes: Mapping[MeshDetail, tuple[LinkMesh, ...]] | None = None, visual=None) -> None:
        self.model = m = model
        self.data = mujoco.MjData(m)
        self.joint_names = tuple(m.joint(j).name for j in range(m.njnt))
        self.qpos_address = np.array([m.jnt_qposadr[j] for j in range(m.njnt)], dtype=np.int64)
        self.link_names = tuple(link_names)
        self.body_ids = np.array([m.body(name).id for name in self.link_names], dtype=np.int64)
        self.moving = np.array([m.body_weldid[b] != 0 for b in self.body_ids])
        """Per link: whether it moves (False for the base and the mount, welded to the world)."""
        self.site_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, GRIP_SITE)
        self._meshes: dict[MeshDetail, tuple[LinkMesh, ...]] = dict(meshes or {})
        self._visual = visual

    @classmethod
    def from_xml(cls, xml: str) -> "RobotModel":
        """Build from the robot's MJCF (compiling its visual meshes: about a second)."""
        visual = VisualMeshes(visual_spec(xml).compile())
        return cls(kinematic_spec(xml).compile(), visual.link_names, visual=visual)

    @property
    def moving_links(self) -> tuple[str, ...]:
        """The links that move with the joints."""
        return tuple(name for name, moves in zip(self.link_names, self.moving) if moves)

    def meshes(self, detail: MeshDetail) -> tuple[LinkMesh, ...]:
        """One merged, clustered mesh per link (in :attr:`link_names` order), made once per ``detail``."""
        if detail not in self._meshes:
            if self._visual is None:
                from patchdata.planning.world_model import robot_xml

                self._visual = VisualMeshes(visual_spec(robot_xml()).compile())
            meshes = self._visual.link_meshes(detail)
            if tuple(mesh.body for mesh in meshes) != self.link_names:
                raise RuntimeError(f"the robot's visual links changed: {[mesh.body for mesh in meshes]} against {self.link_names}")
            self._meshes[detail] = meshes
        return self._meshes[detail]

    @property
    def mesh_details(self) -> tuple[MeshDetail, ...]:
        """The details whose meshes are made already."""
        return tuple(self._meshes)

    def qpos_from_sim_states(self, sim_states: np.ndarray, joint_pos: np.ndarray | None = None) -> np.ndarray:
        """The robot's joint positions per frame, (frames, joints), from recorded simulator states.

        A state is robosuite's ``sim.get_state().flatten()``: time, then qpos, then qvel. In
        both tasks the robot's joints come first in qpos, in this model's order (the arm,
        then the two fingers). Where ``joint_pos`` (the recorded arm joints) is given, the arm
        part must agree with it, else RobotStateError.
        """
        states = np.asarray(sim_states, dtype=np.float64)
        if states.ndim != 2 or states.shape[1] < 2 + self.qpos_address.max():
            raise RobotStateError(f"simulator states of shape {states.shape} are too short to hold the robot's {len(self.joint_names)} joints")
        qpos = states[:, 1 + self.qpos_address]
        if joint_pos is not None and np.shape(joint_pos) == (len(states), ARM_JOINTS) and len(states):
            worst = float(np.max(np.abs(qpos[:, :ARM_JOINTS] - joint_pos)))
            if worst > 1e-9:
                raise RobotStateError(f"the simulator state's first qpos entries are not the recorded arm joints (off by {worst:.3g} rad)")
        return qpos

    def _forward(self, qpos: np.ndarray) -> None:
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)

    def link_poses(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World poses of every link for each row of ``qpos``: positions (n, L, 3) and quaternions (n, L, 4, xyzw)."""
        qpos = np.atleast_2d(np.asarray(qpos, dtype=np.float64))
        pos = np.empty((len(qpos), len(self.body_ids), 3))
        quat = np.empty((len(qpos), len(self.body_ids), 4))
        for i, q in enumerate(qpos):
            self._forward(q)
            pos[i] = self.data.xpos[self.body_ids]
            quat[i] = self.data.xquat[self.body_ids][:, [1, 2, 3, 0]]
        return pos, quat

    def posed_mesh(self, detail: MeshDetail, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The moving links' meshes merged into one, in world coordinates, at one joint row:
        (vertices, faces, normals), the links in :attr:`moving_links` order."""
        self._forward(np.asarray(qpos, dtype=np.float64))
        vertices, faces, normals = [], [], []
        count = 0
        for mesh, body, moves in zip(self.meshes(detail), self.body_ids, self.moving):
            if not moves:
                continue
            rot = self.data.xmat[body].reshape(3, 3)
            vertices.append(mesh.vertices @ rot.T + self.data.xpos[body])
            normals.append(mesh.normals @ rot.T)
            faces.append(mesh.faces.astype(np.int64) + count)
            count += len(mesh.vertices)
        return np.concatenate(vertices).astype(np.float32), np.concatenate(faces).astype(np.uint32), np.concatenate(normals).astype(np.float32)

    def grip_positions(self, qpos: np.ndarray) -> np.ndarray:
        """World position of the grip site (the task's end effector) for each row of ``qpos``."""
        qpos = np.atleast_2d(np.asarray(qpos, dtype=np.float64))
        out = np.empty((len(qpos), 3))
        for i, q in enumerate(qpos):
            self._forward(q)
            out[i] = self.data.site_xpos[self.site_id]
        return out
