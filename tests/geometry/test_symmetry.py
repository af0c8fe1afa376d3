"""The octahedral hypotheses of tied principal axes, and the near-symmetries of a box."""

import numpy as np
import pytest

from scanbot.geometry.symmetry import axis_exchanges, near_symmetries


@pytest.mark.parametrize(
    ("tied", "count"), [([False, False], 4), ([True, False], 8), ([False, True], 8), ([True, True], 24)]
)
def test_axis_exchanges_are_the_proper_signed_permutations_of_tied_axes(tied, count):
    Ps = axis_exchanges(tied)
    assert len(Ps) == count and np.array_equal(Ps[0], np.eye(3))
    assert len({P.tobytes() for P in Ps}) == count  # all distinct
    groups = [0, 0 if tied[0] else 1, (0 if tied[0] else 1) if tied[1] else 2]
    for P in Ps:
        assert np.allclose(P @ P.T, np.eye(3)) and np.linalg.det(P) == pytest.approx(1.0)
        moved_to = np.abs(P).argmax(axis=0)  # axis i goes to axis moved_to[i]
        assert all(groups[moved_to[i]] == groups[i] for i in range(3))  # only within a tie


def box_surface(size_m, n=6000, seed=0):
    rng = np.random.default_rng(seed)
    half = np.asarray(size_m) / 2
    u = rng.uniform(-1, 1, (n, 3)) * half
    face = rng.integers(0, 3, n)
    u[np.arange(n), face] = np.sign(u[np.arange(n), face]) * half[face]
    return u


def test_a_box_with_nearly_equal_sides_has_the_23_turns_of_the_cube_as_near_symmetries():
    points = box_surface([0.070, 0.066, 0.062]) + [0.1, 0.2, 0.3]  # eigenvalue ratios 0.9
    centre = points.mean(axis=0)
    turns = near_symmetries(points, threshold=0.75)
    assert len(turns) == 23
    for T in turns:  # each a turn about the centroid by 90, 120 or 180 degrees
        assert np.allclose(T[:3, :3] @ centre + T[:3, 3], centre, atol=1e-12)
        angle = np.degrees(np.arccos(np.clip((np.trace(T[:3, :3]) - 1) / 2, -1, 1)))
        assert min(abs(angle - a) for a in (90, 120, 180)) < 1.0
    # a long box has none: its eigenvalues are far apart; a square rod has the 7 of its section
    assert near_symmetries(box_surface([0.21, 0.1, 0.062]), threshold=0.75) == []
    assert len(near_symmetries(box_surface([0.16, 0.04, 0.04]), threshold=0.75)) == 7


def test_principal_axes_of_a_known_ellipsoid_are_a_proper_rotation_largest_first():
    from scanbot.geometry.se3 import rpy_to_R
    from scanbot.geometry.symmetry import principal_axes

    centre = np.array([0.4, -0.1, 0.2])
    for seed in range(8):  # the eigen-solver's signs vary with the cloud: a proper rotation every time
        rng = np.random.default_rng(seed)
        R0 = rpy_to_R(rng.uniform(-np.pi, np.pi, 3))
        local = rng.normal(size=(5000, 3))
        local -= local.mean(axis=0)
        # whitened, then stretched: standard deviations exactly 3, 2 and 1 cm along x, y, z
        local = local @ np.linalg.inv(np.linalg.cholesky(np.cov(local.T))).T * [0.03, 0.02, 0.01]
        T, eigval = principal_axes(local @ R0.T + centre)
        assert np.allclose(T[:3, 3], centre, atol=1e-12)
        np.testing.assert_allclose(eigval, [0.03**2, 0.02**2, 0.01**2], rtol=1e-9)
        R = T[:3, :3]
        assert np.isclose(np.linalg.det(R), 1.0, atol=1e-12)
        # each axis is the generating one up to its sign (a proper rotation fixes the third's)
        np.testing.assert_allclose(np.abs(np.sum(R * R0, axis=0)), 1.0, atol=1e-9)


def test_axes_count_as_tied_from_the_threshold_on_inclusive():
    from scanbot.geometry.symmetry import tied_axes

    # ratios lambda2 / lambda1 = 3 / 4 and lambda3 / lambda2 = 1 / 3
    assert tied_axes(np.array([4.0, 3.0, 1.0]), 0.75) == [True, False]
    assert tied_axes(np.array([4.0, 3.0, 1.0]), 0.76) == [False, False]


def test_median_pose_is_the_medoid_modulo_the_symmetries_with_the_median_translation():
    from scanbot.geometry.se3 import make_T, rpy_to_R
    from scanbot.geometry.symmetry import median_pose

    def about_z(deg, t=(0.0, 0.0, 0.0)):
        return make_T(rpy_to_R(np.radians([0.0, 0.0, deg])), np.asarray(t, float))

    # summed angles to the others: 40 -> 158, 0 -> 44, 1 -> 43, 2 -> 44, -1 -> 47: 1 deg wins
    poses = [about_z(40, (0.5, 0, 0)), about_z(0, (0.1, 0, 0)), about_z(1, (0.2, 0, 0)),
             about_z(2, (0.4, 0, 0)), about_z(-1, (0.3, 0, 0))]  # fmt: skip
    med = median_pose(poses)
    np.testing.assert_allclose(med[:3, :3], poses[2][:3, :3], atol=1e-12)
    np.testing.assert_allclose(med[:3, 3], [0.3, 0.0, 0.0], atol=1e-12)  # component-wise median
    # under a half turn about z, 181 deg counts as 1 deg: the medoid is that given pose itself,
    # and its translation (the half turn is about the origin) stays the median
    half = about_z(180)
    turned = [*poses[:2], poses[2] @ half, *poses[3:]]
    med_sym = median_pose(turned, [np.eye(4), half])
    np.testing.assert_allclose(med_sym[:3, :3], turned[2][:3, :3], atol=1e-12)
    np.testing.assert_allclose(med_sym[:3, 3], [0.3, 0.0, 0.0], atol=1e-12)
    # without the symmetry the turned pose is 180 deg from the rest and cannot be the medoid
    assert not np.allclose(median_pose(turned)[:3, :3], turned[2][:3, :3])


def test_a_continuous_symmetry_about_an_offset_axis_keeps_the_axis_in_place():
    from scanbot.geometry.symmetry import symmetry_transforms

    axis, offset = np.array([0.0, 1.0, 0.0]), np.array([0.03, 0.0, -0.02])
    transforms = symmetry_transforms([], [(axis, offset)])
    assert len(transforms) > 8
    on_axis = np.array([offset + s * axis for s in (-0.05, 0.0, 0.07)])
    for T in transforms:
        np.testing.assert_allclose(on_axis @ T[:3, :3].T + T[:3, 3], on_axis, atol=1e-12)


def test_align_all_to_symmetric_picks_the_copy_for_a_single_non_trivial_symmetry_too():
    from scanbot.geometry.se3 import make_T, rpy_to_R
    from scanbot.geometry.symmetry import align_all_to_symmetric

    half = make_T(rpy_to_R(np.radians([0.0, 0.0, 180.0])), np.array([0.01, 0.0, 0.0]))
    S = np.stack([np.eye(4), half])  # the identity and one half turn: two entries
    T = make_T(rpy_to_R(np.radians([5.0, 0.0, 178.0])), np.array([0.2, 0.1, 0.0]))
    R, t = align_all_to_symmetric(T[None, :3, :3], T[None, :3, 3], np.eye(3), S)
    expected = T @ half  # the copy near the identity
    np.testing.assert_allclose(R[0], expected[:3, :3], atol=1e-12)
    np.testing.assert_allclose(t[0], expected[:3, 3], atol=1e-12)
