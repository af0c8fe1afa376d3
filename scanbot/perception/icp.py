"""Trimmed ICP (point-to-plane): each iteration keeps the best ``inlier_ratio`` of the
nearest-neighbour correspondences instead of a fixed distance threshold (the paper's choice,
robust to partial overlap and false matches). Open3D's ICP only offers a distance threshold, so
the loop is written here; each step is the linearized point-to-plane least squares solved as a
6x6 system (Open3D's own estimator reduces in parallel and is not bit-reproducible, and the
same scenario and seed must give identical results)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from scanbot.geometry.se3 import make_T, rotation_angle, so3_exp


@dataclass
class IcpResult:
    T_target_source: np.ndarray  # maps source points onto the target, shape (4, 4)
    rmse_m: float  # over the kept correspondences at the last iteration
    initial_rmse_m: float  # the same at the initial pose
    iterations: int
    converged: bool


def trimmed_icp(
    source: np.ndarray,
    target: np.ndarray,
    target_normals: np.ndarray,
    *,
    init: np.ndarray | None = None,
    inlier_ratio: float = 0.8,
    max_iterations: int = 30,
    tol_m: float = 1e-6,
    tol_rad: float = 1e-6,
    target_tree: cKDTree | None = None,
) -> IcpResult:
    """Align ``source`` (N, 3) to ``target`` (M, 3) with normals (M, 3); metres."""
    if len(source) < 6 or len(target) < 6:
        raise ValueError("trimmed ICP needs at least 6 source and 6 target points")
    tree = target_tree or cKDTree(target)
    T = np.eye(4) if init is None else np.asarray(init, dtype=float).copy()
    src = source @ T[:3, :3].T + T[:3, 3]
    keep = max(6, int(round(inlier_ratio * len(source))))
    rmse = initial = np.inf
    for iteration in range(1, max_iterations + 1):
        dist, idx = tree.query(src)
        best = np.argpartition(dist, keep - 1)[:keep] if keep < len(dist) else np.arange(len(dist))
        rmse = float(np.sqrt(np.mean(dist[best] ** 2)))
        if iteration == 1:
            initial = rmse
        p, q, n = src[best], target[idx[best]], target_normals[idx[best]]
        A = np.hstack([np.cross(p, n), n])
        b = -((p - q) * n).sum(axis=1)
        x = np.linalg.solve(A.T @ A + 1e-12 * np.eye(6), A.T @ b)
        step = make_T(so3_exp(x[:3]), x[3:])
        src = src @ step[:3, :3].T + step[:3, 3]
        T = step @ T
        if np.linalg.norm(step[:3, 3]) < tol_m and rotation_angle(step[:3, :3]) < tol_rad:
            return IcpResult(T, rmse, initial, iteration, True)
    return IcpResult(T, rmse, initial, max_iterations, False)
