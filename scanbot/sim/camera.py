"""Offscreen RGB-D rendering of the flange camera (MuJoCo, EGL): colour, metric z-depth and a
ground-truth instance mask, all in the OpenCV image convention."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported anywhere through here

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from scanbot.sim.world import World  # noqa: E402


class RGBDRenderer:
    """Renders rgb (H, W, 3) uint8, depth (H, W) float32 metres along the optical axis (0 where
    nothing is hit), and mask (H, W) uint16 instance ids (0 = background)."""

    def __init__(self, world: World) -> None:
        intr = world.intrinsics
        self.world = world
        self.renderer = mujoco.Renderer(world.model, height=intr.height, width=intr.width)
        self._far_m = world.model.vis.map.zfar * world.model.stat.extent

    def render(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r = self.renderer
        r.update_scene(data, camera=self.world.camera_id)
        rgb = r.render().copy()
        r.enable_depth_rendering()
        depth = r.render().astype(np.float32)
        r.disable_depth_rendering()
        r.enable_segmentation_rendering()
        seg = r.render()
        r.disable_segmentation_rendering()
        depth[depth >= 0.999 * self._far_m] = 0.0
        geom_ids = seg[..., 0]
        is_geom = (seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)) & (geom_ids >= 0)
        mask = np.zeros(geom_ids.shape, dtype=np.uint16)
        mask[is_geom] = self.world.geom_instance[geom_ids[is_geom]]
        return rgb, depth, mask

    def close(self) -> None:
        self.renderer.close()
