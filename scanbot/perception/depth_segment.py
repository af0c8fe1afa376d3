"""Object segmentation from geometry (``segmentation.method: depth``), for parts that do not
contrast with the table or lie among others of their colour.

1. Every pixel with depth is lifted into the base frame at the believed camera pose; what lies
   within ``depth_table_clearance_m`` of the table top (the plane z = ``table_z_m`` of the base
   frame) or beyond ``depth_max_height_m`` above it is not an object.
2. Pixels whose depth jumps by more than ``depth_step_m`` from a 4-neighbour's, or where the
   surface folds by more than ``depth_crease_deg``, are boundaries; the rest splits into
   connected fragments. A fold is a continuous surface, so the fragments on both sides of one
   grow into its band until they meet; across a step a gap stays.
3. The seed is the fragment the scan aims at: the one under the image centre, else the one
   nearest it. A seed larger than the target can be (``depth_max_extent_m``: the target's
   diameter) holds a neighbour met at a smaller step: the frame is split again at finer steps.
4. Fragments within ``depth_join_gap_m`` of what is joined, in 3D, join it, nearest first (those
   lying behind it first, those in front of it, which occlude it, last), while the whole stays
   within the target's extent. One part's own steps and folds (a valve's body, sockets and
   handle; a box's top and sides) split it too; a neighbour would make it larger than the
   target is.
5. The boundary pixels next to the result rejoin it.

Deterministic; 0.05-0.3 s a 640 x 480 frame. Parts that meet on one continuous surface (a
neighbour pressed flush against the target) show neither step nor fold, and the small face of a
neighbour next to the target fits within its size: such pixels join the target. A part lying on
the target across the image centre is taken for it.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from scanbot.config import SegmentationSpec
from scanbot.geometry.camera import Intrinsics

MAX_SAMPLES = 1500  # 3D points per fragment that the joining compares
MIN_FRAGMENT_PX = 5  # smaller fragments are noise; the boundary pixels rejoin them
STEP_FRACTIONS = (1.0, 2 / 3, 1 / 2)  # of depth_step_m: finer splits while the seed is too large
BOUNDARY_REJOIN_PX = 4  # a step's or a fold's band is a few pixels wide
EXTENT_MARGIN = 1.1  # x the diameter: depth noise and flying pixels at the silhouette


def for_target(spec: SegmentationSpec, diameter_m: float) -> SegmentationSpec:
    """The spec a target of this diameter is segmented with: a null ``depth_max_extent_m`` (the
    default) becomes EXTENT_MARGIN x the diameter."""
    if spec.method != "depth" or spec.depth_max_extent_m is not None:
        return spec
    return dataclasses.replace(spec, depth_max_extent_m=EXTENT_MARGIN * diameter_m)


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
    xyz = np.zeros((*depth_m.shape, 3), np.float32)
    xyz[v, u] = points_cam @ T_base_cam[:3, :3].T + T_base_cam[:3, 3]
    limit = spec.depth_max_extent_m
    fractions = STEP_FRACTIONS if limit is not None else STEP_FRACTIONS[:1]
    for k, fraction in enumerate(fractions):
        step_m = fraction * spec.depth_step_m
        found = _fragments(depth_m, above, step_m, intr, spec.min_pixels, spec.depth_crease_deg)
        if found is None:
            return np.zeros(depth_m.shape, bool)
        labels, members, seed, step = found
        if limit is None:
            joined = [seed]
        elif k < len(fractions) - 1 and extent_m(_sample(xyz, members[seed])) > limit:
            continue  # the seed holds a neighbour too
        else:
            joined = _join(members, seed, xyz, depth_m, spec)
        break
    mask = np.isin(labels, joined)
    # the boundary pixels next to it (above the table, reached through boundary pixels within
    # BOUNDARY_REJOIN_PX) rejoin it
    tiny = [k for k, idx in members.items() if len(idx) < MIN_FRAGMENT_PX]  # specks between folds
    boundary = (above & (step | np.isin(labels, tiny))).astype(np.uint8)
    out = mask.astype(np.uint8)
    for _ in range(BOUNDARY_REJOIN_PX):
        out = cv2.dilate(out, np.ones((3, 3), np.uint8)) & (boundary | mask.astype(np.uint8))
    return out.astype(bool)


def _fragments(depth_m, above, step_m: float, intr: Intrinsics, min_pixels: int, crease_deg: float = 0.0):
    """The pixels above the table split at depth steps larger than ``step_m`` into 8-connected
    fragments: (labels, each fragment's flat pixel indices, the seed, the step pixels), or None
    when no fragment has ``min_pixels``."""
    d = depth_m.astype(np.float32)
    step = np.zeros(d.shape, bool)
    jump_x = np.abs(np.diff(d, axis=1)) > step_m
    jump_y = np.abs(np.diff(d, axis=0)) > step_m
    step[:, 1:] |= jump_x
    step[:, :-1] |= jump_x
    step[1:, :] |= jump_y
    step[:-1, :] |= jump_y
    fold = creases(depth_m, intr, crease_deg) & above & ~step if crease_deg > 0 else None
    n, labels = cv2.connectedComponents(
        (above & ~step & ~(fold if fold is not None else False)).astype(np.uint8), connectivity=8
    )
    if fold is not None:
        # a fold is a continuous surface: the fragments on both sides grow into its band until
        # they meet, so that they lie next to each other in 3D (and join) as a step's do not
        grown = labels.astype(np.float32)
        for _ in range(FOLD_BAND_PX):
            wider = cv2.dilate(grown, np.ones((3, 3), np.uint8))
            grown = np.where(fold & (grown == 0), wider, grown)
        labels = grown.astype(np.int32)
        step = step | (fold & (labels == 0))
    flat = labels.ravel()
    order = np.argsort(flat, kind="stable")
    starts = np.searchsorted(flat[order], np.arange(n + 1))
    members = {k: order[starts[k] : starts[k + 1]] for k in range(1, n)}
    big = [k for k, idx in members.items() if len(idx) >= min_pixels]
    if not big:
        return None
    h, w = depth_m.shape
    centre = (int(round(intr.cy)), int(round(intr.cx)))
    seed = int(labels[centre]) if 0 <= centre[0] < h and 0 <= centre[1] < w else 0
    if seed not in big:
        # the fragment nearest the image centre: the smallest pixel distance of any of its pixels
        ys, xs = np.nonzero(np.isin(labels, big))
        nearest = np.argmin((ys - intr.cy) ** 2 + (xs - intr.cx) ** 2)
        seed = int(labels[ys[nearest], xs[nearest]])
    return labels, members, seed, step


CREASE_SPAN_PX = 2  # normals compared this far to either side of a pixel
FOLD_BAND_PX = 4  # how far fragments grow into a fold's band (it is about 2 CREASE_SPAN_PX wide)


def creases(depth_m: np.ndarray, intr: Intrinsics, crease_deg: float) -> np.ndarray:
    """Pixels where the surface folds by more than ``crease_deg`` (H, W) bool: normals from the
    depth smoothed over 5 x 5 valid pixels, compared CREASE_SPAN_PX to either side. Where two
    parts meet without a depth step (a neighbour pressed into a concave corner with the
    target), the fold is the only boundary depth shows."""
    valid = (depth_m > 0).astype(np.float32)
    kernel = (5, 5)
    weight = cv2.blur(valid, kernel)
    smooth = np.where(
        weight > 0, cv2.blur(depth_m.astype(np.float32) * valid, kernel) / np.maximum(weight, 1e-6), 0
    )
    h, w = depth_m.shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    P = np.stack([(u - intr.cx) / intr.fx * smooth, (v - intr.cy) / intr.fy * smooth, smooth], axis=-1)
    du = np.zeros_like(P)
    dv = np.zeros_like(P)
    du[:, 1:-1] = P[:, 2:] - P[:, :-2]
    dv[1:-1] = P[2:] - P[:-2]
    n = np.cross(du, dv)
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    r, cos = CREASE_SPAN_PX, np.float32(np.cos(np.radians(crease_deg)))
    fold = np.zeros((h, w), bool)
    fold[:, r:-r] |= (n[:, : -2 * r] * n[:, 2 * r :]).sum(-1) < cos
    fold[r:-r] |= (n[: -2 * r] * n[2 * r :]).sum(-1) < cos
    return fold & (depth_m > 0)


def _sample(xyz: np.ndarray, flat_indices: np.ndarray) -> np.ndarray:
    points = xyz.reshape(-1, 3)[flat_indices]
    return points[:: max(1, len(points) // MAX_SAMPLES)]


def _join(
    members: dict[int, np.ndarray], seed: int, xyz: np.ndarray, depth_m: np.ndarray, spec: SegmentationSpec
) -> list[int]:
    """The seed and the fragments that continue it (step 4 of the module's docstring). Among the
    fragments near enough, those that lie behind or level with what is joined where they meet
    come first (the target's own sides and steps, turning away from the camera), those in front
    of it last (a part lying on the target occludes it): the size limit is spent on the target."""
    from scipy.spatial import ConvexHull, QhullError, cKDTree

    gap_m, limit = spec.depth_join_gap_m, spec.depth_max_extent_m
    flat_depth = depth_m.ravel()

    def sample(idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        idx = idx[:: max(1, len(idx) // MAX_SAMPLES)]
        return xyz.reshape(-1, 3)[idx], flat_depth[idx]

    union, union_depth = sample(members[seed])
    hull = _hull_points(union, ConvexHull, QhullError)
    centre = union.mean(axis=0)
    # only fragments that could lie within the target's extent of the seed take part
    pending = {k: sample(idx) for k, idx in members.items() if k != seed and len(idx) >= MIN_FRAGMENT_PX}
    pending = {k: p for k, p in pending.items() if np.linalg.norm(p[0] - centre, axis=1).min() <= limit}
    gaps = {k: np.inf for k in pending}
    in_front = dict.fromkeys(pending, False)
    joined, added = [seed], (union, union_depth)
    while pending:
        if added is not None:  # gaps shrink only by what joined last
            tree = cKDTree(added[0])
            for k, (p, d) in pending.items():
                dist, nearest = tree.query(p, distance_upper_bound=gap_m)
                close = np.isfinite(dist)
                if close.any() and dist.min() < gaps[k]:
                    gaps[k] = float(dist.min())
                    in_front[k] = (
                        float(np.median(d[close] - added[1][nearest[close]])) < -spec.depth_step_m / 2
                    )
        near = [k for k in pending if gaps[k] <= gap_m]
        if not near:
            break
        k = min(near, key=lambda k: (in_front[k], gaps[k], k))
        points, depths = pending.pop(k)
        candidate = np.vstack([hull, points])
        if extent_m(candidate) <= limit:
            joined.append(k)
            added = points, depths
            hull = _hull_points(candidate, ConvexHull, QhullError)
        else:
            added = None
    return joined


def _hull_points(points: np.ndarray, ConvexHull, QhullError) -> np.ndarray:
    try:
        return points[ConvexHull(points).vertices]
    except (QhullError, ValueError):  # flat or too few: every point is a candidate
        return points


def extent_m(points: np.ndarray) -> float:
    """The largest distance between two of the points (over their convex hull's vertices)."""
    from scipy.spatial import ConvexHull, QhullError
    from scipy.spatial.distance import pdist

    points = _hull_points(points, ConvexHull, QhullError)
    return float(pdist(points).max()) if len(points) > 1 else 0.0
