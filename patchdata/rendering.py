"""Offscreen camera rendering with MuJoCo's own renderer.

Images are rendered only when asked for (never on every physics step), upright, and with
shadows and reflections turned off: they cost most of the rendering time on a CPU
(llvmpipe) and add nothing a tag detector or the VAE needs.

With a ``render_copy`` (:class:`patchdata.render_model.RenderCopy`) the images come from a
render-only copy of the model with coarser robot meshes; the physics is never touched. Each
camera skips the geoms wholly outside its view (:func:`patchdata.render_model.outside_frustum`),
which leaves its images bit for bit the same (:attr:`patchdata.speed.SpeedSettings.cull_cameras`).

Antialiasing (``antialiasing``): ``"supersample"`` renders at twice the size without
multisampling and averages each 2 x 2 block (four samples a pixel, every pixel shaded four
times); ``"multisample"`` is MuJoCo's own 4x MSAA at the camera size. On llvmpipe MSAA costs
more per triangle than the supersampled image costs in total (docs/performance.md).
"""

from __future__ import annotations

import numpy as np

from patchdata import speed
from patchdata._runtime import prepare

HIDDEN_GROUP = 5
"""Geom group the rig draws for no camera: culled geoms are moved there for one image."""
ANTIALIASING = ("supersample", "multisample")
SUPERSAMPLE = 2
"""Supersampling factor per axis."""


class CameraRig:
    """Renders named cameras of a MuJoCo model on demand."""

    def __init__(
        self, model, data, cameras: dict[str, tuple[int, int]], sources: dict[str, str] | None = None, render_copy=None, antialiasing: str = "multisample"
    ) -> None:
        """``cameras`` maps camera name to (height, width); ``sources`` maps a camera name to
        the MuJoCo camera it renders where the two differ; ``render_copy`` renders from a
        coarse copy of the model; ``antialiasing`` is one of :data:`ANTIALIASING` (module
        docstring)."""
        prepare()
        if antialiasing not in ANTIALIASING:
            raise ValueError(f"antialiasing must be one of {ANTIALIASING}, got {antialiasing!r}")
        self.antialiasing = antialiasing
        self._factor = SUPERSAMPLE if antialiasing == "supersample" else 1
        self.model = model
        self.data = data
        self.render_copy = render_copy
        self.cameras = dict(cameras)
        self.sources = {name: (sources or {}).get(name, name) for name in self.cameras}
        self._renderers: dict[tuple[int, int], object] = {}
        self._candidates: np.ndarray | None = None
        """Geoms that culling may skip: drawn groups, finite bounding sphere (not planes)."""

    @property
    def _drawn(self):
        """The model and data the images are drawn from."""
        copy = self.render_copy
        return (copy.model, copy.data) if copy is not None else (self.model, self.data)

    def _renderer(self, height: int, width: int):
        import mujoco

        key = (height, width)
        if key not in self._renderers:
            model = self._drawn[0]
            for m in {id(self.model): self.model, id(model): model}.values():
                vis = m.vis.global_
                vis.offwidth = max(vis.offwidth, width)
                vis.offheight = max(vis.offheight, height)
                m.vis.headlight.diffuse[:] = 0.35
                m.vis.headlight.ambient[:] = 0.25
                m.light_specular[:] = 0.05
                m.light_diffuse[:] = np.minimum(m.light_diffuse, 0.6)
                m.mat_specular[:] = np.minimum(m.mat_specular, 0.2)
            if self._factor > 1:
                model.vis.quality.offsamples = 0
            renderer = mujoco.Renderer(model, height=height, width=width)
            renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
            renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
            renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = False
            self._renderers[key] = renderer
        return self._renderers[key]

    def _scene_option(self):
        import mujoco

        if not hasattr(self, "_option"):
            option = mujoco.MjvOption()
            # group 0 holds robosuite's collision geoms (drawn red over the visual ones)
            option.geomgroup[:] = 0
            option.geomgroup[1] = 1
            option.geomgroup[2] = 1
            self._option = option
        return self._option

    def render(self, camera: str) -> np.ndarray:
        """An upright (H, W, 3) uint8 RGB image from ``camera``."""
        if camera not in self.cameras:
            raise KeyError(f"unknown camera {camera!r}; cameras: {', '.join(self.cameras)}")
        height, width = self.cameras[camera]
        k = self._factor
        renderer = self._renderer(k * height, k * width)
        model, data = self._drawn
        if self.render_copy is not None:
            self.render_copy.sync()
        culled = self._culled(model, data, camera, width / height) if speed.current().cull_cameras else None
        if culled is not None and len(culled):
            groups = model.geom_group[culled].copy()
            model.geom_group[culled] = HIDDEN_GROUP
            try:
                renderer.update_scene(data, camera=self.sources[camera], scene_option=self._scene_option())
            finally:
                model.geom_group[culled] = groups
        else:
            renderer.update_scene(data, camera=self.sources[camera], scene_option=self._scene_option())
        image = renderer.render()
        if k == 1:
            return image.copy()
        blocks = image.reshape(height, k, width, k, 3).sum(axis=(1, 3), dtype=np.uint16)
        return ((blocks + (k * k) // 2) // (k * k)).astype(np.uint8)

    def _culled(self, model, data, camera: str, aspect: float) -> np.ndarray:
        """The drawn geoms wholly outside ``camera``'s view now."""
        from patchdata.render_model import outside_frustum

        if self._candidates is None:
            groups = np.asarray(self._scene_option().geomgroup, dtype=bool)
            self._candidates = np.flatnonzero(groups[model.geom_group] & (model.geom_rbound > 0))
        return outside_frustum(model, data, model.camera(self.sources[camera]).id, aspect, self._candidates)

    def project(self, camera: str, point: np.ndarray) -> tuple[int, int]:
        """Pixel (row, column) where a world point appears in ``camera``'s upright image."""
        import math

        cam = self.model.camera(self.sources[camera]).id
        rot = self.data.cam_xmat[cam].reshape(3, 3)
        local = rot.T @ (np.asarray(point, dtype=float) - self.data.cam_xpos[cam])
        height, width = self.cameras[camera]
        focal = (height / 2) / math.tan(math.radians(self.model.cam_fovy[cam]) / 2)
        col = width / 2 + focal * local[0] / -local[2]
        row = height / 2 - focal * local[1] / -local[2]
        return int(round(row)), int(round(col))

    def close(self) -> None:
        """Free the GL contexts."""
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()
        self.render_copy = None
