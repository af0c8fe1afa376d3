"""Means on SE(3) for fusing pose estimates (paper §2.2, eq. 2 and 6-11). Rotations are averaged
on SO(3); translations in R^3. (Symmetry-aware alignment: scanbot.evaluation.metrics.)
"""

from __future__ import annotations

import numpy as np

from scanbot.geometry.se3 import make_T, so3_exp, so3_log_batch


def _weights(n: int, weights: np.ndarray | None) -> np.ndarray:
    w = np.ones(n) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != (n,) or np.any(w < 0) or w.sum() <= 0:
        raise ValueError("weights must be non-negative, one per pose, and not all zero")
    return w / w.sum()


def weighted_translation_mean(translations: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Eq. (2) with the weights normalised to sum to one (the paper's 1/m with w_i = 1)."""
    t = np.asarray(translations, dtype=float)
    return _weights(len(t), weights) @ t


def karcher_mean(
    rotations: np.ndarray,
    weights: np.ndarray | None = None,
    *,
    tol_rad: float = 1e-12,
    max_iterations: int = 100,
) -> np.ndarray:
    """Weighted Riemannian (Karcher) mean, eq. (6), by the iteration of eq. (7)-(9).

    Eq. (7) initialises with the weighted sum of the logarithms; as printed that sum lies in
    so(3), so it is mapped onto SO(3) by the exponential. Then r = sum w_i log(R_a^T R_i) (eq. 8)
    and R_a <- R_a exp(r) (eq. 9) until |r| < tol_rad.
    """
    R = np.asarray(rotations, dtype=float)
    w = _weights(len(R), weights)[:, None]
    # batched logarithms; the weighted terms summed in order (a running sum, as eq. (7)-(8) read)
    Ra = _karcher_iterations(so3_exp(_running_sum(w * so3_log_batch(R))), R, w, tol_rad, max_iterations)
    # Eq. (7) starts at the weighted mean of the logarithms taken at the identity. For rotations
    # near a half turn that start can be a critical point of eq. (6) that is no minimum (the
    # antipode of the mean: the iteration of eq. (8)-(9) cannot leave it). The chordal mean
    # (eq. 10-11) lies near the minimum for any cluster: where it costs clearly less, iterate
    # from it instead. Where eq. (7) found the minimum its result stands, bit for bit.
    chordal = chordal_mean(R, w[:, 0])
    if _karcher_cost(Ra, R, w) > _karcher_cost(chordal, R, w) * (1 + 1e-9) + 1e-15:
        Ra = _karcher_iterations(chordal, R, w, tol_rad, max_iterations)
    return Ra


def _karcher_iterations(
    Ra: np.ndarray, R: np.ndarray, w: np.ndarray, tol_rad: float, max_iterations: int
) -> np.ndarray:
    """Eq. (8)-(9) from Ra until the step is below tol_rad."""
    for _ in range(max_iterations):
        r = _running_sum(w * so3_log_batch(Ra.T @ R))
        Ra = Ra @ so3_exp(r)
        if np.linalg.norm(r) < tol_rad:
            break
    return Ra


def _karcher_cost(Ra: np.ndarray, R: np.ndarray, w: np.ndarray) -> float:
    """The objective of eq. (6): sum w_i theta(R_a^T R_i)^2 (||log||_F^2 = 2 theta^2, halved)."""
    return float((w[:, 0] * (so3_log_batch(Ra.T @ R) ** 2).sum(1)).sum())


def _running_sum(terms: np.ndarray) -> np.ndarray:
    """terms[0] + terms[1] + ... in that order (np.cumsum is sequential, unlike np.sum's
    pairwise reduction), so that the mean does not depend on how it is vectorised."""
    return np.cumsum(terms, axis=0)[-1]


def chordal_mean(rotations: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Closed-form approximation, eq. (10)-(11): project the weighted mean of the R_i^T onto
    SO(3) by SVD (R_t = U S V^T; R_a = V U^T, or V H U^T with H = diag(1, 1, -1) when
    det(R_t) <= 0), which is the chordal L2 mean."""
    R = np.asarray(rotations, dtype=float)
    w = _weights(len(R), weights)
    Rt = np.einsum("k,kji->ij", w, R)  # sum w_i R_i^T
    U, _, Vt = np.linalg.svd(Rt)
    V = Vt.T
    if np.linalg.det(Rt) > 0:
        return V @ U.T
    return V @ np.diag([1.0, 1.0, -1.0]) @ U.T


def pose_mean(
    poses: list[np.ndarray], weights: np.ndarray | None = None, *, method: str = "karcher"
) -> np.ndarray:
    """Weighted mean pose: eq. (2) for the translations, Karcher (eq. 6-9) or chordal (eq. 10-11)
    for the rotations."""
    R = np.array([T[:3, :3] for T in poses])
    t = np.array([T[:3, 3] for T in poses])
    rot = karcher_mean(R, weights) if method == "karcher" else chordal_mean(R, weights)
    return make_T(rot, weighted_translation_mean(t, weights))
