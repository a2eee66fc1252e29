"""The Panda's link meshes for the viewer, from the visual geoms of robosuite's own MJCF.

Each link's visual geoms (MuJoCo geom group 1) are merged into one mesh in the link's frame,
coloured as MuJoCo colours them (the material's colour unless the geom sets its own), and
made coarser by vertex clustering (:mod:`patchdata.viewer.mesh_decimate`) until each link
fits a triangle budget (:class:`MeshDetail`). robosuite's visual meshes hold about 170 000
triangles; the viewer's arm about 29 000, its translucent arms about 8 000.

Usage::

    from patchdata.planning.world_model import robot_xml
    visual = VisualMeshes(visual_spec(robot_xml()).compile())
    meshes = visual.link_meshes(ARM_DETAIL)              # one LinkMesh per link
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from patchdata.viewer.mesh_decimate import box_mesh, cluster_vertices, vertex_normals

DEFAULT_RGBA = (0.5, 0.5, 0.5, 1.0)
"""MuJoCo's default geom colour: a geom with a material and this colour shows the material's."""
VISUAL_GROUP = 1
"""robosuite puts visual geoms in group 1 and collision geoms in group 0."""


@dataclass(frozen=True)
class MeshDetail:
    """How coarse a link's mesh gets: the finest clustering cell, and a triangle budget.

    The cell starts at ``min_cell`` and grows until the link's mesh fits in ``max_triangles``
    (the pedestal, large and of no interest, ends up coarser than a finger).
    """

    min_cell: float
    max_triangles: int

    @property
    def tag(self) -> str:
        """A short name for files and keys."""
        return f"c{self.min_cell * 1e3:g}mm-t{self.max_triangles}"


ARM_DETAIL = MeshDetail(min_cell=0.003, max_triangles=3000)
"""The recorded arm."""
GHOST_DETAIL = MeshDetail(min_cell=0.008, max_triangles=800)
"""The planner's translucent arm and the snapshots at unexpected transitions."""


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


def _without_mesh_geoms(xml: str, keep_visual: bool) -> mujoco.MjSpec:
    spec = mujoco.MjSpec.from_string(xml)
    for geom in list(spec.geoms):
        if geom.type == mujoco.mjtGeom.mjGEOM_MESH and not (keep_visual and geom.group == VISUAL_GROUP):
            spec.delete(geom)
    used = {geom.meshname for geom in spec.geoms}
    for mesh in list(spec.meshes):
        if mesh.name not in used:
            spec.delete(mesh)
    return spec


def visual_spec(xml: str) -> mujoco.MjSpec:
    """The robot's MJCF without its collision meshes (their convex hulls are most of a compile)."""
    return _without_mesh_geoms(xml, keep_visual=True)


def kinematic_spec(xml: str) -> mujoco.MjSpec:
    """The robot's MJCF without any mesh: the same bodies, joints and sites, compiled in milliseconds."""
    return _without_mesh_geoms(xml, keep_visual=False)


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
        return np.array(m.mesh_vert[v0 : v0 + nv], dtype=float), np.array(m.mesh_face[f0 : f0 + nf], dtype=np.int64)
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return box_mesh(m.geom_size[geom])
    return None  # the Panda's visual geoms are meshes and one box


def _to_body(m: mujoco.MjModel, geom: int, vertices: np.ndarray) -> np.ndarray:
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, m.geom_quat[geom])
    return vertices @ rot.reshape(3, 3).T + m.geom_pos[geom]


class VisualMeshes:
    """The links with visual geoms in a compiled :func:`visual_spec` model, and their meshes."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = m = model
        self._geoms: dict[int, list[int]] = {}
        for g in range(m.ngeom):
            if m.geom_group[g] == VISUAL_GROUP and m.geom_type[g] in (mujoco.mjtGeom.mjGEOM_MESH, mujoco.mjtGeom.mjGEOM_BOX):
                self._geoms.setdefault(int(m.geom_bodyid[g]), []).append(g)
        self.link_names = tuple(m.body(b).name for b in sorted(self._geoms))
        """The bodies that have visual geoms, in body order."""

    def link_meshes(self, detail: MeshDetail) -> tuple[LinkMesh, ...]:
        """One merged, clustered mesh per link, in :attr:`link_names` order."""
        return tuple(self._fitted_mesh(self.model.body(name).id, detail) for name in self.link_names)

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
            color = (np.clip(_rgba(m, g)[:3], 0, 1) * 255).round().astype(np.uint8)
            parts_c.append(np.repeat(color[None], len(vertices), axis=0))
            count += len(vertices)
        vertices, faces = np.concatenate(parts_v), np.concatenate(parts_f)
        return LinkMesh(
            body=m.body(body).name,
            vertices=vertices.astype(np.float32),
            faces=faces.astype(np.uint32),
            normals=vertex_normals(vertices, faces).astype(np.float32),
            colors=np.concatenate(parts_c),
        )
