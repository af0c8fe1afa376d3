"""Points of a fused cloud that the keyframes' segmentations agree on (docs/clutter.md).

One keyframe's segmentation can let a neighbour in (a part pressed against the target at one
depth, or the small face of one beside it); the next keyframe, seeing the two apart, leaves it
out. Fused, that keyframe's neighbour points stay in the reconstruction and pull the multi-view
estimate. Each fused point is therefore put to every keyframe that sees it: projected into the
keyframe at its refined pose, the point is seen there when the keyframe measured a depth within
``DEPTH_TOLERANCE_M`` of the point's own (hidden behind something nearer, or off the image: no
vote), and it is voted in when it falls inside that keyframe's segmentation (dilated by
``MASK_DILATION_PX``, so that the target's rim, where the refined pose's sub-millimetre error puts
it just outside, keeps its votes). A point stays when at least ``share`` of the keyframes that see
it vote it in, or when none sees it: a neighbour only the keyframe that let it in sees stays.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from scanbot.geometry.camera import Intrinsics
from scanbot.geometry.se3 import transform_points

DEPTH_TOLERANCE_M = 0.004  # about 3 sigma of the depth noise at the scan's 0.3-0.5 m
# a wider band would take in a neighbour's pixels just behind the target's silhouette
MASK_DILATION_PX = 1


@dataclass
class KeyframeMask:
    """What one keyframe says about the target: its segmentation and where it saw surface."""

    T_base_cam: np.ndarray  # (4, 4), the keyframe's refined pose
    depth_m: np.ndarray  # (H, W) float32, 0 where the sensor returned nothing
    segmented_mask: np.ndarray  # (H, W) bool, the segmentation before the reconstruction's erosion


def consensus_votes(
    points_base: np.ndarray, keyframes: list[KeyframeMask], intr: Intrinsics
) -> tuple[np.ndarray, np.ndarray]:
    """Per point (N, 3), the keyframes that see it and those of them whose mask holds it: two
    (N,) int arrays."""
    seen = np.zeros(len(points_base), dtype=np.int32)
    inside = np.zeros(len(points_base), dtype=np.int32)
    kernel = np.ones((2 * MASK_DILATION_PX + 1,) * 2, np.uint8)
    for key in keyframes:
        p_cam = transform_points(np.linalg.inv(key.T_base_cam), points_base)
        in_front = p_cam[:, 2] > 1e-6
        uv = np.full((len(p_cam), 2), -1.0)
        uv[in_front] = intr.project(p_cam[in_front])
        u, v = np.rint(uv[:, 0]).astype(int), np.rint(uv[:, 1]).astype(int)
        on_image = in_front & (u >= 0) & (u < intr.width) & (v >= 0) & (v < intr.height)
        idx = np.flatnonzero(on_image)
        measured = key.depth_m[v[idx], u[idx]]
        sees = (measured > 0) & (np.abs(measured - p_cam[idx, 2]) < DEPTH_TOLERANCE_M)
        idx = idx[sees]
        grown = cv2.dilate(key.segmented_mask.astype(np.uint8), kernel).astype(bool)
        seen[idx] += 1
        inside[idx] += grown[v[idx], u[idx]]
    return seen, inside


def consensus_keep(
    points_base: np.ndarray, keyframes: list[KeyframeMask], intr: Intrinsics, share: float
) -> np.ndarray:
    """(N,) bool: the points at least ``share`` of the keyframes that see them hold in their mask
    (and those no keyframe sees)."""
    seen, inside = consensus_votes(points_base, keyframes, intr)
    return (seen == 0) | (inside >= share * seen)
