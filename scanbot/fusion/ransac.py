"""RANSAC on SE(3) (paper §2.2): fuse per-view pose estimates into one.

Hypotheses are the single estimates; an estimate is an inlier of a hypothesis when its
translation lies within ``translation_threshold_m`` by eq. (1) and its rotation within
``rotation_threshold_rad`` by eq. (3), both modulo the object's symmetries. The largest consensus
set (ties: larger summed score) is regressed by the weighted Karcher mean (eq. 6-9) and the
weighted translation mean (eq. 2); inliers are then re-selected around that mean once.
"""

from __future__ import annotations

import numpy as np

from scanbot.config import RansacSpec
from scanbot.fusion.base import FusionResult, FusionStrategy, ViewEstimates, check_poses, register
from scanbot.fusion.means import pose_mean
from scanbot.geometry.se3 import make_T


def ransac_se3(
    poses: list[np.ndarray],
    scores: list[float] | None = None,
    *,
    translation_threshold_m: float,
    rotation_threshold_rad: float,
    min_inliers: int = 3,
    symmetries: list[np.ndarray] | None = None,
) -> FusionResult:
    """Fuse ``poses`` (T_base_obj, one per estimate) weighted by ``scores``."""
    n = len(poses)
    if n == 0:
        return FusionResult(None, no_estimate_reason="no estimates to fuse")
    check_poses(poses)
    w = np.ones(n) if scores is None else np.asarray(scores, dtype=float)
    sym = symmetries or [np.eye(4)]

    R = np.array([np.asarray(T)[:3, :3] for T in poses])
    t = np.array([np.asarray(T)[:3, 3] for T in poses])
    S_R = np.array([S[:3, :3] for S in sym])
    S_t = np.array([S[:3, 3] for S in sym])
    # every pose composed with every symmetry: rotations (n, k, 3, 3), translations (n, k, 3)
    RS = np.einsum("nij,kjl->nkil", R, S_R)
    tS = np.einsum("nij,kj->nki", R, S_t) + t[:, None, :]
    cos_thr = np.cos(rotation_threshold_rad)

    def inliers_of(R_ref: np.ndarray, t_ref: np.ndarray) -> tuple[list[int], list[np.ndarray]]:
        """Estimates within both thresholds of (R_ref, t_ref), each as its nearest symmetric
        equivalent (eq. 3 is the angle: compared through the trace, cos = (tr - 1) / 2)."""
        cos = (np.einsum("ij,nkij->nk", R_ref, RS) - 1.0) / 2.0
        k = np.argmax(cos, axis=1)
        rows = np.arange(len(poses))
        ok = (cos[rows, k] > cos_thr) & (
            np.linalg.norm(tS[rows, k] - t_ref, axis=1) < translation_threshold_m
        )
        idx = [int(i) for i in np.nonzero(ok)[0]]
        return idx, [make_T(RS[i, k[i]], tS[i, k[i]]) for i in idx]

    best_idx, best_key = None, (-1, -np.inf)
    for h in range(n):  # every estimate is a hypothesis: exhaustive, so deterministic
        idx, _ = inliers_of(R[h], t[h])
        key = (len(idx), float(w[idx].sum()))
        if key > best_key:
            best_idx, best_key = h, key
    idx, aligned = inliers_of(R[best_idx], t[best_idx])
    if len(idx) < min_inliers:
        return FusionResult(
            None,
            confidence=len(idx) / n,
            inliers=idx,
            no_estimate_reason=f"no consensus: at most {len(idx)} agreeing estimates, need {min_inliers}",
        )
    if w[idx].sum() <= 0:
        return FusionResult(
            None,
            confidence=len(idx) / n,
            inliers=idx,
            no_estimate_reason=f"the {len(idx)} agreeing estimates all score 0: there is nothing to weigh",
        )
    mean = pose_mean(aligned, w[idx])
    idx2, aligned2 = inliers_of(mean[:3, :3], mean[:3, 3])  # re-select around the regressed pose
    if len(idx2) >= len(idx):
        idx, aligned = idx2, aligned2
        mean = pose_mean(aligned, w[idx])
    return FusionResult(mean, confidence=len(idx) / n, inliers=idx)


@register
class RansacFusion(FusionStrategy):
    """The paper's fusion (§2.2) behind the strategy interface (spec: fusion.ransac)."""

    name = "ransac"
    spec_class = RansacSpec

    def _fuse(
        self,
        views: list[ViewEstimates],
        *,
        symmetries: list[np.ndarray],
        diameter_m: float,
        centre_obj: np.ndarray,
        seed: int,
    ) -> FusionResult:
        poses = [T for v in views for T, _ in v.candidates]
        scores = [s for v in views for _, s in v.candidates]
        result = ransac_se3(
            poses,
            scores,
            translation_threshold_m=self.spec.translation_threshold_m,
            rotation_threshold_rad=np.radians(self.spec.rotation_threshold_deg),
            min_inliers=min(self.spec.min_inliers, len(views)),
            symmetries=symmetries,
        )
        owners = [v.index for v in views for _ in v.candidates]
        result.details["frames"] = sorted({owners[i] for i in result.inliers})
        result.details["ransac_inliers"] = len(result.inliers)
        return result
