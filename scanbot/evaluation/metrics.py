"""Pose errors against ground truth (symmetry-aware), the BOP metrics ADD / ADD-S / MSSD, and the
paper's own metric, the deviation from the median of repeated estimates (eq. 1 and eq. 3).

BOP definitions (Hodaň et al., "BOP Challenge 2020", §2.2): ADD is the mean distance of the model
points under the two poses; ADD-S the mean distance to the closest point under the other pose;
MSSD the maximum vertex distance, minimised over the model's symmetries. Success here is
MSSD < 0.1 x diameter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from scanbot.geometry.se3 import make_T, rotation_distance, so3_exp, transform_points, translation_distance
from scanbot.models import ModelInfo

CONTINUOUS_STEPS = 360  # samples of a continuous symmetry (1 degree)


def symmetry_transforms(info: ModelInfo) -> list[np.ndarray]:
    """Identity plus every discrete symmetry, and continuous ones sampled at 1 degree, each
    combined with the discrete ones (T_obj_obj', metres)."""
    discrete = [np.eye(4), *[np.asarray(S) for S in info.symmetries_discrete]]
    if not info.symmetries_continuous:
        return discrete
    out = []
    for axis, offset in info.symmetries_continuous:
        for angle in np.linspace(0.0, 2 * np.pi, CONTINUOUS_STEPS, endpoint=False):
            R = so3_exp(axis * angle)
            C = make_T(R, offset - R @ offset)  # rotation about the axis through ``offset``
            out.extend(C @ S for S in discrete)
    return out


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


def pose_errors(T_est: np.ndarray, T_gt: np.ndarray, info: ModelInfo, model_points: np.ndarray) -> PoseErrors:
    """All errors of an estimate T_base_obj against the truth; model_points (N, 3) in the model
    frame (metres), e.g. the mesh vertices."""
    symmetries = symmetry_transforms(info)
    p_est = transform_points(T_est, model_points)
    best_rot, best_trans, mssd = np.inf, np.inf, np.inf
    for S in symmetries:
        T_sym = T_gt @ S
        rot = np.degrees(rotation_distance(T_est[:3, :3], T_sym[:3, :3]))
        trans = translation_distance(T_est[:3, 3], T_sym[:3, 3]) * 1000
        if (rot, trans) < (best_rot, best_trans):
            best_rot, best_trans = rot, trans
        mssd = min(
            mssd, float(np.linalg.norm(p_est - transform_points(T_sym, model_points), axis=1).max()) * 1000
        )
    p_gt = transform_points(T_gt, model_points)
    add = float(np.linalg.norm(p_est - p_gt, axis=1).mean()) * 1000
    add_s = float(cKDTree(p_gt).query(p_est)[0].mean()) * 1000
    return PoseErrors(
        rot_err_deg=float(best_rot),
        trans_err_mm=float(best_trans),
        add_mm=add,
        add_s_mm=add_s,
        mssd_mm=mssd,
        success=bool(mssd < 0.1 * info.diameter_m * 1000),
    )


def _symmetric_rotation_distance(Ra: np.ndarray, Rb: np.ndarray, symmetries: list[np.ndarray]) -> float:
    return min(rotation_distance(Ra, Rb @ S[:3, :3]) for S in symmetries)


def align_to_symmetric(T_ref: np.ndarray, T: np.ndarray, symmetries: list[np.ndarray]) -> np.ndarray:
    """T @ S for the symmetry S that brings T's rotation nearest T_ref's."""
    return min((T @ S for S in symmetries), key=lambda C: rotation_distance(T_ref[:3, :3], C[:3, :3]))


def median_pose(poses: list[np.ndarray], symmetries: list[np.ndarray] | None = None) -> np.ndarray:
    """The results' median: as rotation, the medoid (the result minimising the summed eq. (3)
    distance to all others, modulo the symmetries), which stays on SO(3); component-wise median
    translation of the results turned to their equivalent nearest the medoid."""
    if not poses:
        raise ValueError("median_pose needs at least one pose")
    sym = symmetries or [np.eye(4)]
    R = [T[:3, :3] for T in poses]
    dist = np.array([[_symmetric_rotation_distance(a, b, sym) for b in R] for a in R])
    medoid = poses[int(np.argmin(dist.sum(axis=1)))]
    aligned = [align_to_symmetric(medoid, T, sym) for T in poses]
    return make_T(medoid[:3, :3], np.median(np.array([T[:3, 3] for T in aligned]), axis=0))


def deviation_from_median(poses: list[np.ndarray], symmetries: list[np.ndarray] | None = None) -> dict:
    """The paper's metric (its Table 2): each result's deviation from the results' median,
    position by eq. (1) in metres, rotation by eq. (3) (radians; the paper's 'arbitrary unit').
    With the model's symmetries, equivalent poses of a symmetric object count as the same."""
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
