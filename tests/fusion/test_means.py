"""SE(3) tools and means against scipy and hand-built cases; RANSAC among outliers."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from scanbot.fusion.means import chordal_mean, karcher_mean, pose_mean, weighted_translation_mean
from scanbot.fusion.ransac import ransac_se3
from scanbot.geometry.se3 import make_T, rotation_distance, so3_exp, so3_log, translation_distance
from tests.helpers import perturb


def so3_log_matrix(R: np.ndarray) -> np.ndarray:
    """Eq. (4) of the paper: log(R) as a skew-symmetric matrix, from the rotation vector."""
    w = so3_log(R)
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def test_so3_log_exp_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(50):
        w = rng.normal(0, 1.0, 3)
        w *= min(1.0, 3.0 / np.linalg.norm(w))  # angle below pi
        assert np.allclose(so3_log(so3_exp(w)), w, atol=1e-9)


def test_distances_against_scipy():
    rng = np.random.default_rng(1)
    for _ in range(30):
        a, b = Rotation.random(2, random_state=rng)
        expected = (a.inv() * b).magnitude()
        assert rotation_distance(a.as_matrix(), b.as_matrix()) == pytest.approx(expected, abs=1e-9)
        # eq. (3) with the matrix log of eq. (4)
        frob = np.linalg.norm(so3_log_matrix(a.as_matrix().T @ b.as_matrix())) / np.sqrt(2)
        assert frob == pytest.approx(expected, abs=1e-9)
    assert translation_distance([0, 0, 0], [3, 4, 0]) == pytest.approx(5.0)


def test_karcher_mean_of_symmetric_rotations_is_their_centre():
    centre = Rotation.from_euler("xyz", [0.3, -0.7, 1.2]).as_matrix()
    offsets = [
        np.array(v) * 0.4 for v in ([1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1])
    ]
    rotations = [centre @ so3_exp(o) for o in offsets]
    assert rotation_distance(karcher_mean(rotations), centre) < 1e-10


def test_karcher_and_chordal_agree_on_tight_clusters_and_match_scipy():
    rng = np.random.default_rng(2)
    centre = Rotation.from_euler("xyz", [1.0, 0.2, -2.0]).as_matrix()
    rotations = np.array([centre @ so3_exp(rng.normal(0, np.radians(2), 3)) for _ in range(40)])
    weights = rng.uniform(0.5, 1.5, 40)
    k, c = karcher_mean(rotations, weights), chordal_mean(rotations, weights)
    assert rotation_distance(k, c) < np.radians(0.01)
    scipy_mean = Rotation.from_matrix(rotations).mean(weights=weights).as_matrix()  # chordal L2 mean
    assert rotation_distance(c, scipy_mean) < 1e-9


def test_karcher_mean_is_a_critical_point():
    rng = np.random.default_rng(3)
    rotations = [so3_exp(rng.normal(0, 0.6, 3)) for _ in range(10)]
    Ra = karcher_mean(rotations)
    assert np.linalg.norm(sum(so3_log(Ra.T @ R) for R in rotations)) < 1e-9  # eq. (8) vanishes


def test_weighted_translation_mean():
    t = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    assert np.allclose(weighted_translation_mean(t, np.array([1.0, 3.0])), [0.75, 0, 0])
    with pytest.raises(ValueError, match="non-negative"):
        weighted_translation_mean(t, np.array([0.0, 0.0]))


def test_ransac_finds_the_right_cluster_among_60_percent_outliers():
    rng = np.random.default_rng(4)
    truth = make_T(Rotation.from_euler("xyz", [0.1, 0.5, -1.0]).as_matrix(), np.array([0.5, 0.0, 0.05]))
    good = [perturb(truth, rng, mm=1.0, deg=0.5) for _ in range(20)]
    bad = [make_T(Rotation.random(random_state=rng).as_matrix(), rng.uniform(0.3, 0.7, 3)) for _ in range(30)]
    poses = good + bad
    order = rng.permutation(len(poses))
    result = ransac_se3(
        [poses[i] for i in order], translation_threshold_m=0.01, rotation_threshold_rad=np.radians(5)
    )
    inliers = {int(order[i]) for i in result.inliers}
    assert inliers == set(range(20))
    assert translation_distance(result.T_base_obj[:3, 3], truth[:3, 3]) < 1e-3
    assert rotation_distance(result.T_base_obj[:3, :3], truth[:3, :3]) < np.radians(0.5)


def test_ransac_symmetric_estimates_count_as_one_cluster():
    half_turn = make_T(Rotation.from_euler("z", np.pi).as_matrix(), np.zeros(3))
    truth = make_T(np.eye(3), np.array([0.5, 0.0, 0.0]))
    poses = [truth, truth @ half_turn, truth, truth @ half_turn]
    plain = ransac_se3(poses, translation_threshold_m=0.01, rotation_threshold_rad=0.1, min_inliers=3)
    assert plain.T_base_obj is None and "no consensus" in plain.no_estimate_reason
    sym = ransac_se3(
        poses,
        translation_threshold_m=0.01,
        rotation_threshold_rad=0.1,
        min_inliers=3,
        symmetries=[np.eye(4), half_turn],
    )
    assert len(sym.inliers) == 4


def test_ransac_rejects_bad_input():
    assert ransac_se3([], translation_threshold_m=0.01, rotation_threshold_rad=0.1).no_estimate_reason
    with pytest.raises(ValueError, match="not a finite"):
        ransac_se3([np.full((4, 4), np.nan)], translation_threshold_m=0.01, rotation_threshold_rad=0.1)
    skew = np.eye(4)
    skew[0, 1] = 0.3
    with pytest.raises(ValueError, match="orthonormal"):
        ransac_se3([skew], translation_threshold_m=0.01, rotation_threshold_rad=0.1)


def test_pose_mean_methods_agree():
    poses = [make_T(so3_exp(np.array([0.01 * i, 0, 0])), np.array([i, 0, 0.0])) for i in range(3)]
    assert np.allclose(pose_mean(poses, method="karcher"), pose_mean(poses, method="chordal"), atol=1e-5)


def test_chordal_mean_stays_a_rotation_when_the_weighted_sum_is_a_reflection():
    # half-turns about x, y and z weighted 1, 1, 1.5: the sum diag(-1.5, -1.5, -0.5) has a
    # negative determinant; the rotation nearest it (max trace of R^T M) is the half-turn about z
    half = [np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])]
    mean = chordal_mean(half, np.array([1.0, 1.0, 1.5]))
    np.testing.assert_allclose(mean, np.diag([-1.0, -1.0, 1.0]), atol=1e-12)


def test_weights_are_checked_with_a_clear_message():
    R = [np.eye(3), so3_exp(np.array([0.0, 0.0, 0.3]))]
    for bad in ([1.0], [1.0, 1.0, 1.0], [1.0, -0.5], [0.0, 0.0]):
        with pytest.raises(
            ValueError, match="^weights must be non-negative, one per pose, and not all zero$"
        ):
            chordal_mean(R, np.array(bad))
    # a zero weight is allowed: that rotation just does not count
    np.testing.assert_allclose(karcher_mean(R, np.array([1.0, 0.0])), np.eye(3), atol=1e-9)
