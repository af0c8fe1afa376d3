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
    weak_motions: int = 0  # motions the last step left at the given pose (``degenerate_ratio``)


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
    degenerate_ratio: float = 0.0,
) -> IcpResult:
    """Align ``source`` (N, 3) to ``target`` (M, 3) with normals (M, 3); metres. Each step leaves
    out the motions the correspondences barely constrain (``degenerate_ratio``: see
    ``constrained_step``); 0 keeps every direction."""
    if len(source) < 6 or len(target) < 6:
        raise ValueError("trimmed ICP needs at least 6 source and 6 target points")
    tree = target_tree or cKDTree(target)
    T = np.eye(4) if init is None else np.asarray(init, dtype=float).copy()
    src = source @ T[:3, :3].T + T[:3, 3]
    keep = max(6, int(round(inlier_ratio * len(source))))
    rmse = initial = np.inf
    weak = 0
    for iteration in range(1, max_iterations + 1):
        dist, idx = tree.query(src)
        best = np.argpartition(dist, keep - 1)[:keep] if keep < len(dist) else np.arange(len(dist))
        rmse = float(np.sqrt(np.mean(dist[best] ** 2)))
        if iteration == 1:
            initial = rmse
        p, q, n = src[best], target[idx[best]], target_normals[idx[best]]
        A = np.hstack([np.cross(p, n), n])
        b = -((p - q) * n).sum(axis=1)
        H = A.T @ A
        x = np.linalg.solve(H + 1e-12 * np.eye(6), A.T @ b)
        if degenerate_ratio > 0:
            x, weak = constrained_step(x, p, n, degenerate_ratio, normal_matrix=H)
        step = make_T(so3_exp(x[:3]), x[3:])
        src = src @ step[:3, :3].T + step[:3, 3]
        T = step @ T
        if np.linalg.norm(step[:3, 3]) < tol_m and rotation_angle(step[:3, :3]) < tol_rad:
            return IcpResult(T, rmse, initial, iteration, True, weak)
    return IcpResult(T, rmse, initial, max_iterations, False, weak)


def motion_constraints(
    p: np.ndarray, n: np.ndarray, normal_matrix: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """The point-to-plane normal matrix of points ``p`` with normals ``n`` (N, 3), analysed about
    their centroid c with rotations scaled by their RMS lever arm L, so that its eigenvalues
    compare translations and rotations alike and do not depend on where the base frame is:
    (eigenvalues ascending, eigenvectors as columns over twists (L w, v + w x c), c, L).
    ``normal_matrix``: A^T A about the origin (A = [p x n, n]) when the caller has it, as ICP
    does: the centred matrix is then a 6 x 6 congruence of it, not another pass over the points."""
    c = p.mean(axis=0)
    lever = float(np.sqrt(np.mean(((p - c) ** 2).sum(axis=1)))) or 1.0
    if normal_matrix is None:
        A = np.hstack([np.cross(p, n), n])
        normal_matrix = A.T @ A
    # the twist about the origin from the centred, scaled one: w = w_c / L, v = v_c + c x w_c / L
    M = np.eye(6)
    M[:3, :3] /= lever
    M[3:, :3] = np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]]) / lever
    eigval, eigvec = np.linalg.eigh(M.T @ normal_matrix @ M)
    return eigval, eigvec, c, lever


def constrained_step(
    x: np.ndarray, p: np.ndarray, n: np.ndarray, ratio: float, *, normal_matrix: np.ndarray | None = None
) -> tuple[np.ndarray, int]:
    """The point-to-plane step x = (rotation vector, translation) about the origin, with its
    components along the weakly constrained motions removed (Zhang, Kaess and Singh, "On
    degeneracy of optimization-based state estimation problems", ICRA 2016: solution remapping).

    A motion whose eigenvalue (``motion_constraints``) is below ``ratio`` times the largest moves
    the points almost only within their own surfaces (a box seen on two faces slides along the
    third axis; a profile along its length): the data cannot tell where the frame is along it,
    and a full step there only fits noise, by millimetres. The pose the frame came with (the
    encoders') is kept along those motions. Returns the step and how many motions it left out
    (x itself, 0, when none is that weak). ``normal_matrix``: as for ``motion_constraints``."""
    eigval, eigvec, c, lever = motion_constraints(p, n, normal_matrix)
    weak = eigval < ratio * eigval[-1]
    if not weak.any():
        return x, 0
    x_c = np.concatenate([lever * x[:3], x[3:] + np.cross(x[:3], c)])  # the same step about c
    strong = eigvec[:, ~weak]
    x_c = strong @ (strong.T @ x_c)
    w = x_c[:3] / lever
    return np.concatenate([w, x_c[3:] - np.cross(w, c)]), int(weak.sum())
