"""Reconstruction quality against the ground-truth mesh: surface distance and completeness of
the surface the cameras could see."""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from scanbot.geometry.camera import Intrinsics
from scanbot.geometry.se3 import inv_T, transform_points
from scanbot.lazy import lazy_module

o3d = lazy_module("open3d")  # imported on first use


def _scene(mesh: trimesh.Trimesh) -> o3d.t.geometry.RaycastingScene:
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(mesh.vertices), dtype=o3d.core.float32),
        o3d.core.Tensor(np.asarray(mesh.faces), dtype=o3d.core.uint32),
    )
    return scene


def ray_cast_hits(mesh_obj: trimesh.Trimesh, origins_obj: np.ndarray, dirs_obj: np.ndarray) -> np.ndarray:
    """Whether each ray (origins and directions, (N, 3) in the mesh frame) hits the mesh."""
    rays = np.hstack([origins_obj, dirs_obj]).astype(np.float32)
    return np.isfinite(_scene(mesh_obj).cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy())


def surface_distance_m(
    mesh_obj: trimesh.Trimesh, T_base_obj: np.ndarray, points_base: np.ndarray
) -> np.ndarray:
    """Unsigned distance of each point (N, 3, base frame) to the mesh placed at T_base_obj."""
    if len(points_base) == 0:
        return np.zeros(0)
    points_obj = transform_points(inv_T(T_base_obj), points_base)
    return _scene(mesh_obj).compute_distance(o3d.core.Tensor(points_obj, dtype=o3d.core.float32)).numpy()


def visible_surface_samples(
    mesh_obj: trimesh.Trimesh,
    T_base_obj: np.ndarray,
    cameras_T_base_cam: list[np.ndarray],
    intr: Intrinsics,
    *,
    n_samples: int = 20000,
    max_range_m: float = 3.5,
    seed: int = 0,
) -> np.ndarray:
    """Points (K, 3, base frame) sampled evenly on the mesh that at least one camera sees: facing
    it, inside its image, and not hidden behind another part of the object."""
    points_obj, face = trimesh.sample.sample_surface(mesh_obj, n_samples, seed=seed)
    normals_obj = mesh_obj.face_normals[face]
    scene = _scene(mesh_obj)
    seen = np.zeros(len(points_obj), bool)
    for T_base_cam in cameras_T_base_cam:
        T_obj_cam = inv_T(T_base_obj) @ T_base_cam
        centre = T_obj_cam[:3, 3]
        to_cam = centre - points_obj
        dist = np.linalg.norm(to_cam, axis=1)
        facing = (normals_obj * to_cam).sum(1) > 0.05 * dist
        p_cam = transform_points(inv_T(T_obj_cam), points_obj)
        in_front = p_cam[:, 2] > 1e-3
        uv = intr.project(np.where(in_front[:, None], p_cam, 1.0))
        inside = in_front & (uv[:, 0] > -0.5) & (uv[:, 0] < intr.width - 0.5) & (uv[:, 1] > -0.5)
        inside &= (uv[:, 1] < intr.height - 0.5) & (p_cam[:, 2] < max_range_m)
        candidates = np.nonzero(facing & inside & ~seen)[0]
        if candidates.size == 0:
            continue
        dirs = -to_cam[candidates] / dist[candidates, None]
        rays = np.hstack([np.repeat(centre[None], candidates.size, 0), dirs]).astype(np.float32)
        hit = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
        seen[candidates[np.abs(hit - dist[candidates]) < 1e-3]] = True
    return transform_points(T_base_obj, points_obj[seen])


def completeness(visible_base: np.ndarray, points_base: np.ndarray, threshold_m: float = 0.002) -> float:
    """Share of the visible surface samples within threshold_m of a reconstructed point."""
    if len(visible_base) == 0:
        return 0.0
    if len(points_base) == 0:
        return 0.0
    dist, _ = cKDTree(points_base).query(visible_base)
    return float((dist < threshold_m).mean())


def aligned_surface_distance_m(
    mesh_obj: trimesh.Trimesh, T_base_obj: np.ndarray, points_base: np.ndarray, *, iterations: int = 30
) -> np.ndarray:
    """Surface distance after the best rigid fit of the points to the mesh (trimmed
    point-to-plane ICP from the true pose): the shape error alone, without the reconstruction's
    global offset."""
    from scanbot.perception.icp import trimmed_icp

    if len(points_base) < 6:
        return surface_distance_m(mesh_obj, T_base_obj, points_base)
    samples, face = trimesh.sample.sample_surface_even(mesh_obj, 20000, seed=0)
    target = transform_points(T_base_obj, np.asarray(samples))
    normals = mesh_obj.face_normals[face] @ T_base_obj[:3, :3].T
    fit = trimmed_icp(points_base, target, normals, inlier_ratio=0.95, max_iterations=iterations)
    return surface_distance_m(mesh_obj, T_base_obj, transform_points(fit.T_target_source, points_base))
