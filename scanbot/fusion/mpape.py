"""mPAPE combination integration (paper 000, §3, eq. 5-9).

Every subset of views, every combination of one estimate per view in it; each estimate is a
Gaussian in 6D with covariance diag(1/s) from its score s (eq. 5); the product over a combination
(eq. 6) is maximised in closed form: setting the gradient to zero (eq. 7-8) gives the
score-weighted mean x* = sum s_i x_i / sum s_i. The final pose maximises |v| sqrt(phi(c)) lambda_v
(eq. 9) over all combinations.

Why grouped: 2^Nv subsets of 140 frames is intractable, so the scan is cut into ``views``
(default 6) consecutive groups of frames and each group keeps its ``top_k`` (default 3) best
estimates: (top_k + 1)^views - 1 = 4095 combinations.

Rotations live on SO(3): the 6D vector of an estimate is (t / sigma_t, log(R_ref^T R) / sigma_R)
in the tangent space at a common reference rotation R_ref (the best-scoring estimate), each
estimate first replaced by its symmetric equivalent nearest R_ref; the units sigma_t, sigma_R
make one standard deviation of a score-1 estimate 5 mm and 5 degrees.

lambda_v: the paper leaves its form open; here it is the mean score of the combination's
estimates, so that among agreeing combinations the more confident one wins.
"""

from __future__ import annotations

import itertools

import numpy as np

from scanbot.config import MPAPESpec
from scanbot.fusion.base import FusionResult, FusionStrategy, ViewEstimates, register
from scanbot.geometry.se3 import make_T, so3_exp, so3_log
from scanbot.geometry.symmetry import align_to_symmetric


def combination_optimum(x: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, float]:
    """Eq. (7)-(8): the maximiser x* of the product of Gaussians N(x_i, diag(1/s_i)) and the
    product's value phi(x*) (unnormalised Gaussians, so phi <= 1). x (n, 6), s (n,)."""
    x_star = (s[:, None] * x).sum(0) / s.sum()
    phi = float(np.exp(-0.5 * (s * ((x - x_star) ** 2).sum(1)).sum()))
    return x_star, phi


@register
class MPAPEFusion(FusionStrategy):
    name = "mpape"
    spec_class = MPAPESpec

    def __init__(self, spec: MPAPESpec) -> None:
        super().__init__(spec)
        self.views = spec.views
        self.top_k = spec.top_k
        self.sigma_t = spec.sigma_translation_m
        self.sigma_r = np.radians(spec.sigma_rotation_deg)

    def _fuse(
        self,
        views: list[ViewEstimates],
        *,
        symmetries: list[np.ndarray],
        diameter_m: float,
        centre_obj: np.ndarray,
        seed: int,
    ) -> FusionResult:
        groups = [g for g in np.array_split(np.arange(len(views)), min(self.views, len(views))) if len(g)]
        grouped: list[list[tuple[np.ndarray, float]]] = []
        for g in groups:
            cands = [c for i in g for c in views[i].candidates]
            grouped.append(sorted(cands, key=lambda c: -c[1])[: self.top_k])
        best = max((c for grp in grouped for c in grp), key=lambda c: c[1])[0]
        R_ref = best[:3, :3]
        coords = []
        for grp in grouped:
            row = []
            for T, s in grp:
                Ts = align_to_symmetric(best, T, symmetries)
                row.append(
                    (
                        np.concatenate(
                            [Ts[:3, 3] / self.sigma_t, so3_log(R_ref.T @ Ts[:3, :3]) / self.sigma_r]
                        ),
                        max(s, 1e-6),
                    )
                )
            coords.append(row)
        best_score, best_x, best_members = -np.inf, None, None
        choices = [range(-1, len(row)) for row in coords]  # -1: the view is not in the subset
        for pick in itertools.product(*choices):
            members = [(g, k) for g, k in enumerate(pick) if k >= 0]
            if not members:
                continue
            x = np.array([coords[g][k][0] for g, k in members])
            s = np.array([coords[g][k][1] for g, k in members])
            x_star, phi = combination_optimum(x, s)
            score = len(members) * np.sqrt(phi) * float(s.mean())  # eq. (9), lambda_v = mean score
            if score > best_score:
                best_score, best_x, best_members = score, x_star, members
        T = make_T(R_ref @ so3_exp(best_x[3:] * self.sigma_r), best_x[:3] * self.sigma_t)
        return FusionResult(
            T,
            float(best_score / len(groups)),
            details={
                "views_used": len(best_members),
                "views": len(groups),
                "combination_score": float(best_score),
            },
        )
