"""What each fusion strategy reports beside its pose (details, traces, units), and the paths a
scan rarely takes: RANSAC called directly, symmetric candidates, the chordal mean on request."""

from __future__ import annotations

import numpy as np
import pytest

from scanbot.config import FUSION_SPECS, MPAPESpec
from scanbot.fusion import STRATEGIES
from scanbot.fusion.means import chordal_mean, karcher_mean, pose_mean
from scanbot.fusion.mpape import MPAPEFusion
from scanbot.fusion.ransac import ransac_se3
from scanbot.geometry.se3 import make_T, rpy_to_R, so3_exp
from tests.fusion.test_outliers import arc_views

TRUTH = make_T(rpy_to_R(np.radians([5.0, -10.0, 30.0])), np.array([0.55, 0.0, 0.03]))
HALF_TURN = make_T(rpy_to_R(np.array([np.pi, 0.0, 0.0])), np.zeros(3))


def near(T, dx_m=0.0, angle_rad=0.0):
    return T @ make_T(so3_exp(np.array([0.0, 0.0, angle_rad])), np.array([dx_m, 0.0, 0.0]))


def test_ransac_alone_needs_three_agreeing_estimates_by_default():
    far = [make_T(np.eye(3), np.array([1.0 + k, 0.0, 0.0])) for k in range(3)]
    agree = [near(TRUTH, 0.001 * k, 0.002 * k) for k in range(3)]
    result = ransac_se3(agree + far[:2], translation_threshold_m=0.005, rotation_threshold_rad=0.05)
    assert result.T_base_obj is not None and sorted(result.inliers) == [0, 1, 2]
    two = ransac_se3(agree[:2] + far, translation_threshold_m=0.005, rotation_threshold_rad=0.05)
    assert two.T_base_obj is None
    empty = ransac_se3([], translation_threshold_m=0.005, rotation_threshold_rad=0.05)
    assert empty.T_base_obj is None and empty.no_estimate_reason == "no estimates to fuse"


def test_ransac_counts_symmetric_equivalents_as_agreeing_and_reports_its_inliers():
    views = arc_views(0.0, seed=3)
    for k, v in enumerate(views):  # every other view sees the object's other, equivalent side
        if k % 2:
            v.candidates = [(T @ HALF_TURN, s) for T, s in v.candidates]
    strategy = STRATEGIES["ransac"](FUSION_SPECS["ransac"]())
    result = strategy.fuse(views, symmetries=[np.eye(4), HALF_TURN], diameter_m=0.13)
    assert result.details["ransac_inliers"] == len(result.inliers) == len(views)
    blind = strategy.fuse(views, symmetries=[np.eye(4)], diameter_m=0.13)
    assert blind.details["ransac_inliers"] < len(views)


def test_pose_mean_takes_the_chordal_mean_with_its_weights_on_request():
    rng = np.random.default_rng(4)
    poses = [near(TRUTH, 0.0, a) @ make_T(so3_exp(rng.normal(0, 0.3, 3)), np.zeros(3)) for a in (0, 0.2, 0.4)]
    w = np.array([1.0, 2.0, 5.0])
    R = [T[:3, :3] for T in poses]
    np.testing.assert_allclose(pose_mean(poses, w, method="chordal")[:3, :3], chordal_mean(R, w), atol=1e-12)
    np.testing.assert_allclose(pose_mean(poses, w)[:3, :3], karcher_mean(R, w), atol=1e-12)
    # the two means differ on a spread this wide, and so do weighted and plain chordal means
    assert np.abs(chordal_mean(R, w) - karcher_mean(R, w)).max() > 1e-6
    assert np.abs(chordal_mean(R, w) - chordal_mean(R)).max() > 1e-3


def test_the_particle_filters_details_and_trace_in_their_units():
    views = arc_views(0.0, seed=6)
    result = STRATEGIES["particle"](FUSION_SPECS["particle"]()).fuse(
        views, symmetries=[np.eye(4)], diameter_m=0.13
    )
    d = result.details
    assert d["frames"] == len(views) and 2 <= d["converged_after_frames"] <= 6
    steps = result.trace["particles"]
    assert [index for index, _ in steps] == [v.index for v in views[1:]]  # one per update
    # spread_mm: the RMS distance of the final belief's particles from their mean, in mm
    t = steps[-1][1]
    assert d["spread_mm"] == pytest.approx(1000 * np.sqrt(((t - t.mean(0)) ** 2).sum(1).mean()), rel=1e-9)
    assert 0 < d["spread_mm"] < 3.0 and 0 < d["spread_deg"] < 2.0  # converged: under 3 mm and 2 deg


def test_mpape_reports_its_groups_and_score_and_weighs_only_the_top_candidates():
    views = arc_views(0.0, seed=7)
    result = STRATEGIES["mpape"](FUSION_SPECS["mpape"]()).fuse(views, symmetries=[np.eye(4)], diameter_m=0.13)
    d = result.details
    assert d["views"] == min(FUSION_SPECS["mpape"]().views, len(views))
    assert d["combination_score"] > 0 and 1 <= d["views_used"] <= d["views"]
    # a pose every view lists third (one view per group): with top_k = 2 it is never weighed,
    # with 3 it wins
    views = views[:6]
    common = near(TRUTH, 0.05, 0.3)
    rng = np.random.default_rng(1)
    for v in views:
        scattered = [make_T(so3_exp(rng.normal(0, 1.0, 3)), rng.normal(0.5, 0.2, 3)) for _ in range(2)]
        v.candidates = [(scattered[0], 0.9), (scattered[1], 0.85), (common, 0.8)]
    top2 = MPAPEFusion(MPAPESpec(top_k=2)).fuse(views, symmetries=[np.eye(4)], diameter_m=0.13)
    top3 = MPAPEFusion(MPAPESpec(top_k=3)).fuse(views, symmetries=[np.eye(4)], diameter_m=0.13)
    assert np.abs(top3.T_base_obj[:3, 3] - common[:3, 3]).max() < 1e-6
    assert np.abs(top2.T_base_obj[:3, 3] - common[:3, 3]).max() > 0.01


def test_ransac_weighs_its_inliers_reports_their_share_and_breaks_ties_by_order():
    thr = {"translation_threshold_m": 0.005, "rotation_threshold_rad": 0.05}
    poses = [near(TRUTH, dx) for dx in (0.0, 0.001, 0.002)] + [make_T(np.eye(3), np.array([2.0, 0, 0]))]
    result = ransac_se3(poses, [0.1, 0.1, 0.4, 0.9], **thr)  # low scores: their sum is under 1
    assert sorted(result.inliers) == [0, 1, 2] and result.confidence == pytest.approx(3 / 4)
    # the score-weighted mean: (0 * 0.1 + 1 * 0.1 + 2 * 0.4) / 0.6 = 1.5 mm along the model's x
    offset = np.linalg.inv(TRUTH) @ result.T_base_obj
    assert offset[0, 3] == pytest.approx(0.0015, abs=1e-9)
    refused = ransac_se3(poses[:2] + poses[3:], **thr)
    assert refused.confidence == pytest.approx(2 / 3) and sorted(refused.inliers) == [0, 1]
    # one estimate alone is a consensus of one when one is enough
    alone = ransac_se3([poses[3], poses[0]], [0.5, 0.5], min_inliers=1, **thr)
    assert alone.T_base_obj is not None and len(alone.inliers) == 1
    # two clusters of three, equal in count and score: the first found wins
    other = make_T(np.eye(3), np.array([-1.0, 0.0, 0.0]))
    tie = ransac_se3(poses[:3] + [near(other, dx) for dx in (0.0, 0.001, 0.002)], **thr)
    assert sorted(tie.inliers) == [0, 1, 2]


def test_the_shared_checks_before_any_strategy_runs():
    from scanbot.fusion.base import ViewEstimates

    strategy = STRATEGIES["mpape"](FUSION_SPECS["mpape"]())
    empty = strategy.fuse([ViewEstimates(0, 0.0, np.eye(4), [])], symmetries=[np.eye(4)], diameter_m=0.1)
    assert (empty.T_base_obj, empty.confidence, empty.no_estimate_reason) == (
        None,
        0.0,
        "no view has an estimate",
    )
    zeros = [ViewEstimates(i, 0.0, np.eye(4), [(TRUTH, 0.0)]) for i in range(3)]
    zero = strategy.fuse(zeros, symmetries=[np.eye(4)], diameter_m=0.1)
    assert zero.confidence == 0.0 and zero.no_estimate_reason == (
        "every per-view estimate scores 0 (e.g. ICP fitness 0): there is nothing to weigh"
    )
    one = strategy.fuse([ViewEstimates(4, 0.0, np.eye(4), [(TRUTH, np.float32(0.25))])], symmetries=[np.eye(4)],
                        diameter_m=0.1)  # fmt: skip
    assert one.T_base_obj is TRUTH and type(one.confidence) is float and one.confidence == 0.25
    assert one.details == {"note": "one view only (frame 4): its best estimate"}


def test_a_first_view_that_scores_zero_still_seeds_the_particles():
    views = arc_views(0.0, seed=2)[:4]
    (T, s), far = views[0].candidates[0], make_T(np.eye(3), np.array([1.0, 0.0, 0.0]))
    views[0].candidates = [(T, s), (far, 0.0)]  # a candidate that scores 0 (e.g. ICP fitness 0)
    result = STRATEGIES["particle"](FUSION_SPECS["particle"]()).fuse(
        views, symmetries=[np.eye(4)], diameter_m=0.13
    )
    assert result.T_base_obj is not None and np.abs(result.T_base_obj[:3, 3] - T[:3, 3]).max() < 0.01
