"""Pinhole camera model in the OpenCV convention (x right, y down, z forward; pixel centres at
integer coordinates) and the one conversion to and from MuJoCo's camera axes."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# MuJoCo cameras look along -z with y up; OpenCV looks along +z with y down. The flip is its own
# inverse, so one function serves both directions.
_FLIP_YZ = np.diag([1.0, -1.0, -1.0, 1.0])


def convert_camera_axes(T_a_cam: np.ndarray) -> np.ndarray:
    """Swap a camera pose, shape (4, 4), between MuJoCo and OpenCV camera axes (self-inverse)."""
    return T_a_cam @ _FLIP_YZ


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics. ``fx``, ``fy``, ``cx``, ``cy`` in pixels; image ``width`` x ``height``."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def K(self) -> np.ndarray:
        """Camera matrix, shape (3, 3) float64."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def fovy_deg(self) -> float:
        """Vertical field of view that MuJoCo needs for the same projection (image edges at
        -0.5 and height - 0.5 in OpenCV pixel coordinates)."""
        return math.degrees(2.0 * math.atan(self.height / (2.0 * self.fy)))

    def to_dict(self) -> dict:
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "K": self.K.tolist(),
        }

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """Points in the camera frame, shape (N, 3), z > 0 -> pixel coordinates (u, v), shape (N, 2)."""
        z = points_cam[:, 2]
        return np.column_stack(
            [self.fx * points_cam[:, 0] / z + self.cx, self.fy * points_cam[:, 1] / z + self.cy]
        )

    def backproject(self, uv: np.ndarray, z_m: np.ndarray) -> np.ndarray:
        """Pixels (u, v), shape (N, 2), with z-depth in metres, shape (N,) -> points_cam, shape (N, 3)."""
        x = (uv[:, 0] - self.cx) / self.fx * z_m
        y = (uv[:, 1] - self.cy) / self.fy * z_m
        return np.column_stack([x, y, z_m])

    def depth_to_points(self, depth_m: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """Back-project every valid pixel (depth > 0, and inside ``mask`` if given) of a z-depth
        image, shape (H, W) float32 metres, to points in the camera frame, shape (N, 3) float64."""
        valid = depth_m > 0
        if mask is not None:
            valid &= mask
        v, u = np.nonzero(valid)
        uv = np.column_stack([u, v]).astype(np.float64)
        return self.backproject(uv, depth_m[v, u].astype(np.float64))
