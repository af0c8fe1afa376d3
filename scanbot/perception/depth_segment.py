"""Object segmentation from geometry (``segmentation.method: depth``), for parts that do not
contrast with the table or lie among others of their colour.

Every pixel with depth is lifted into the base frame at the believed camera pose; what lies
within ``depth_table_clearance_m`` of the table top (the plane z = ``table_z_m`` of the base
frame) or beyond ``depth_max_height_m`` above it is not an object. Pixels whose depth jumps by
more than ``depth_step_m`` from a neighbour's are boundaries. The object pixels less the
boundaries split into connected components, and the scan's rule picks one: the camera aims at
the target, so the component under the image centre, else the one nearest it. The boundary
pixels next to it rejoin it. Deterministic (no random sampling), and a few milliseconds a frame.
Parts that touch at one depth stay one component: a pile needs a split this does not make.
"""

from __future__ import annotations

import cv2
import numpy as np

from scanbot.config import SegmentationSpec
from scanbot.geometry.camera import Intrinsics


def segment_by_depth(
    depth_m: np.ndarray, T_base_cam: np.ndarray, intr: Intrinsics, spec: SegmentationSpec
) -> np.ndarray:
    """Boolean mask (H, W) of the object the camera aims at, from depth alone."""
    valid = depth_m > 0
    v, u = np.nonzero(valid)
    points_cam = intr.backproject(
        np.column_stack([u, v]).astype(np.float64), depth_m[v, u].astype(np.float64)
    )
    height = points_cam @ T_base_cam[2, :3] + T_base_cam[2, 3] - spec.table_z_m  # z in the base frame
    above = np.zeros(depth_m.shape, bool)
    above[v, u] = (height > spec.depth_table_clearance_m) & (height < spec.depth_max_height_m)
    # a depth step to any 4-neighbour marks a boundary between surfaces
    d = depth_m.astype(np.float32)
    step = np.zeros(d.shape, bool)
    jump_x = np.abs(np.diff(d, axis=1)) > spec.depth_step_m
    jump_y = np.abs(np.diff(d, axis=0)) > spec.depth_step_m
    step[:, 1:] |= jump_x
    step[:, :-1] |= jump_x
    step[1:, :] |= jump_y
    step[:-1, :] |= jump_y
    core = above & ~step
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(core.astype(np.uint8), connectivity=8)
    if n <= 1:
        return np.zeros(depth_m.shape, bool)
    big = np.nonzero(stats[1:, cv2.CC_STAT_AREA] >= spec.min_pixels)[0] + 1
    if not len(big):
        return np.zeros(depth_m.shape, bool)
    h, w = depth_m.shape
    centre = (int(round(intr.cy)), int(round(intr.cx)))
    chosen = labels[centre] if 0 <= centre[0] < h and 0 <= centre[1] < w else 0
    if chosen not in set(big.tolist()):
        # the component nearest the image centre: the smallest pixel distance of any of its pixels
        ys, xs = np.nonzero(np.isin(labels, big))
        nearest = np.argmin((ys - intr.cy) ** 2 + (xs - intr.cx) ** 2)
        chosen = labels[ys[nearest], xs[nearest]]
    mask = labels == chosen
    # its boundary pixels (above the table, next to it) rejoin it
    grown = cv2.dilate(mask.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    return mask | (grown & above & step)
