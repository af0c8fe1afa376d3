"""Offscreen RGB-D rendering of the flange camera (MuJoCo, EGL): colour, metric z-depth and a
ground-truth instance mask, all in the OpenCV image convention.

A lean replacement for ``mujoco.Renderer``: two passes instead of three. The lit pass yields
colour; the segmentation pass yields the mask and the depth together (its depth buffer is exact to
about 0.05 mm, the multisampled lit pass's is not), and the mask is decoded through a per-frame
lookup table instead of per-pixel remapping.
"""

from __future__ import annotations

import cv2
import mujoco
import numpy as np
from mujoco.gl_context import GLContext

from scanbot.sim.world import TARGET_GROUP, World


class RGBDRenderer:
    """Renders rgb (H, W, 3) uint8, depth (H, W) float32 metres along the optical axis (0 where
    nothing is hit within the far plane), and mask (H, W) uint16 instance ids (0 = background)."""

    def __init__(self, world: World) -> None:
        intr = world.intrinsics
        model = world.model
        self.world = world
        self.width, self.height = intr.width, intr.height
        if self.width > model.vis.global_.offwidth or self.height > model.vis.global_.offheight:
            raise ValueError("image larger than the model's offscreen buffer")  # build_world sizes it
        self._gl = GLContext(self.width, self.height)
        self._gl.make_current()
        self._ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._ctx)
        self._ctx.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR  # reversed Z: 0 = far plane
        self._scene = mujoco.MjvScene(model, maxgeom=2000)
        self._option = mujoco.MjvOption()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._camera.fixedcamid = world.camera_id
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._rgb = np.empty((self.height, self.width, 3), np.uint8)
        self._zbuf = np.empty((self.height, self.width), np.float32)
        self._seg = np.empty((self.height, self.width, 3), np.uint8)
        # reversed-Z perspective: depth = d / (z_buffer + c), as glFrustum defines it
        extent = model.stat.extent
        near = np.float32(model.vis.map.znear * extent)
        far = np.float32(model.vis.map.zfar * extent)
        c = -(far + near) / (far - near)
        d = -(np.float32(2) * far * near) / (far - near)
        self._c = float(np.float32(-0.5) * c - np.float32(0.5))
        self._d = float(np.float32(-0.5) * d)
        self._far_m = float(far)

    def render(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        self._gl.make_current()
        model = self.world.model
        scene = self._scene
        mujoco.mjv_updateScene(
            model, data, self._option, None, self._camera, mujoco.mjtCatBit.mjCAT_ALL.value, scene
        )
        mujoco.mjr_render(self._rect, scene, self._ctx)
        mujoco.mjr_readPixels(self._rgb, None, self._rect, self._ctx)
        rgb = self._rgb[::-1].copy()  # OpenGL rows run bottom-up

        scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = True
        scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = True
        try:
            mujoco.mjr_render(self._rect, scene, self._ctx)
            mujoco.mjr_readPixels(self._seg, self._zbuf, self._rect, self._ctx)
        finally:
            scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = False
            scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = False
        with np.errstate(divide="ignore"):
            depth = (self._d / (self._zbuf[::-1].astype(np.float64) + self._c)).astype(np.float32)
        depth[(depth >= 0.999 * self._far_m) | ~np.isfinite(depth)] = 0.0
        return rgb, depth, self._decode_segmentation()

    def target_silhouette_px(self, data: mujoco.MjData) -> int:
        """The target's pixels with every other geom left out (BOP's visib_fract denominator):
        one more segmentation pass, of geom group TARGET_GROUP only (build_world puts the
        target there when other objects could hide it)."""
        self._gl.make_current()
        scene, option = self._scene, mujoco.MjvOption()
        option.geomgroup[:] = 0
        option.geomgroup[TARGET_GROUP] = 1
        mujoco.mjv_updateScene(
            self.world.model, data, option, None, self._camera, mujoco.mjtCatBit.mjCAT_ALL.value, scene
        )
        scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = True
        scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = True
        try:
            mujoco.mjr_render(self._rect, scene, self._ctx)
            mujoco.mjr_readPixels(self._seg, None, self._rect, self._ctx)
        finally:
            scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = False
            scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = False
        return int((self._decode_segmentation() == self.world.target.instance_id).sum())

    def _decode_segmentation(self) -> np.ndarray:
        """IDCOLOR encodes (scene geom index + 1) in the 24-bit colour; map it to instance ids."""
        scene = self._scene
        lut = np.zeros(scene.ngeom + 1, dtype=np.uint16)
        geom_type = int(mujoco.mjtObj.mjOBJ_GEOM)
        for g in scene.geoms[: scene.ngeom]:
            if g.segid >= 0 and g.objtype == geom_type and g.objid >= 0:
                lut[g.segid + 1] = self.world.geom_instance[g.objid]
        seg = self._seg[::-1]
        if scene.ngeom < 255:
            # the higher bytes are zero: one 256-entry table through cv2.LUT, 0.2 ms a frame
            # against 1.1 ms for numpy's clamp and gather (ids past ngeom read lut[ngeom] alike)
            table = lut[np.minimum(np.arange(256), scene.ngeom)]
            return cv2.LUT(np.ascontiguousarray(seg[..., 0]), table)
        ids = (
            seg[..., 0].astype(np.int64)
            | (seg[..., 1].astype(np.int64) << 8)
            | (seg[..., 2].astype(np.int64) << 16)
        )
        return lut[np.minimum(ids, scene.ngeom)]

    def close(self) -> None:
        if getattr(self, "_gl", None) is not None:
            self._gl.make_current()
            self._ctx.free()
            self._gl.free()
            self._gl = None
