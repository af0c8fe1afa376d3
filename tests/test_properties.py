"""Properties of the geometry, the metrics and the fusion math, checked on generated cases
(hypothesis, derandomized: the same cases every run), and the closed forms they must meet."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scanbot.config import RansacSpec
from scanbot.estimators import model_cloud
from scanbot.evaluation.metrics import add, add_s, mssd, pose_errors, symmetric_rt_errors
from scanbot.fusion import ViewEstimates
from scanbot.fusion.means import chordal_mean, karcher_mean
from scanbot.fusion.ransac import RansacFusion
from scanbot.geometry.se3 import (
    inv_T,
    make_T,
    rotation_distance,
    rotation_distances,
    so3_exp,
    so3_exp_batch,
    so3_log,
    so3_log_batch,
)
from scanbot.models import get_model

settings.register_profile("scanbot", derandomize=True, deadline=None, max_examples=40, print_blob=True)
settings.load_profile("scanbot")

finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
vec3 = st.tuples(finite, finite, finite).map(np.array)
# rotation vectors of angle up to just below pi (at pi the log's axis sign is ambiguous)
rotvec = st.tuples(vec3, st.floats(0.0, np.pi - 1e-3)).map(
    lambda a: a[0] / max(np.linalg.norm(a[0]), 1e-9) * a[1] if np.linalg.norm(a[0]) > 1e-6 else np.zeros(3)
)
rotation = rotvec.map(so3_exp)
pose = st.tuples(rotvec, vec3).map(lambda a: make_T(so3_exp(a[0]), 0.3 * a[1]))
unit = vec3.filter(lambda v: np.linalg.norm(v) > 0.1).map(lambda v: v / np.linalg.norm(v))


# -- se3 -------------------------------------------------------------------------------------


@given(rotvec)
def test_so3_log_inverts_exp(w):
    assert np.allclose(so3_log(so3_exp(w)), w, atol=1e-9)


@given(st.lists(rotvec, min_size=1, max_size=6))
def test_batched_exp_and_log_equal_the_single_ones_bit_for_bit(ws):
    W = np.array(ws)
    R = so3_exp_batch(W)
    assert np.array_equal(R, np.array([so3_exp(w) for w in ws]))
    assert np.array_equal(so3_log_batch(R), np.array([so3_log(r) for r in R]))


@given(pose)
def test_inverse_pose_composes_to_identity(T):
    assert np.allclose(T @ inv_T(T), np.eye(4), atol=1e-12)
    assert np.allclose(inv_T(inv_T(T)), T, atol=1e-12)


@given(unit, st.floats(-3.0, 3.0), st.floats(-3.0, 3.0))
def test_eq3_between_turns_about_one_axis_is_the_angle_between_them(axis, a, b):
    # closed form: R(axis, a)^T R(axis, b) = R(axis, b - a), whose angle is |b - a| wrapped to [0, pi]
    expected = abs((b - a + np.pi) % (2 * np.pi) - np.pi)
    assert rotation_distance(so3_exp(axis * a), so3_exp(axis * b)) == pytest.approx(expected, abs=1e-8)


@given(rotation, st.lists(rotation, min_size=1, max_size=5))
def test_batched_distances_equal_the_single_ones(R1, R2s):
    d = rotation_distances(R1, np.array(R2s))
    assert np.array_equal(d, np.array([rotation_distance(R1, R2) for R2 in R2s]))


# -- metrics ---------------------------------------------------------------------------------

TEE = get_model("pvc_tee")
TEE_POINTS = model_cloud(TEE).vertices[::10]
TEE_SYMMETRIES = TEE.symmetries()


@given(pose, pose, pose)
def test_errors_do_not_change_when_both_poses_move_together(T_est, T_gt, G):
    # a change of the world frame moves estimate and truth alike: no error may change
    for S in ([np.eye(4)], TEE_SYMMETRIES):
        r0, t0 = symmetric_rt_errors(T_est, T_gt, S)
        r1, t1 = symmetric_rt_errors(G @ T_est, G @ T_gt, S)
        assert r1 == pytest.approx(r0, abs=1e-9) and t1 == pytest.approx(t0, abs=1e-9)
    for metric in (add, add_s):
        a0, a1 = metric(T_est, T_gt, TEE_POINTS), metric(G @ T_est, G @ T_gt, TEE_POINTS)
        assert a1 == pytest.approx(a0, abs=1e-9)
    m0 = mssd(T_est, T_gt, TEE_POINTS, TEE_SYMMETRIES)
    assert mssd(G @ T_est, G @ T_gt, TEE_POINTS, TEE_SYMMETRIES) == pytest.approx(m0, abs=1e-9)


@given(pose, st.integers(0, len(TEE_SYMMETRIES) - 1))
def test_a_listed_symmetry_costs_nothing(T_gt, k):
    S = TEE_SYMMETRIES[k]
    e = pose_errors(
        T_gt @ S, T_gt, points_obj=TEE_POINTS, symmetries=TEE_SYMMETRIES, diameter_m=TEE.diameter_m
    )
    assert e.rot_err_deg < 1e-6 and e.trans_err_mm < 1e-6 and e.mssd_mm < 1e-6 and e.success


@given(pose, rotvec.filter(lambda w: np.linalg.norm(w) > 0.2))
def test_a_turn_that_is_no_symmetry_is_an_error(T_gt, w):
    # a generic turn of the tee is not one of its two symmetries: it costs its angle or less
    T_est = T_gt @ make_T(so3_exp(w), np.zeros(3))
    sym_angles = [rotation_distance(T_est[:3, :3], (T_gt @ S)[:3, :3]) for S in TEE_SYMMETRIES]
    r, _ = symmetric_rt_errors(T_est, T_gt, TEE_SYMMETRIES)
    assert r == pytest.approx(min(sym_angles), abs=1e-9) and r <= np.linalg.norm(w) + 1e-9


# -- means -----------------------------------------------------------------------------------

cluster = st.tuples(rotation, st.lists(st.tuples(vec3, st.floats(0.1, 1.0)), min_size=2, max_size=6))


def _rotations(c):
    centre, offsets = c
    return np.array([centre @ so3_exp(0.4 * v) for v, _ in offsets]), np.array([w for _, w in offsets])


@given(cluster, rotation)
def test_means_are_equivariant_under_a_common_rotation(c, G):
    R, w = _rotations(c)
    for mean in (karcher_mean, chordal_mean):
        m = mean(R, w)
        assert rotation_distance(mean(G @ R, w), G @ m) < 1e-8  # left
        assert rotation_distance(mean(R @ G, w), m @ G) < 1e-8  # right (both are bi-invariant)


@given(rotation, rotation)
def test_karcher_mean_of_two_is_the_geodesic_midpoint(R1, R2):
    # closed form: R1 exp(log(R1^T R2) / 2)
    if rotation_distance(R1, R2) > np.pi - 1e-2:
        return  # the midpoint of antipodal rotations is not unique
    midpoint = R1 @ so3_exp(so3_log(R1.T @ R2) / 2)
    assert rotation_distance(karcher_mean(np.array([R1, R2])), midpoint) < 1e-9


@given(unit, st.lists(st.tuples(st.floats(-1.2, 1.2), st.floats(0.1, 1.0)), min_size=1, max_size=6), rotation)
def test_karcher_mean_of_turns_about_one_axis_is_the_weighted_mean_angle(axis, turns, base):
    # closed form: on a one-parameter subgroup the Riemannian mean is the weighted mean angle
    angles, w = np.array([a for a, _ in turns]), np.array([s for _, s in turns])
    R = np.array([base @ so3_exp(axis * a) for a in angles])
    expected = base @ so3_exp(axis * (w @ angles / w.sum()))
    assert rotation_distance(karcher_mean(R, w), expected) < 1e-9


# -- RANSAC's thresholds, in the scenario's units --------------------------------------------


@given(
    st.floats(2.0, 60.0),  # rotation threshold, degrees (the scenario's unit)
    st.floats(0.002, 0.05),  # translation threshold, metres
    unit,
    unit,
    pose,
)
def test_ransac_counts_an_inlier_just_within_and_an_outlier_just_beyond_each_threshold(
    rot_deg, trans_m, axis, direction, truth
):
    spec = RansacSpec(translation_threshold_m=trans_m, rotation_threshold_deg=rot_deg, min_inliers=3)
    turn = lambda deg: truth @ make_T(so3_exp(axis * np.radians(deg)), np.zeros(3))  # noqa: E731
    shift = lambda m: make_T(truth[:3, :3], truth[:3, 3] + direction * m)  # noqa: E731
    views = [ViewEstimates(i, 0.1 * i, np.eye(4), [(truth, 0.9)]) for i in range(4)]
    views += [
        ViewEstimates(4, 0.4, np.eye(4), [(turn(0.9 * rot_deg), 0.9)]),  # inlier by 10 %
        ViewEstimates(5, 0.5, np.eye(4), [(turn(-1.1 * rot_deg), 0.9)]),  # outlier by 10 %, other side
        ViewEstimates(6, 0.6, np.eye(4), [(shift(0.9 * trans_m), 0.9)]),
        ViewEstimates(7, 0.7, np.eye(4), [(shift(-1.1 * trans_m), 0.9)]),
    ]
    result = RansacFusion(spec).fuse(views, symmetries=[np.eye(4)], diameter_m=0.1)
    assert result.details["frames"] == [0, 1, 2, 3, 4, 6]
