"""A render-only copy of a task's MuJoCo model with coarser visual meshes, and view-frustum culling.

On a CPU (Mesa's llvmpipe) an offscreen image costs about its triangle count: robosuite's
Panda and its pedestal hold 167k visual triangles, 25-30 ms an image however small the image.
:func:`coarse_render_model` compiles the task's MJCF a second time with every visual-only mesh
made coarser by vertex clustering (:func:`patchdata.viewer.mesh_decimate.cluster_vertices`,
``cell`` metres; features smaller than a cell vanish). The physics model is not touched: the
simulation is the same, only the pictures change. :class:`RenderCopy` keeps that copy in step
with the physics (joint positions, mocap bodies and the model fields tasks change at run time)
before each image.

:func:`outside_frustum` is exact: a geom whose bounding sphere lies wholly outside a camera's
view contributes no pixel, so skipping it leaves the image bit for bit the same while its
vertices are no longer processed (the pedestal under the table, the arm behind the wrist
camera).

Usage::

    copy = RenderCopy(physics_model, physics_data, xml, cell=0.004)
    copy.sync()                      # before rendering
    copy.model, copy.data            # what to render
"""

from __future__ import annotations

import functools
import math
import re

import numpy as np

from patchdata._runtime import prepare

RUNTIME_MODEL_FIELDS = ("body_pos", "body_quat", "geom_rgba", "site_rgba", "light_diffuse", "light_specular", "light_ambient", "mat_specular")
"""Model fields changed after compiling (a trial's obstacle pose and hidden plugs, robosuite's
site visualisation, the rig's lighting): copied from the physics model before every image."""
MIN_FACES = 200
"""Meshes with fewer triangles are kept as they are."""


def _visual_only_meshes(model) -> set[int]:
    import mujoco

    visual, colliding = set(), set()
    for g in range(model.ngeom):
        if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH:
            continue
        mesh = int(model.geom_dataid[g])
        (colliding if model.geom_contype[g] or model.geom_conaffinity[g] else visual).add(mesh)
    return visual - colliding


@functools.lru_cache(maxsize=256)
def _clustered(vertices: bytes, faces: bytes, cell: float) -> tuple[np.ndarray, np.ndarray]:
    from patchdata.viewer.mesh_decimate import cluster_vertices

    v = np.frombuffer(vertices, dtype=np.float32).reshape(-1, 3).astype(np.float64)
    f = np.frombuffer(faces, dtype=np.int32).reshape(-1, 3)
    return cluster_vertices(v, f, cell)


def coarse_render_model(model, xml: str, cell: float):
    """``xml`` compiled again with its visual-only meshes clustered to ``cell`` metres.

    ``model`` is the compiled physics model of ``xml``: its meshes are taken as compiled (in
    each mesh's own frame), so each geom keeps its compiled pose. Meshes that clustering
    would leave degenerate (MuJoCo refuses them) keep their original triangles.
    """
    prepare()
    import mujoco

    replaced: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for mid in sorted(_visual_only_meshes(model)):
        va, vn = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
        fa, fn = model.mesh_faceadr[mid], model.mesh_facenum[mid]
        if fn < MIN_FACES:
            continue
        v, f = _clustered(model.mesh_vert[va : va + vn].tobytes(), model.mesh_face[fa : fa + fn].tobytes(), float(cell))
        if len(v) >= 4 and len(f) >= 4:
            replaced[model.mesh(mid).name] = (v, f)
    geoms_of: dict[str, list[int]] = {}
    for g in range(model.ngeom):
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
            geoms_of.setdefault(model.mesh(int(model.geom_dataid[g])).name, []).append(g)
    while True:
        coarse, refused = _compile_with(xml, model, replaced, geoms_of)
        if refused is None:
            break
        del replaced[refused]  # MuJoCo refused its clustered form: keep the original
    if (coarse.nq, coarse.nbody, coarse.ngeom, coarse.ncam, coarse.nmocap) != (model.nq, model.nbody, model.ngeom, model.ncam, model.nmocap):
        raise RuntimeError("the render copy of the model does not match the physics model")
    return coarse


def _compile_with(xml: str, model, replaced: dict, geoms_of: dict) -> tuple[object, str | None]:
    """``xml`` compiled with the ``replaced`` meshes; (model, None), or (None, the name of a
    replaced mesh MuJoCo refused)."""
    import mujoco

    spec = mujoco.MjSpec.from_string(xml)
    meshes = {m.name: m for m in spec.meshes}
    for name, (v, f) in replaced.items():
        mesh = meshes[name]
        mesh.file = ""
        mesh.scale = [1.0, 1.0, 1.0]
        mesh.uservert = v.astype(np.float32).ravel().tolist()
        mesh.userface = f.astype(np.int32).ravel().tolist()
        mesh.usernormal = []
        for g in geoms_of.get(name, ()):
            geom = spec.geom(model.geom(g).name)
            geom.pos = model.geom_pos[g].tolist()
            geom.quat = model.geom_quat[g].tolist()
    try:
        return spec.compile(), None
    except ValueError as exc:
        bad = re.search(r"Element name '([^']+)'", str(exc))
        if bad is None or bad.group(1) not in replaced:
            raise
        return None, bad.group(1)


class RenderCopy:
    """A coarse render-only model and its data, kept in step with the physics (module docstring)."""

    def __init__(self, model, data, xml: str, cell: float) -> None:
        import mujoco

        self.physics_model = model
        self.physics_data = data
        self.model = coarse_render_model(model, xml, cell)
        self.data = mujoco.MjData(self.model)
        self.faces = int(sum(self.model.mesh_facenum))

    def sync(self) -> None:
        """Take the physics' state and run-time model fields; compute the kinematics."""
        import mujoco

        src, dst = self.physics_model, self.model
        for name in RUNTIME_MODEL_FIELDS:
            getattr(dst, name)[...] = getattr(src, name)
        pd, rd = self.physics_data, self.data
        rd.qpos[:] = pd.qpos
        if dst.nmocap:
            rd.mocap_pos[:] = pd.mocap_pos
            rd.mocap_quat[:] = pd.mocap_quat
        mujoco.mj_kinematics(dst, rd)
        mujoco.mj_camlight(dst, rd)


def outside_frustum(model, data, camera: int, aspect: float, candidates: np.ndarray) -> np.ndarray:
    """The ``candidates`` (geom ids) whose bounding spheres lie wholly outside ``camera``'s view.

    The view is MuJoCo's perspective frustum (vertical field of view ``cam_fovy``, width over
    height ``aspect``, near plane ``znear`` times the model's extent); the test is conservative:
    a sphere that touches the frustum counts as inside.
    """
    rot = data.cam_xmat[camera].reshape(3, 3)
    local = (data.geom_xpos[candidates] - data.cam_xpos[camera]) @ rot  # camera frame: x right, y up, -z forward
    radius = model.geom_rbound[candidates]
    depth = -local[:, 2]
    tan_y = math.tan(math.radians(model.cam_fovy[camera]) / 2)
    tan_x = tan_y * aspect
    near = model.vis.map.znear * model.stat.extent
    outside = depth + radius < near
    outside |= np.abs(local[:, 1]) - depth * tan_y > radius * math.sqrt(1 + tan_y * tan_y)
    outside |= np.abs(local[:, 0]) - depth * tan_x > radius * math.sqrt(1 + tan_x * tan_x)
    return candidates[outside]
