"""The paper's own metric: the deviation of repeated estimates from their median (its Table 2),
position by eq. (1), rotation by eq. (3)."""

from __future__ import annotations

import numpy as np

from scanbot.geometry.se3 import rotation_distance, translation_distance
from scanbot.geometry.symmetry import align_to_symmetric, median_pose

__all__ = ["deviation_from_median", "median_pose"]


def deviation_from_median(poses: list[np.ndarray], symmetries: list[np.ndarray] | None = None) -> dict:
    """Each result's deviation from the results' median, position by eq. (1) in metres, rotation
    by eq. (3) (radians; the paper's 'arbitrary unit'). With the model's symmetries, equivalent
    poses of a symmetric object count as the same."""
    sym = symmetries or [np.eye(4)]
    med = median_pose(poses, sym)
    poses = [align_to_symmetric(med, T, sym) for T in poses]
    d_t = np.array([translation_distance(T[:3, 3], med[:3, 3]) for T in poses])
    d_r = np.array([rotation_distance(T[:3, :3], med[:3, :3]) for T in poses])
    return {
        "position_m": float(d_t.mean()),
        "rotation": float(d_r.mean()),
        "position_deviations_m": d_t.tolist(),
        "rotation_deviations": d_r.tolist(),
    }
