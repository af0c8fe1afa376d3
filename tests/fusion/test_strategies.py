"""The fusion strategies of the related work, on hand-made cases."""

import itertools

import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from scanbot.config import FUSION_SPECS, HMMSpec
from scanbot.fusion import STRATEGIES, ViewEstimates, parse_fusion_list
from scanbot.fusion.hmm import HMMFusion, transition_1d, viterbi
from scanbot.fusion.mpape import combination_optimum
from scanbot.fusion.particle import GATE_M2, FrameEvidence, SymmetryReference
from scanbot.geometry.se3 import look_at, make_T, rotation_distance
from scanbot.geometry.symmetry import align_all_to_symmetric, align_to_symmetric
from tests.helpers import perturb

TRUTH = make_T(Rotation.from_euler("xyz", [0.2, -0.1, 0.7]).as_matrix(), np.array([0.55, 0.0, 0.03]))
EYE = [np.eye(4)]


def strategy(name: str):
    """A registered strategy with its default spec."""
    return STRATEGIES[name](FUSION_SPECS[name]())


def view(i, candidates, T_cam=None):
    return ViewEstimates(i, 0.1 * i, np.eye(4) if T_cam is None else T_cam, candidates)


def noisy(T, rng, mm=1.0, deg=0.5):
    return perturb(T, rng, mm=mm, deg=deg)


def test_mpape_closed_form_equals_numeric_maximisation():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(4, 6))
    s = np.array([0.9, 0.5, 0.7, 0.2])
    x_star, phi = combination_optimum(x, s)
    neg_log_phi = lambda y: 0.5 * (s * ((x - y) ** 2).sum(1)).sum()  # noqa: E731
    numeric = minimize(neg_log_phi, np.zeros(6), method="BFGS", options={"gtol": 1e-10}).x
    assert np.allclose(x_star, numeric, atol=1e-6)
    assert phi == pytest.approx(np.exp(-neg_log_phi(x_star)))


def test_mpape_correct_estimate_in_two_views_beats_a_wrong_one_in_one():
    rng = np.random.default_rng(1)
    wrong = make_T(Rotation.from_euler("z", 1.2).as_matrix(), TRUTH[:3, 3] + [0.03, 0.0, 0.0])
    views = [
        view(0, [(noisy(TRUTH, rng), 0.8)]),
        view(1, [(noisy(TRUTH, rng), 0.8)]),
        view(2, [(wrong, 0.95)]),
    ]
    views += [view(i, []) for i in range(3, 6)]
    result = strategy("mpape").fuse(views, symmetries=EYE, diameter_m=0.13)
    assert np.linalg.norm(result.T_base_obj[:3, 3] - TRUTH[:3, 3]) < 0.003
    assert result.details["views_used"] == 2


def test_particle_filter_holds_with_30_percent_outliers_and_claims_no_false_convergence():
    rng = np.random.default_rng(2)
    views, bad = [], []
    for i in range(20):
        if rng.random() < 0.3:
            T = make_T(
                Rotation.random(random_state=rng).as_matrix(), TRUTH[:3, 3] + rng.uniform(-0.05, 0.05, 3)
            )
            bad.append(i)
        else:
            T = noisy(TRUTH, rng)
        views.append(view(i, [(T, 0.8)]))
    assert bad[:2] == [0, 1]  # the filter starts on two outliers
    result = strategy("particle").fuse(views, symmetries=EYE, diameter_m=0.13, seed=3)
    assert np.linalg.norm(result.T_base_obj[:3, 3] - TRUTH[:3, 3]) < 0.002
    assert rotation_distance(result.T_base_obj[:3, :3], TRUTH[:3, :3]) < np.radians(1.0)
    # a belief collapsed onto the first outliers is no convergence: not before a third view
    assert (
        result.details["converged_after_frames"] is not None and result.details["converged_after_frames"] > 2
    )


def test_particle_filter_converges_in_a_few_clean_frames():
    # paper 004: about five frames; the reported spread is the particles' own
    rng = np.random.default_rng(4)
    views = [view(i, [(noisy(TRUTH, rng, mm=0.5, deg=0.3), 0.8)]) for i in range(20)]
    result = strategy("particle").fuse(views, symmetries=EYE, diameter_m=0.13, seed=3)
    assert 2 <= result.details["converged_after_frames"] <= 6
    assert result.details["spread_mm"] < FUSION_SPECS["particle"]().converged_m * 1000


def test_particle_filter_weighs_every_frame_not_the_last_ones():
    # the LINE-2D elbow (issue 14): one wrong pose, 70 deg off, wins the first frame and the
    # last four, the truth the other 25. The object stands still, so the evidence of all frames
    # counts; a tracker that follows its latest frames ends on the wrong pose.
    rng = np.random.default_rng(5)
    wrong = TRUTH @ make_T(Rotation.from_rotvec([0.0, 0.0, np.radians(70)]).as_matrix(), np.zeros(3))
    runs = [wrong] + [TRUTH] * 25 + [wrong] * 4
    views = [view(i, [(noisy(T, rng, mm=1.0, deg=2.0), 0.99)]) for i, T in enumerate(runs)]
    result = strategy("particle").fuse(views, symmetries=EYE, diameter_m=0.117, seed=0)
    assert rotation_distance(result.T_base_obj[:3, :3], TRUTH[:3, :3]) < np.radians(1.5)
    # within two of the frames' 1 mm sigmas (the filter diffuses by 1 mm a frame, too)
    assert np.linalg.norm(result.T_base_obj[:3, 3] - TRUTH[:3, 3]) < 0.002


def test_particle_evidence_takes_an_observation_as_its_symmetric_copy():
    # the elbow's half turn that swaps its arms: an observation reported as the truth's copy,
    # whose designated points lie far from the truth's, is the same pose and counts the same
    S = make_T(np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]), np.zeros(3))
    rng = np.random.default_rng(6)
    poses = np.array([noisy(TRUTH, rng, mm=mm, deg=mm) for mm in np.linspace(0.5, 12.0, 50)])
    R, t = poses[:, :3, :3], poses[:, :3, 3]
    P_t = np.array([[0, 0, 0], [0.06, 0, 0], [0, 0.06, 0], [0, 0, 0.06]]).T
    as_is, as_copy = (FrameEvidence(P_t, [np.eye(4), S], 0.005) for _ in range(2))
    as_is.add([(TRUTH, 0.9)])
    as_copy.add([(TRUTH @ S, 0.9)])
    log_e = as_is.log_likelihood(R, t, SymmetryReference(TRUTH[:3, :3]))
    assert np.allclose(as_copy.log_likelihood(R, t, SymmetryReference(TRUTH[:3, :3])), log_e, atol=1e-9)
    # and against a worked value: one observation, weight w, sigma^2 / w per coordinate
    d2 = (R @ P_t + t[:, :, None] - (TRUTH[:3, :3] @ P_t + TRUTH[:3, 3:])) ** 2
    m2 = np.minimum(d2.sum(axis=(1, 2)) * 0.9 / 0.005**2, GATE_M2)
    assert np.allclose(log_e, np.log(0.9) - 0.5 * m2, atol=1e-9)
    assert (m2 < GATE_M2).any() and (m2 == GATE_M2).any()  # both sides of the gate are exercised
    # a frame of two observations, the second far beyond the gate: eq. (7)'s sum over both
    pair = FrameEvidence(P_t, [np.eye(4), S], 0.005)
    pair.add([(TRUTH, 0.9), (make_T(np.eye(3), TRUTH[:3, 3] + 0.5), 0.5)])
    expected = np.log(0.9 * np.exp(-0.5 * m2) + 0.5 * np.exp(-0.5 * GATE_M2))
    assert np.allclose(pair.log_likelihood(R, t, SymmetryReference(TRUTH[:3, :3])), expected, atol=1e-9)
    as_is.add([(TRUTH, 0.6)])  # and frames add up, each with its own weight
    m2_second = np.minimum(d2.sum(axis=(1, 2)) * 0.6 / 0.005**2, GATE_M2)
    both = as_is.log_likelihood(R, t, SymmetryReference(TRUTH[:3, :3]))
    assert np.allclose(both, log_e + np.log(0.6) - 0.5 * m2_second, atol=1e-9)


def test_particles_go_to_the_symmetric_copy_align_to_symmetric_picks():
    # a 4-fold symmetry about z whose axis is offset from the origin (as BOP states one), so the
    # copies differ in translation too, and the quarter turns are not symmetric matrices
    offset = np.array([0.004, -0.002, 0.0])
    S = [make_T(Rotation.from_rotvec([0, 0, k * np.pi / 2]).as_matrix(), np.zeros(3)) for k in range(4)]
    S = [make_T(np.eye(3), offset) @ Sk @ make_T(np.eye(3), -offset) for Sk in S]
    rng = np.random.default_rng(8)
    poses = np.array([noisy(TRUTH @ S[k % 4], rng, mm=2.0, deg=10.0) for k in range(40)])
    R, t = align_all_to_symmetric(poses[:, :3, :3], poses[:, :3, 3], TRUTH[:3, :3], np.array(S))
    for T, R_k, t_k in zip(poses, R, t, strict=True):
        expected = align_to_symmetric(TRUTH, T, S)
        assert np.allclose(R_k, expected[:3, :3], atol=1e-12) and np.allclose(
            t_k, expected[:3, 3], atol=1e-12
        )
    assert max(rotation_distance(R_k, TRUTH[:3, :3]) for R_k in R) < np.radians(40)  # all in one copy


def test_viterbi_matches_brute_force_on_a_hand_made_chain():
    A = np.array([[0.8, 0.2], [0.3, 0.7]])
    B = np.array([[0.9, 0.1], [0.2, 0.8], [0.3, 0.7], [0.9, 0.1]])
    pi = np.array([0.6, 0.4])
    path, log_p = viterbi(np.log(pi), [np.log(A)] * 3, np.log(B))

    def prob(seq):
        p = pi[seq[0]] * B[0, seq[0]]
        for t in range(1, len(seq)):
            p *= A[seq[t - 1], seq[t]] * B[t, seq[t]]
        return p

    best = max(itertools.product([0, 1], repeat=4), key=prob)
    assert path == list(best)
    assert log_p == pytest.approx(np.log(prob(best)))


def test_hmm_transitions_follow_eq_6_for_a_known_rotation():
    edges = np.linspace(-180, 180, 9)  # 45-degree sectors
    A = transition_1d(edges, 10.0, circular=True)
    assert np.allclose(A.sum(1), 1.0)
    for i in range(8):
        assert A[i, i] == pytest.approx(35 / 45)
        assert A[i, (i + 1) % 8] == pytest.approx(10 / 45)  # the motion carries a tenth of a sector over
    hmm = HMMFusion(HMMSpec(azimuth_bins=8, elevation_bins=3))
    cam0 = look_at(np.array([0.3, 0.0, 0.4]), np.array([0.55, 0.0, 0.0]))
    turn = make_T(Rotation.from_euler("z", 10, degrees=True).as_matrix(), np.zeros(3))
    about = make_T(np.eye(3), np.array([0.55, 0.0, 0.0]))
    cam1 = about @ turn @ np.linalg.inv(about) @ cam0  # the camera orbits the object by 10 degrees
    T = hmm.transition(cam0, cam1)
    assert np.allclose(T.sum(1), 1.0)
    assert np.allclose(T, np.kron(A, np.eye(3)), atol=1e-9)
    constant = strategy("mhmm").transition(cam0, cam1)
    assert np.allclose(constant, 1.0 / 24)


def test_hmm_prefers_estimates_that_follow_the_motion():
    """Two camps of estimates; only one moves through the sectors as the camera does."""
    centre = np.array([0.55, 0.0, 0.0])
    rng = np.random.default_rng(4)
    wrong = make_T(Rotation.from_euler("z", 2.0).as_matrix(), centre)
    views = []
    for i in range(12):
        az = np.radians(120 + 10 * i)
        eye = centre + 0.45 * np.array([np.cos(az) * 0.6, np.sin(az) * 0.6, 0.8])
        cam = look_at(eye, centre)
        truth = make_T(TRUTH[:3, :3], centre)
        # the wrong camp is the wrong pose each frame, relabelled at random: it does not move smoothly
        bad = make_T(Rotation.random(random_state=rng).as_matrix(), centre) if i % 2 else wrong
        views.append(view(i, [(noisy(truth, rng), 0.6), (bad, 0.65)], cam))
    result = strategy("hmm").fuse(views, symmetries=EYE, diameter_m=0.13)
    assert rotation_distance(result.T_base_obj[:3, :3], TRUTH[:3, :3]) < np.radians(3)


def test_degenerate_inputs():
    for name in STRATEGIES:
        fusion = strategy(name)
        assert fusion.fuse([view(0, []), view(1, [])], symmetries=EYE, diameter_m=0.1).no_estimate_reason
        one = fusion.fuse([view(0, [(TRUTH, 0.7)]), view(1, [])], symmetries=EYE, diameter_m=0.1)
        assert np.allclose(one.T_base_obj, TRUTH) and "one view only" in one.details["note"], name
        bad = np.full((4, 4), np.nan)
        with pytest.raises(ValueError, match="not a finite"):
            fusion.fuse([view(0, [(bad, 0.5)]), view(1, [(TRUTH, 0.5)])], symmetries=EYE, diameter_m=0.1)
        zero = fusion.fuse([view(0, [(TRUTH, 0.0)]), view(1, [(TRUTH, 0.0)])], symmetries=EYE, diameter_m=0.1)
        assert zero.T_base_obj is None and "scores 0" in zero.no_estimate_reason, name
        with pytest.raises(ValueError, match="not a confidence"):
            fusion.fuse([view(0, [(TRUTH, 1.5)]), view(1, [(TRUTH, 0.5)])], symmetries=EYE, diameter_m=0.1)
    # RANSAC's consensus of estimates that all score 0 (others do not agree) has nothing to weigh
    rng = np.random.default_rng(7)
    far = [
        make_T(Rotation.random(random_state=rng).as_matrix(), TRUTH[:3, 3] + [0.1 * k, 0, 0]) for k in (1, 2)
    ]
    views = [view(i, [(TRUTH, 0.0)]) for i in range(3)] + [view(3, [(far[0], 0.9)]), view(4, [(far[1], 0.8)])]
    result = strategy("ransac").fuse(views, symmetries=EYE, diameter_m=0.1)
    assert result.T_base_obj is None and "the 3 agreeing estimates all score 0" in result.no_estimate_reason
    assert parse_fusion_list("ransac,hmm") == ["ransac", "hmm"]
    assert parse_fusion_list("none") == parse_fusion_list(" None ") == []  # no fusion at all
    with pytest.raises(
        Exception,
        match=r"unknown fusion strategy\(s\) kalman: choose from hmm, mhmm, mpape, particle, ransac, or none \(no",
    ):
        parse_fusion_list("kalman")
    with pytest.raises(Exception, match="unknown fusion strategy.s. none: "):  # a word alone, not a strategy
        parse_fusion_list("ransac,none")
