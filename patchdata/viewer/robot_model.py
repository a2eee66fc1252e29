"""The Panda as the viewer draws it: robosuite's own robot model, its link meshes and poses.

The model is the MJCF the planner's world model compiles
(:func:`patchdata.planning.world_model.robot_xml`: robosuite's Panda with its mount and
gripper at the tasks' base placement), compiled here with only its visual geoms. Its link
poses are those of the tasks' simulator for the same joints (bit for bit, in both tasks;
``tests/patchdata/viewer/test_robot_layer.py`` checks it), so the recorded simulator state
through :func:`mujoco.mj_kinematics` places every link where the simulator had it.

Each link's visual geoms are merged into one mesh in the link's frame, coloured as MuJoCo
colours them (the material's colour unless the geom sets its own), and made coarser by
vertex clustering (:mod:`patchdata.viewer.mesh_decimate`).

Usage::

    robot = panda()
    meshes = robot.meshes(ARM_DETAIL)                     # one LinkMesh per link
    qpos = robot.qpos_from_sim_states(episode.sim_states, episode.joint_pos)
    pos, quat = robot.link_poses(qpos)                   # (frames, links, 3), (frames, links, 4) xyzw
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import mujoco
import numpy as np

from patchdata.viewer.mesh_decimate import box_mesh, cluster_vertices, vertex_normals



@dataclass(frozen=True)
class MeshDetail:
    """How coarse a link's mesh gets: the finest clustering cell, and a triangle budget.

    The cell starts at ``min_cell`` and grows until the link's mesh fits in ``max_triangles``
    (the pedestal, large and of no interest, ends up coarser than a finger).
    """

    min_cell: float
    max_triangles: int


ARM_DETAIL = MeshDetail(min_cell=0.003, max_triangles=3000)
"""The recorded arm."""
GHOST_DETAIL = MeshDetail(min_cell=0.008, max_triangles=800)
"""The planner's translucent arm and the snapshots at unexpected transitions."""
GRIP_SITE = "gripper0_right_grip_site"
ARM_JOINTS = 7
DEFAULT_RGBA = (0.5, 0.5, 0.5, 1.0)
"""MuJoCo's default geom colour: a geom with a material and this colour shows the material's."""


class RobotStateError(ValueError):
    """The recorded simulator state does not hold the robot's joints where the viewer expects them."""


@dataclass(frozen=True)
class LinkMesh:
    """One link's visual mesh in the link's frame."""

    body: str
    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    colors: np.ndarray
    """One RGB colour (uint8) per vertex."""

    @property
    def n_triangles(self) -> int:
        """Number of triangles."""
        return int(len(self.faces))


def _visual_spec(xml: str) -> mujoco.MjSpec:
    spec = mujoco.MjSpec.from_string(xml)
    for geom in list(spec.geoms):
        if geom.group != 1 and geom.type == mujoco.mjtGeom.mjGEOM_MESH:
            spec.delete(geom)  # collision meshes: their convex hulls are most of the compile time
    used = {geom.meshname for geom in spec.geoms}
    for mesh in list(spec.meshes):
        if mesh.name not in used:
            spec.delete(mesh)
    return spec


def _rgba(m: mujoco.MjModel, geom: int) -> np.ndarray:
    rgba = np.array(m.geom_rgba[geom], dtype=float)
    mat = int(m.geom_matid[geom])
    if mat >= 0 and np.allclose(rgba, DEFAULT_RGBA):
        rgba = np.array(m.mat_rgba[mat], dtype=float)
    return rgba


def _geom_triangles(m: mujoco.MjModel, geom: int) -> tuple[np.ndarray, np.ndarray] | None:
    kind = m.geom_type[geom]
    if kind == mujoco.mjtGeom.mjGEOM_MESH:
        mesh = int(m.geom_dataid[geom])
        v0, nv = m.mesh_vertadr[mesh], m.mesh_vertnum[mesh]
        f0, nf = m.mesh_faceadr[mesh], m.mesh_facenum[mesh]
        return np.array(m.mesh_vert[v0:v0 + nv], dtype=float), np.array(m.mesh_face[f0:f0 + nf], dtype=np.int64)
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return box_mesh(m.geom_size[geom])
    return None  # the Panda's visual geoms are meshes and one box


def _to_body(m: mujoco.MjModel, geom: int, vertices: np.ndarray) -> np.ndarray:
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, m.geom_quat[geom])
    return vertices @ rot.reshape(3, 3).T + m.geom_pos[geom]


class RobotModel:
    """Kinematics and visual meshes of robosuite's Panda (see the module docstring)."""

    def __init__(self, xml: str) -> None:
        self.model = _visual_spec(xml).compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.joint_names = tuple(m.joint(j).name for j in range(m.njnt))
        self.qpos_address = np.array([m.jnt_qposadr[j] for j in range(m.njnt)], dtype=np.int64)
        visual = [g for g in range(m.ngeom) if m.geom_group[g] == 1 and _geom_triangles(m, g) is not None]
        self._geoms: dict[int, list[int]] = {}
        for g in visual:
            self._geoms.setdefault(int(m.geom_bodyid[g]), []).append(g)
        self.body_ids = np.array(sorted(self._geoms), dtype=np.int64)
        self.link_names = tuple(m.body(int(b)).name for b in self.body_ids)
        self.moving = np.array([m.body_weldid[b] != 0 for b in self.body_ids])
        """Per link: whether it moves (False for the base and the mount, welded to the world)."""
        self.site_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, GRIP_SITE)
        self._meshes: dict[MeshDetail, tuple[LinkMesh, ...]] = {}

    @property
    def moving_links(self) -> tuple[str, ...]:
        """The links that move with the joints."""
        return tuple(name for name, moves in zip(self.link_names, self.moving) if moves)

    def meshes(self, detail: MeshDetail) -> tuple[LinkMesh, ...]:
        """One merged, clustered mesh per link (in :attr:`link_names` order), cached per ``detail``."""
        if detail not in self._meshes:
            self._meshes[detail] = tuple(self._fitted_mesh(int(b), detail) for b in self.body_ids)
        return self._meshes[detail]

    def _fitted_mesh(self, body: int, detail: MeshDetail) -> LinkMesh:
        cell = detail.min_cell
        mesh = self._link_mesh(body, cell)
        while mesh.n_triangles > detail.max_triangles:
            # a clustered surface keeps about two triangles per cell face: n ~ 1 / cell^2
            cell *= max(1.1, 1.05 * np.sqrt(mesh.n_triangles / detail.max_triangles))
            mesh = self._link_mesh(body, cell)
        return mesh

    def _link_mesh(self, body: int, cell: float) -> LinkMesh:
        m = self.model
        parts_v, parts_f, parts_c = [], [], []
        count = 0
        for g in self._geoms[body]:
            vertices, faces = _geom_triangles(m, g)
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
                vertices, faces = cluster_vertices(vertices, faces, cell)  # per geom: colours stay apart
            if len(faces) == 0:
                continue
            parts_v.append(_to_body(m, g, vertices))
            parts_f.append(faces + count)
            parts_c.append(np.repeat((np.clip(_rgba(m, g)[:3], 0, 1) * 255).round().astype(np.uint8)[None], len(vertices), axis=0))
            count += len(vertices)
        vertices, faces = np.concatenate(parts_v), np.concatenate(parts_f)
        return LinkMesh(
            body=m.body(body).name,
            vertices=vertices.astype(np.float32),
            faces=faces.astype(np.uint32),
            normals=vertex_normals(vertices, faces).astype(np.float32),
            colors=np.concatenate(parts_c),
        )

    def qpos_from_sim_states(self, sim_states: np.ndarray, joint_pos: np.ndarray | None = None) -> np.ndarray:
        """The robot's joint positions per frame, (frames, joints), from recorded simulator states.

        A state is robosuite's ``sim.get_state().flatten()``: time, then qpos, then qvel. In
        both tasks the robot's joints come first in qpos, in this model's order (the arm,
        then the two fingers). Where ``joint_pos`` (the recorded arm joints) is given, the arm
        part must agree with it, else RobotStateError.
        """
        states = np.asarray(sim_states, dtype=np.float64)
        if states.ndim != 2 or states.shape[1] < 1 + self.qpos_address.max() + 1:
            raise RobotStateError(f"simulator states of shape {states.shape} are too short to hold the robot's {len(self.joint_names)} joints")
        qpos = states[:, 1 + self.qpos_address]
        if joint_pos is not None and np.size(joint_pos) and np.shape(joint_pos) == (len(states), ARM_JOINTS):
            worst = float(np.max(np.abs(qpos[:, :ARM_JOINTS] - joint_pos))) if len(states) else 0.0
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

    def full_qpos(self, arm: np.ndarray, fingers: np.ndarray) -> np.ndarray:
        """Joint rows from arm configurations (n, 7) and finger openings (n,): fingers at +f and -f."""
        arm = np.atleast_2d(np.asarray(arm, dtype=np.float64))
        f = np.broadcast_to(np.asarray(fingers, dtype=np.float64), (len(arm),))
        return np.column_stack([arm, f, -f])


@functools.cache
def panda() -> RobotModel:
    """The tasks' Panda (built once per process: about a second for robosuite's MJCF and the compile)."""
    from patchdata.planning.world_model import robot_xml

    return RobotModel(robot_xml())
