"""PCA pose estimation with the sign fix of the paper (its Fig. 2, Algorithm 1 and Table 1),
refined by ICP.

The principal axes of a cloud are defined up to sign. Algorithm 1 (GETSIGNPCA) points each axis
toward the point with the largest absolute projection, and reports "undetermined" (-1) when the
two extreme projections are equal; Table 1 then assembles the rotation from the determined axes,
replacing an undetermined one by the cross product of the other two where it can. The same is
done on the model cloud, and the coarse pose maps the model's PCA frame onto the scene's.

Beyond the paper: an axis undetermined in either cloud has no sign the two clouds agree on (a
symmetric model seen from one side is determined in the scene but not in the model), and a
partial view can determine a sign wrongly (its extreme points are not the model's). So the
estimator also tries the three half turns of the PCA frame (``flips="all"``; "undetermined" tries
only those of undetermined axes, "none" the Table 1 pose alone), refines every candidate by
coarse-to-fine ICP, and ranks them by ICP fitness. The Table 1 pose is always the first candidate.
When two eigenvalues are nearly equal (lambda_(i+1) / lambda_i >= ``axis_ratio_threshold`` in the
model or in the scene: a box with nearly equal sides, a can's cross-section), their axes' order
is chance, and every proper exchange of the tied axes (up to the 24 of the octahedral group) is
a candidate too.
A partial view's principal axes are those of the part it saw, not the model's: the valve seen from
above has its axes 40-50 degrees from the whole model's, beyond ICP's reach. With the cloud's
depth images at hand, each candidate is also re-fitted ``visible_iterations`` times to the part of
the model those cameras would see at its pose (``FreeSpace.visible``), and the re-fitted poses
of Table 1's and its flips are candidates too (before the exchanges of tied axes).
Parameters: the scenario's ``estimators.pca`` (scanbot.config.PCASpec).
"""

from __future__ import annotations

import numpy as np

from scanbot.config import PCASpec
from scanbot.estimators.base import Estimate, Estimator, register
from scanbot.estimators.hypotheses import distinct_poses
from scanbot.estimators.refine import free_space_violation, icp_constraints, select_on_cloud
from scanbot.geometry.se3 import inv_T, make_T
from scanbot.geometry.symmetry import axis_exchanges, eigenvalue_ratios, principal_axes, tied_axes
from scanbot.perception.views import ObjectCloud

UNDETERMINED = -1
OCTAHEDRAL = axis_exchanges([True, True])  # the 24 proper signed permutations of three axes
SEEN_PART_SAMPLES = 3000  # model points the seen part is judged on


def get_sign_pca(r: np.ndarray, points_centred: np.ndarray, tolerance: float) -> np.ndarray | int:
    """Algorithm 1. ``r`` (3,) a principal axis, ``points_centred`` (N, 3) mean-normalised.

    Returns the axis pointing toward the largest absolute projection, or UNDETERMINED when
    projMax and -projMin agree within ``tolerance`` (relative to their spread); the paper tests
    exact equality, which noisy clouds never meet.
    """
    h = points_centred @ r
    proj_max, proj_min = float(h.max()), float(h.min())
    if abs(proj_max + proj_min) <= tolerance * (proj_max - proj_min):
        return UNDETERMINED
    if proj_max < -proj_min:
        return -r
    return r


def table1_rotation(rx, ry, rz, sx, sy, sz) -> np.ndarray:
    """Table 1: the rotation (columns) from the axes r* and the GETSIGNPCA results s*
    (an array = determined, UNDETERMINED = -1). Every row ends in a cross product, so the
    result is a proper rotation whatever signs the eigen-solver returned."""
    ux, uy, uz = (isinstance(s, int) and s == UNDETERMINED for s in (sx, sy, sz))
    x = rx if ux else sx
    y = ry if uy else sy
    z = rz if uz else sz
    if not ux and not uy:
        cols = (x, y, np.cross(x, y))  # rows 1 and 4 (z undetermined or not)
    elif ux and not uy and not uz:
        cols = (np.cross(y, z), y, z)  # row 2
    elif not ux and uy and not uz:
        cols = (x, np.cross(z, x), z)  # row 3
    elif not ux and uy and uz:
        cols = (x, y, np.cross(x, y))  # row 5
    elif ux and not uy and uz:
        cols = (x, y, np.cross(x, y))  # row 6
    elif ux and uy and not uz:
        cols = (np.cross(y, z), y, z)  # row 7
    else:
        cols = (x, y, np.cross(x, y))  # row 8: all undetermined
    return np.column_stack(cols)


def pca_frame(points: np.ndarray, tolerance: float) -> tuple[np.ndarray, tuple, np.ndarray]:
    """T (4, 4) of the cloud's PCA frame (origin at the mean, axes by Algorithm 1 / Table 1),
    the three GETSIGNPCA outcomes, and the eigenvalues, largest first (m^2)."""
    mean = points.mean(axis=0)
    centred = points - mean
    eigval, eigvec = np.linalg.eigh(np.cov(centred.T))
    order = np.argsort(eigval)[::-1]
    rx, ry, rz = (eigvec[:, i] for i in order)
    signs = tuple(get_sign_pca(r, centred, tolerance) for r in (rx, ry, rz))
    return make_T(table1_rotation(rx, ry, rz, *signs), mean), signs, eigval[order]


def fit_to_seen_part(
    T_base_obj: np.ndarray,
    cloud: ObjectCloud,
    model_points: np.ndarray,
    model_normals: np.ndarray,
    spacing_m: float,
    iterations: int,
) -> np.ndarray:
    """T_base_obj re-fitted ``iterations`` times so that the PCA frame of the model part the
    cloud's cameras see at the pose (centroid and axes) lands on the cloud's: each time the
    signed axis permutation nearest to the current rotation is kept, so the pose moves by the
    part's shape, not by the axes' order or signs. ``spacing_m``: the model samples' spacing."""
    T_base_scene, _ = principal_axes(cloud.points_base)
    R_scene = T_base_scene[:3, :3]
    T = T_base_obj
    for _ in range(iterations):
        seen = cloud.free_space.visible(T, model_points, model_normals, 2 * spacing_m)
        if seen.sum() < PCAEstimator.min_points:
            break
        T_obj_part, _ = principal_axes(model_points[seen])
        R_part = T_obj_part[:3, :3]
        G = min(OCTAHEDRAL, key=lambda G: float(np.linalg.norm(R_scene @ G @ R_part.T - T[:3, :3])))
        R = R_scene @ G @ R_part.T
        T = make_T(R, T_base_scene[:3, 3] - R @ T_obj_part[:3, 3])
    return T


@register
class PCAEstimator(Estimator):
    name = "pca"
    spec_class = PCASpec
    min_points = 30

    def _estimate_cloud(self, cloud: ObjectCloud) -> Estimate:
        spec, model = self.spec, self.model
        T_base_scene, scene_signs, scene_eig = pca_frame(cloud.points_base, spec.sign_tolerance)
        T_obj_model, model_signs, model_eig = pca_frame(model.points, spec.sign_tolerance)
        undetermined = [
            isinstance(a, int) or isinstance(b, int) for a, b in zip(scene_signs, model_signs, strict=True)
        ]
        coarse = [T_base_scene @ inv_T(T_obj_model)]
        axes = {"all": [0, 1, 2], "undetermined": [i for i, u in enumerate(undetermined) if u], "none": []}
        for axis in axes[spec.flips]:
            flip = np.diag([-1.0, -1.0, -1.0, 1.0])
            flip[axis, axis] = 1.0  # a half turn about ``axis`` flips the other two
            coarse.append(T_base_scene @ flip @ inv_T(T_obj_model))
        if spec.visible_iterations and cloud.free_space is not None:
            # Table 1's pose and its flips re-fitted to the part of the model the cameras see (an
            # exchange of tied axes starts from axes the re-fit can swap anyway)
            pick = np.linspace(0, len(model.points) - 1, min(SEEN_PART_SAMPLES, len(model.points))).astype(
                int
            )
            P, N = model.points[pick], model.normals[pick]
            spacing_m = np.sqrt(model.area_m2 / len(pick))
            refits = [fit_to_seen_part(T, cloud, P, N, spacing_m, spec.visible_iterations) for T in coarse]
            # re-fits often land on the same pose: one ICP each for the distinct ones
            poses = coarse + refits
            coarse += [poses[i] for i in distinct_poses(poses, model) if i >= len(coarse)]
        # nearly equal eigenvalues (in the model or in the scene) leave the axis order to chance:
        # then every exchange of the tied axes is a hypothesis too, after Table 1's and its flips
        ratios = {"scene": eigenvalue_ratios(scene_eig), "model": eigenvalue_ratios(model_eig)}
        scene_tied, model_tied = (tied_axes(e, spec.axis_ratio_threshold) for e in (scene_eig, model_eig))
        tied = [a or b for a, b in zip(scene_tied, model_tied, strict=True)]
        for P in axis_exchanges(tied):
            if not np.allclose(np.abs(P), np.eye(3)):  # the sign cases are the flips above
                coarse.append(T_base_scene @ make_T(P, np.zeros(3)) @ inv_T(T_obj_model))
        details = {
            "scene_axes_undetermined": [isinstance(s, int) for s in scene_signs],
            "model_axes_undetermined": [isinstance(s, int) for s in model_signs],
            "eigenvalue_ratios": ratios,
            "axes_tied": tied,
            "T_base_obj_coarse": coarse[0].tolist(),
        }
        if not spec.icp.enabled:
            return Estimate([(T, 1.0) for T in coarse], details=details)
        refined, evidence = select_on_cloud(coarse, cloud, model, spec.icp)
        details.update(
            icp_constraints=icp_constraints(cloud.points_base, cloud.normals_base),
            free_space_violation=free_space_violation(cloud, refined[0].T_base_obj, model),
            icp_fitness=refined[0].fitness,
            icp_rmse_mm=refined[0].rmse_m * 1000,
            candidates_tried=len(refined),
            **evidence,
        )
        return Estimate(
            [(r.T_base_obj, r.fitness) for r in refined],
            details=details,
            coarse=[r.T_base_obj_coarse for r in refined],
        )
