"""Pose errors against ground truth (symmetry-aware) and the BOP metrics ADD / ADD-S / MSSD: one
pure function per metric, the model's symmetries passed in (as the BOP toolkit's pose_error.py).

BOP definitions (Hodaň et al., "BOP Challenge 2020", §2.2): ADD is the mean distance of the model
points under the two poses; ADD-S the mean distance to the closest point under the other pose;
MSSD the maximum vertex distance, minimised over the model's symmetries. Success here is
MSSD < 0.1 x diameter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from scanbot.geometry.se3 import rotation_distance, transform_points, translation_distance

SUCCESS_MSSD_FRACTION = 0.1  # of the diameter


@dataclass
class PoseErrors:
    rot_err_deg: float
    trans_err_mm: float
    add_mm: float
    add_s_mm: float
    mssd_mm: float
    success: bool

    def to_dict(self) -> dict:
        return {
            k: (bool(v) if isinstance(v, (bool, np.bool_)) else float(v)) for k, v in self.__dict__.items()
        }


def add(T_est: np.ndarray, T_gt: np.ndarray, points_obj: np.ndarray) -> float:
    """ADD (Hinterstoisser et al. 2012): mean distance of corresponding model points, metres."""
    return float(
        np.linalg.norm(
            transform_points(T_est, points_obj) - transform_points(T_gt, points_obj), axis=1
        ).mean()
    )


def add_s(T_est: np.ndarray, T_gt: np.ndarray, points_obj: np.ndarray) -> float:
    """ADD-S (ADI): mean distance from each estimated model point to the nearest true one, metres."""
    p_gt = transform_points(T_gt, points_obj)
    return float(cKDTree(p_gt).query(transform_points(T_est, points_obj))[0].mean())


def pose_errors(
    T_est: np.ndarray,
    T_gt: np.ndarray,
    *,
    points_obj: np.ndarray,
    symmetries: list[np.ndarray],
    diameter_m: float,
) -> PoseErrors:
    """All errors of an estimate T_base_obj against the truth. ``points_obj`` (N, 3) model
    points in the model frame (metres, e.g. the mesh vertices); ``symmetries`` T_obj_obj',
    identity included. Rotation and translation errors are those of the nearest symmetric
    equivalent of the truth (rotation first); MSSD is minimised over the symmetries."""
    p_est = transform_points(T_est, points_obj)
    best_rot, best_trans, mssd = np.inf, np.inf, np.inf
    for S in symmetries:
        T_sym = T_gt @ S
        rot = np.degrees(rotation_distance(T_est[:3, :3], T_sym[:3, :3]))
        trans = translation_distance(T_est[:3, 3], T_sym[:3, 3]) * 1000
        if (rot, trans) < (best_rot, best_trans):
            best_rot, best_trans = rot, trans
        mssd = min(
            mssd, float(np.linalg.norm(p_est - transform_points(T_sym, points_obj), axis=1).max()) * 1000
        )
    return PoseErrors(
        rot_err_deg=float(best_rot),
        trans_err_mm=float(best_trans),
        add_mm=add(T_est, T_gt, points_obj) * 1000,
        add_s_mm=add_s(T_est, T_gt, points_obj) * 1000,
        mssd_mm=mssd,
        success=bool(mssd < SUCCESS_MSSD_FRACTION * diameter_m * 1000),
    )
