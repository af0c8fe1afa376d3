"""The particle filter's symmetry reference: the chordal mean stands in for the Karcher mean only
where a bound shows every symmetric-copy choice the same. The bound is checked against the
Karcher mean itself, and the choices against those made with it."""

import numpy as np
from scipy.spatial.transform import Rotation

from scanbot.fusion.means import chordal_mean, karcher_mean
from scanbot.fusion.particle import SymmetryReference
from scanbot.geometry.se3 import make_T, rotation_distance
from scanbot.geometry.symmetry import align_all_to_symmetric, align_to_symmetric

HALF_TURN_Z = make_T(np.diag([-1.0, -1.0, 1.0]), np.zeros(3))
S = np.array([np.eye(4), HALF_TURN_Z])


def _cluster(rng, n, spread_rad, outliers=0, outlier_rad=0.0):
    centre = Rotation.random(rng=rng)
    turns = Rotation.from_rotvec(rng.normal(size=(n, 3)) * spread_rad)
    R = (centre * turns).as_matrix()
    if outliers:
        axes = rng.normal(size=(outliers, 3))
        axes /= np.linalg.norm(axes, axis=1, keepdims=True)
        R[:outliers] = (centre * Rotation.from_rotvec(axes * outlier_rad)).as_matrix()
    return R


def test_the_bound_holds_the_karcher_mean_within_it_from_tight_clusters_to_ones_with_outliers():
    rng = np.random.default_rng(11)
    for trial in range(60):
        spread = [0.002, 0.02, 0.1, 0.3][trial % 4]
        outliers, far = [(0, 0.0), (5, 0.6), (10, 1.2)][trial % 3]
        R = _cluster(rng, 50, spread, outliers, far)
        ref = SymmetryReference(R_set=R)
        gap = rotation_distance(chordal_mean(R), karcher_mean(R))
        coarse = ref.bound_rad  # the particles' largest angle from the stand-in
        assert np.isfinite(coarse) and gap <= coarse, (trial, gap, coarse)
        ref.tighten()
        assert gap <= ref.bound_rad <= coarse, (trial, gap, ref.bound_rad)
        # and it is no empty promise: within 20 times the true gap (+ its 1e-9 floor)
        assert ref.bound_rad <= 20 * gap + 2e-9, (trial, gap, ref.bound_rad)


def test_rotations_spread_past_a_quarter_turn_get_no_bound_and_use_the_karcher_mean():
    rng = np.random.default_rng(12)
    R = _cluster(rng, 50, 0.01, outliers=3, outlier_rad=1.8)  # past pi / 2 from the chordal mean
    ref = SymmetryReference(R_set=R)
    assert ref.bound_rad == np.inf
    T = make_T(R[10], np.zeros(3))
    assert np.array_equal(
        ref.align(T, S), align_to_symmetric(make_T(karcher_mean(R), np.zeros(3)), T, list(S))
    )
    assert ref.bound_rad == 0.0 and np.array_equal(ref.R, karcher_mean(R))


def test_choices_equal_the_karcher_means_clear_ones_without_it_and_close_ones_with_it():
    rng = np.random.default_rng(13)
    R_set = _cluster(rng, 50, 0.05)
    exact = karcher_mean(R_set)
    T_exact = make_T(exact, np.zeros(3))
    # observations a quarter turn about the symmetry axis from the reference, +- up to 3 deg:
    # the two copies lie nearly equally far, and each side of the bisector is exercised
    quarter = lambda a: make_T(  # noqa: E731
        exact @ Rotation.from_rotvec([0, 0, np.pi / 2 + a]).as_matrix(), rng.normal(size=3) * 0.01
    )
    close = [quarter(a) for a in np.linspace(-0.05, 0.05, 9)]
    clear = [
        make_T(exact @ Rotation.from_rotvec(rng.normal(size=3) * 0.2).as_matrix(), np.zeros(3))
        for _ in range(20)
    ]
    for observations, needs_exact in ((clear, False), (close, True)):
        ref = SymmetryReference(R_set=R_set)
        for T in observations:
            assert np.array_equal(ref.align(T, S), align_to_symmetric(T_exact, T, list(S)))
        Ts = np.array(observations)
        got = ref.align_all(Ts[:, :3, :3], Ts[:, :3, 3], S)
        expected = align_all_to_symmetric(Ts[:, :3, :3], Ts[:, :3, 3], exact, S)
        assert np.array_equal(got[0], expected[0]) and np.array_equal(got[1], expected[1])
        assert (ref.bound_rad == 0.0) == needs_exact  # the Karcher mean was computed only for these


def test_with_four_copies_the_runner_up_decides_too():
    # a 4-fold symmetry (a square box's quarter turns): an observation 45 deg about the axis
    # from the reference lies between two copies; ones turned 10 deg lie clearly in one
    rng = np.random.default_rng(14)
    quarters = np.array(
        [make_T(Rotation.from_rotvec([0, 0, k * np.pi / 2]).as_matrix(), np.zeros(3)) for k in range(4)]
    )
    R_set = _cluster(rng, 50, 0.05)
    exact = karcher_mean(R_set)
    turned = lambda a: make_T(exact @ Rotation.from_rotvec([0, 0, a]).as_matrix(), np.zeros(3))  # noqa: E731
    for angles, needs_exact in (
        (np.radians([10, 100, 190, -80]), False),
        (np.radians([45, 44.99, 135.01]), True),
    ):
        ref = SymmetryReference(R_set=R_set)
        Ts = np.array([turned(a) for a in angles])
        got = ref.align_all(Ts[:, :3, :3], Ts[:, :3, 3], quarters)
        expected = align_all_to_symmetric(Ts[:, :3, :3], Ts[:, :3, 3], exact, quarters)
        assert np.array_equal(got[0], expected[0]) and np.array_equal(got[1], expected[1])
        assert (ref.bound_rad == 0.0) == needs_exact


def test_a_lead_under_twice_the_bound_asks_for_the_karcher_mean():
    # both the best and the runner-up trace move by up to sqrt(6) x the bound when the stand-in
    # is replaced by the Karcher mean, so a lead of 1.5 sqrt(6) bounds is not clear; 2.5 is
    rng = np.random.default_rng(15)
    R_set = _cluster(rng, 50, 0.1)
    exact = make_T(karcher_mean(R_set), np.zeros(3))
    for factor, needs_exact in ((1.5, True), (2.5, False)):
        for single in (True, False):
            ref = SymmetryReference(R_set=R_set)
            ref.tighten()
            # about z from the stand-in by a: traces 1 + 2 cos a and 1 - 2 cos a, a lead of 4 cos a
            a = np.arccos(factor * np.sqrt(6) * ref.bound_rad / 4)
            T = make_T(ref.R @ Rotation.from_rotvec([0, 0, a]).as_matrix(), np.zeros(3))
            if single:
                assert np.array_equal(ref.align(T, S), align_to_symmetric(exact, T, list(S)))
            else:
                got = ref.align_all(T[None, :3, :3], T[None, :3, 3], S)
                expected = align_all_to_symmetric(T[None, :3, :3], T[None, :3, 3], exact[:3, :3], S)
                assert np.array_equal(got[0], expected[0])
            assert (ref.bound_rad == 0.0) == needs_exact, (factor, single)


def test_the_coarse_bound_is_tightened_only_where_it_leaves_a_choice_unclear():
    rng = np.random.default_rng(16)
    R_set = _cluster(rng, 50, 0.1)
    exact = make_T(karcher_mean(R_set), np.zeros(3))
    for a_deg, tightened in ((30.0, False), (89.0, True)):
        ref = SymmetryReference(R_set=R_set)
        coarse = ref.bound_rad
        T = make_T(ref.R @ Rotation.from_rotvec([0, 0, np.radians(a_deg)]).as_matrix(), np.zeros(3))
        assert np.array_equal(ref.align(T, S), align_to_symmetric(exact, T, list(S)))
        assert (ref.bound_rad != coarse) == tightened
