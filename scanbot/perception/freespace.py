"""Free space: what the depth images say is empty. A pose whose model surface would lie in front
of the measured depth, where a camera saw past it to something farther, is contradicted by that
image; ICP fitness cannot see this (it asks whether the observed points have a model point near,
not whether the model's seen side was observed). It separates a junction box from its quarter
turn: both fit every observed point, but the turned one puts a conduit hub where the camera saw
the table.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

NEAR_WINDOW_PX = 5  # a model point is compared with the nearest depth within 2 px: silhouettes
MARGIN_M = 0.005  # in front of the measured surface by more than this: seen through (4 sigma at 0.45 m)
MODEL_SAMPLES = 1500
# surfaces seen at more than 75 degrees from their normal are not judged: their depth is the
# background's at a silhouette, or dropped (the right pose of a box shows 20-60 % of its
# grazing side faces "seen through", and nearly nothing elsewhere)
MIN_INCIDENCE_COS = np.cos(np.radians(75.0))
VISIBLE_DEPTH_M = 0.003  # behind the cell's nearest model point by up to this: still seen


def nearest_depth(depth_m: np.ndarray, window_px: int = NEAR_WINDOW_PX) -> np.ndarray:
    """The nearest measured depth within a window around each measured pixel, so that a pose a
    pixel or two off at a silhouette is not taken as seen through; 0 (unknown) where the pixel
    itself has no measurement: a face seen at a grazing angle drops out of the depth image, and
    the table measured beside it says nothing about it."""
    far = np.float32(1e3)
    near = cv2.erode(
        np.where(depth_m > 0, depth_m, far).astype(np.float32), np.ones((window_px, window_px), np.uint8)
    )
    return np.where((depth_m > 0) & (near < far), near, np.float32(0.0)).astype(np.float32)


@dataclass(frozen=True)
class FreeSpace:
    """The depth images a cloud came from, with the (believed) camera poses they were placed at."""

    depth_near_m: tuple[np.ndarray, ...]  # per image, nearest_depth of its depth (metres, 0 = none)
    T_cam_base: tuple[np.ndarray, ...]
    K: np.ndarray

    @classmethod
    def of_images(cls, depths_m, T_base_cams, K: np.ndarray) -> FreeSpace:
        return cls(
            tuple(nearest_depth(d) for d in depths_m),
            tuple(np.linalg.inv(np.asarray(T)) for T in T_base_cams),
            np.asarray(K, float),
        )

    def violation(self, T_base_obj: np.ndarray, points_obj: np.ndarray, normals_obj: np.ndarray) -> float:
        """The share of the model's camera-facing surface samples (inside an image, with a
        measurement there, seen within 75 degrees of their normal) that lie more than MARGIN_M
        in front of the measured depth, over all images."""
        pick = np.linspace(0, len(points_obj) - 1, min(MODEL_SAMPLES, len(points_obj))).astype(int)
        seen_through = counted = 0
        for z, measured in self._measured(T_base_obj, points_obj[pick], normals_obj[pick]):
            counted += len(z)
            seen_through += int((z < measured - MARGIN_M).sum())
        return seen_through / counted if counted else 0.0

    def judge(
        self, T_base_obj: np.ndarray, points_obj: np.ndarray, normals_obj: np.ndarray, margin_m: float
    ) -> tuple[int, int]:
        """(supported, seen through): over all images, the samples judged as ``violation``
        judges them (every one given, none left out) whose measured depth lies within
        ``margin_m`` of theirs, and those more than ``margin_m`` in front of it. The rest lie
        behind something measured nearer (hidden: no evidence either way)."""
        supported = seen_through = 0
        for z, measured in self._measured(T_base_obj, points_obj, normals_obj):
            supported += int((np.abs(z - measured) <= margin_m).sum())
            seen_through += int((z < measured - margin_m).sum())
        return supported, seen_through

    def _measured(self, T_base_obj: np.ndarray, P: np.ndarray, N: np.ndarray):
        """Per image, the depth (camera z, m) of each sample that faces the camera within 75
        degrees, falls inside the image and has a measurement there, and that measurement."""
        fx, fy, cx, cy = self.K[0, 0], self.K[1, 1], self.K[0, 2], self.K[1, 2]
        for depth, T_cam_base in zip(self.depth_near_m, self.T_cam_base, strict=True):
            T = T_cam_base @ T_base_obj
            p = P @ T[:3, :3].T + T[:3, 3]
            facing = -((N @ T[:3, :3].T) * p).sum(1) > MIN_INCIDENCE_COS * np.linalg.norm(p, axis=1)
            z = np.where(p[:, 2] > 1e-6, p[:, 2], np.inf)
            u = np.rint(p[:, 0] / z * fx + cx).astype(int)
            v = np.rint(p[:, 1] / z * fy + cy).astype(int)
            h, w = depth.shape
            inside = facing & np.isfinite(z) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
            measured = np.zeros(len(p), np.float32)
            measured[inside] = depth[v[inside], u[inside]]
            valid = inside & (measured > 0)
            yield p[valid, 2], measured[valid]

    def visible(
        self, T_base_obj: np.ndarray, points_obj: np.ndarray, normals_obj: np.ndarray, cell_m: float
    ) -> np.ndarray:
        """Which model points (N,) bool these cameras would see at this pose: facing a camera,
        inside its image and, within VISIBLE_DEPTH_M, the nearest model point of their image
        cell (the model occluding itself; the table and the clutter are not modelled). A cell
        spans ``cell_m`` at the points' median depth: about twice the samples' spacing, so that
        a front surface covers every cell it crosses and hides what lies behind it."""
        fx, fy, cx, cy = self.K[0, 0], self.K[1, 1], self.K[0, 2], self.K[1, 2]
        seen = np.zeros(len(points_obj), bool)
        for depth, T_cam_base in zip(self.depth_near_m, self.T_cam_base, strict=True):
            T = T_cam_base @ T_base_obj
            p = points_obj @ T[:3, :3].T + T[:3, 3]
            facing = ((normals_obj @ T[:3, :3].T) * p).sum(1) < 0
            z = np.where(p[:, 2] > 1e-6, p[:, 2], np.inf)
            front = z[np.isfinite(z)]
            if not len(front):
                continue
            cell_px = max(1.0, cell_m * fx / float(np.median(front)))
            u = np.floor((p[:, 0] / z * fx + cx) / cell_px)
            v = np.floor((p[:, 1] / z * fy + cy) / cell_px)
            h, w = (int(n // cell_px) + 1 for n in depth.shape)
            inside = facing & np.isfinite(z) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
            idx = np.nonzero(inside)[0]
            cell = (v[idx] * w + u[idx]).astype(np.int64)
            nearest = np.full(h * w, np.inf)
            np.minimum.at(nearest, cell, z[idx])
            seen[idx[z[idx] <= nearest[cell] + VISIBLE_DEPTH_M]] = True
        return seen
