"""Offscreen camera rendering with MuJoCo's own renderer.

Images are rendered only when asked for (never on every physics step), upright, and with
shadows and reflections turned off: they cost most of the rendering time on a CPU
(llvmpipe) and add nothing a tag detector or the VAE needs.
"""

from __future__ import annotations

import numpy as np

from patchdata._runtime import prepare


class CameraRig:
    """Renders named cameras of a MuJoCo model on demand."""

    def __init__(self, model, data, cameras: dict[str, tuple[int, int]], sources: dict[str, str] | None = None) -> None:
        """``cameras`` maps camera name to (height, width); ``sources`` maps a camera name to
        the MuJoCo camera it renders where the two differ."""
        prepare()
        self.model = model
        self.data = data
        self.cameras = dict(cameras)
        self.sources = {name: (sources or {}).get(name, name) for name in self.cameras}
        self._renderers: dict[tuple[int, int], object] = {}

    def _renderer(self, height: int, width: int):
        import mujoco

        key = (height, width)
        if key not in self._renderers:
            vis = self.model.vis.global_
            vis.offwidth = max(vis.offwidth, width)
            vis.offheight = max(vis.offheight, height)
            self.model.vis.headlight.diffuse[:] = 0.35
            self.model.vis.headlight.ambient[:] = 0.25
            self.model.light_specular[:] = 0.05
            self.model.light_diffuse[:] = np.minimum(self.model.light_diffuse, 0.6)
            self.model.mat_specular[:] = np.minimum(self.model.mat_specular, 0.2)
            renderer = mujoco.Renderer(self.model, height=height, width=width)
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
        renderer = self._renderer(height, width)
        renderer.update_scene(self.data, camera=self.sources[camera], scene_option=self._scene_option())
        return renderer.render().copy()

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
