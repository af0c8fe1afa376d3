"""The part of a mesh's surface that can be seen from outside.

A mesh assembled from CAD parts carries what no camera sees: the inner walls of a housing, the
boards and lens modules inside it (a RealSense housing's mesh: 11 parts, 22 % of its surface
inside). Samples there count in ICP's correspondences with normals that face away from every
camera, so they decide close fits by chance; only the outer surface is evidence. A sample is
outer when a ray from just off it, in at least one of OUTER_DIRECTIONS directions on the side its
normal faces, leaves the mesh without hitting it.
"""

from __future__ import annotations

import numpy as np
import trimesh

from scanbot.lazy import lazy_module

o3d = lazy_module("open3d")

OUTER_DIRECTIONS = 64  # on a Fibonacci sphere: a bore's inner wall is seen along its axis
OFFSET_FRACTION = 1e-4  # of the bounding box's diagonal


def fibonacci_sphere(n: int) -> np.ndarray:
    """n unit vectors spread evenly over the sphere (n, 3)."""
    i = np.arange(n) + 0.5
    polar = np.arccos(1 - 2 * i / n)
    azimuth = np.pi * (1 + 5**0.5) * i
    return np.stack([np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)], axis=1)


def outer_samples(mesh: trimesh.Trimesh, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Per surface sample (points, normals in the mesh's frame and unit), True where it can be
    seen from outside the mesh."""
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
        o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)),
    )
    start = points + OFFSET_FRACTION * float(np.linalg.norm(mesh.extents)) * normals
    seen = np.zeros(len(points), bool)
    for direction in fibonacci_sphere(OUTER_DIRECTIONS):
        ask = np.nonzero(~seen & (normals @ direction > 0.05))[0]
        if not len(ask):
            continue
        rays = np.hstack([start[ask], np.broadcast_to(direction, (len(ask), 3))]).astype(np.float32)
        blocked = scene.test_occlusions(o3d.core.Tensor(rays)).numpy()
        seen[ask[~blocked]] = True
    return seen
