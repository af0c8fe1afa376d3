"""Pose errors against ground truth, exactly as the BOP toolkit defines them
(bop_toolkit_lib/pose_error.py): one pure function per metric, the model's symmetries passed in.

- ADD (Hinterstoisser et al., ACCV 2012): mean distance of corresponding model points.
- ADD-S / ADI (ibid.): for each model point under the *true* pose, the distance to the nearest
  model point under the estimated pose, averaged.
- MSSD (BOP 2019): maximum vertex distance, minimised over the symmetries.
- MSPD (BOP 2019): maximum distance of the projected vertices (px), minimised over the symmetries.
- rotation / translation error: those of the symmetric equivalent of the truth nearest the
  estimate (rotation first, then translation), BOP's re / te applied to it.

Success here is MSSD < 0.1 x diameter; BOP's average recalls (AR_MSSD, AR_MSPD) average the
success over its thresholds (``recall_thresholds``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from scanbot.geometry.se3 import rotation_distance, transform_points, translation_distance

SUCCESS_MSSD_FRACTION = 0.1  # of the diameter
# BOP19 (scripts/eval_bop19_pose.py): correct when the error is below the threshold
MSSD_THRESHOLDS = np.arange(0.05, 0.51, 0.05)  # x diameter
MSPD_THRESHOLDS_PX = np.arange(5, 51, 5)  # x image width / 640


@dataclass
class PoseErrors:
    rot_err_deg: float
    trans_err_mm: float
    add_mm: float
    add_s_mm: float
    mssd_mm: float
    success: bool
    mspd_px: float | None = None

    def to_dict(self) -> dict:
        out = {}
        for k, v in self.__dict__.items():
            if v is None:
                continue
            out[k] = bool(v) if isinstance(v, (bool, np.bool_)) else float(v)
        return out


def add(T_est: np.ndarray, T_gt: np.ndarray, points_obj: np.ndarray) -> float:
    """ADD, metres."""
    return float(
        np.linalg.norm(
            transform_points(T_est, points_obj) - transform_points(T_gt, points_obj), axis=1
        ).mean()
    )


def add_s(T_est: np.ndarray, T_gt: np.ndarray, points_obj: np.ndarray) -> float:
    """ADD-S (BOP's adi), metres: from each point under the true pose to the nearest point under
    the estimated pose."""
    p_est = transform_points(T_est, points_obj)
    return float(cKDTree(p_est).query(transform_points(T_gt, points_obj), k=1)[0].mean())


def mssd(T_est: np.ndarray, T_gt: np.ndarray, points_obj: np.ndarray, symmetries: list[np.ndarray]) -> float:
    """MSSD, metres."""
    p_est = transform_points(T_est, points_obj)
    return min(
        float(np.linalg.norm(p_est - transform_points(T_gt @ S, points_obj), axis=1).max())
        for S in symmetries
    )


def project(K: np.ndarray, points_cam: np.ndarray) -> np.ndarray:
    """Pinhole projection (N, 3) camera-frame points -> (N, 2) pixels (BOP's project_pts)."""
    uvw = points_cam @ K.T
    return uvw[:, :2] / uvw[:, 2:3]


def mspd(
    T_cam_est: np.ndarray,
    T_cam_gt: np.ndarray,
    K: np.ndarray,
    points_obj: np.ndarray,
    symmetries: list[np.ndarray],
) -> float:
    """MSPD, pixels; the poses in the camera frame (T_cam_obj)."""
    uv_est = project(K, transform_points(T_cam_est, points_obj))
    return min(
        float(np.linalg.norm(uv_est - project(K, transform_points(T_cam_gt @ S, points_obj)), axis=1).max())
        for S in symmetries
    )


def symmetric_rt_errors(
    T_est: np.ndarray, T_gt: np.ndarray, symmetries: list[np.ndarray]
) -> tuple[float, float]:
    """(rotation error rad, translation error m) against the nearest symmetric equivalent of the
    truth: nearest by rotation, ties by translation."""
    best = (np.inf, np.inf)
    for S in symmetries:
        T_sym = T_gt @ S
        pair = (
            rotation_distance(T_est[:3, :3], T_sym[:3, :3]),
            translation_distance(T_est[:3, 3], T_sym[:3, 3]),
        )
        best = min(best, pair)
    return best


def pose_errors(
    T_est: np.ndarray,
    T_gt: np.ndarray,
    *,
    points_obj: np.ndarray,
    symmetries: list[np.ndarray],
    diameter_m: float,
    K: np.ndarray | None = None,
    T_cam_base: np.ndarray | None = None,
) -> PoseErrors:
    """All errors of an estimate T_base_obj against the truth. ``points_obj`` (N, 3) model
    points in the model frame (metres: the mesh vertices, as BOP uses); ``symmetries``
    T_obj_obj', identity included. With ``K`` and ``T_cam_base`` (the true pose of a camera), the
    MSPD is computed in that camera."""
    rot_rad, trans_m = symmetric_rt_errors(T_est, T_gt, symmetries)
    mssd_m = mssd(T_est, T_gt, points_obj, symmetries)
    mspd_px = None
    if K is not None and T_cam_base is not None:
        mspd_px = mspd(T_cam_base @ T_est, T_cam_base @ T_gt, K, points_obj, symmetries)
    return PoseErrors(
        rot_err_deg=float(np.degrees(rot_rad)),
        trans_err_mm=float(trans_m * 1000),
        add_mm=add(T_est, T_gt, points_obj) * 1000,
        add_s_mm=add_s(T_est, T_gt, points_obj) * 1000,
        mssd_mm=mssd_m * 1000,
        success=bool(mssd_m * 1000 < SUCCESS_MSSD_FRACTION * diameter_m * 1000),
        mspd_px=mspd_px,
    )


def average_recall(errors: list[float | None], thresholds: np.ndarray) -> float:
    """BOP's average recall: the share of errors below each threshold (None = no estimate, never
    correct), averaged over the thresholds."""
    values = np.array([np.inf if e is None else e for e in errors], dtype=float)
    if values.size == 0:
        return 0.0
    return float(np.mean([(values < th).mean() for th in thresholds]))


def ar_mssd(mssd_mm: list[float | None], diameter_mm: float) -> float:
    """AR_MSSD: thresholds 0.05 ... 0.5 x the diameter."""
    return average_recall(mssd_mm, MSSD_THRESHOLDS * diameter_mm)


def ar_mspd(mspd_px: list[float | None], image_width_px: int) -> float:
    """AR_MSPD: thresholds 5 ... 50 px x image width / 640 (BOP scales the error by 640 / width)."""
    values = [None if e is None else e * 640.0 / image_width_px for e in mspd_px]
    return average_recall(values, MSPD_THRESHOLDS_PX)
