"""The estimators' ICP (scanbot/estimators/refine.py) on its own: a known pose recovered through
gross outliers, its fitness counting exactly the points on the surface, and what it does with too
few correspondences."""

import numpy as np
import pytest

from scanbot.config import IcpSpec
from scanbot.estimators.refine import refine_pose
from scanbot.geometry.se3 import make_T, rpy_to_R
from tests.helpers import errors, make_estimator, posed_cloud

T_TRUE = make_T(rpy_to_R(np.radians([10.0, -20.0, 140.0])), np.array([0.55, -0.02, 0.04]))
T_START = T_TRUE @ make_T(rpy_to_R(np.radians([1.2, -0.8, 1.5])), np.array([0.003, -0.002, 0.002]))
ICP = IcpSpec()


def _refine(points, normals, model, T=T_START, **changes):
    d = model.info.diameter_m
    args = {
        "max_correspondence_m": tuple(f * d for f in ICP.coarse_fractions),
        "iterations": 30,
        "max_points": len(points),
        "inlier_ratio": ICP.inlier_ratio,
        "max_normal_angle_deg": ICP.max_normal_angle_deg,
    }
    return refine_pose(T, points, normals, model, **{**args, **changes})


@pytest.fixture(scope="module")
def tee():
    # the side of the tee a camera above it sees, noise free: ICP's minimum is the truth itself
    info, obs = posed_cloud("pvc_tee", T_TRUE, stride=2, camera_base=T_TRUE[:3, 3] + [0.0, 0.0, 0.5])
    return info, obs, make_estimator("ppf", "pvc_tee").model


def _gross_outliers(points, count, min_gap_m, rng):
    """Points in the cloud's box grown by 3 cm, each at least min_gap_m from every cloud point."""
    from scipy.spatial import cKDTree

    lo, hi = points.min(0) - 0.03, points.max(0) + 0.03
    out = np.empty((0, 3))
    tree = cKDTree(points)
    while len(out) < count:
        c = rng.uniform(lo, hi, (4 * count, 3))
        out = np.vstack([out, c[tree.query(c)[0] > min_gap_m]])
    return out[:count]


def _lifted(obs, share, rng):
    """The cloud with ``share`` of its points lifted 1-3 mm off the surface along their normals
    (flying pixels: within every pass's reach, so matched)."""
    points = obs.points_base.copy()
    lifted = rng.random(len(points)) < share
    points[lifted] += obs.normals_base[lifted] * rng.uniform(0.001, 0.003, (lifted.sum(), 1))
    return points, obs.normals_base


def test_a_known_pose_is_recovered_through_twelve_percent_gross_outliers(tee):
    info, obs, model = tee
    rng = np.random.default_rng(3)
    # 6 % of the points lifted off the surface, and 6 % more scattered in the box beyond any reach
    points, normals = _lifted(obs, 0.06, rng)
    n_far = int(0.06 * len(points) / 0.94)
    gap = ICP.coarse_fractions[0] * info.diameter_m  # beyond the widest reach: never matched
    far = _gross_outliers(obs.points_base, n_far, gap, rng)
    far_normals = rng.normal(size=far.shape)
    far_normals /= np.linalg.norm(far_normals, axis=1, keepdims=True)
    T, fitness, rmse = _refine(np.vstack([points, far]), np.vstack([normals, far_normals]), model)
    err = errors(T, T_TRUE, info)
    assert err.trans_err_mm < 0.1 and err.rot_err_deg < 0.05, err
    # fitness: the share of points with a surface point in reach, so the far points' share is missing
    assert fitness == pytest.approx(len(points) / (len(points) + n_far), abs=1e-9)
    assert rmse < 1e-4  # of the kept residuals: the lifted points are trimmed or weighed out


def test_every_step_is_kept_within_the_reach_and_the_result_converges_to_the_truth(tee):
    info, obs, model = tee
    # one pass at 3 % of the diameter from 3 mm off: the steps may not jump beyond the reach
    T, fitness, _ = _refine(
        obs.points_base, obs.normals_base, model, max_correspondence_m=0.03 * info.diameter_m
    )
    err = errors(T, T_TRUE, info)
    assert err.trans_err_mm < 0.01 and err.rot_err_deg < 0.005, err
    assert fitness == pytest.approx(1.0)


def test_with_fewer_than_six_correspondences_the_pose_is_left_as_it_was(tee):
    info, obs, model = tee
    far = obs.points_base + [0.0, 0.0, 0.5]  # half a metre above the model: nothing in reach
    T, fitness, rmse = _refine(far, obs.normals_base, model)
    assert np.allclose(T, T_START, atol=1e-12) and fitness == 0.0 and rmse == np.inf
    # six points in reach are enough for a step (six unknowns)
    pick = np.linspace(0, len(obs.points_base) - 1, 6).astype(int)
    T6, fitness6, _ = _refine(obs.points_base[pick], obs.normals_base[pick], model, iterations=1)
    assert not np.allclose(T6, T_START, atol=1e-9) and fitness6 == 1.0


def test_near_symmetries_are_kept_per_model_and_threshold():
    from scanbot.estimators.refine import model_near_symmetries

    carton = make_estimator("ppf", "carton").model  # 70 x 66 x 62 mm: ratios 0.89 and 0.88
    tied = model_near_symmetries(carton, 0.75)
    assert len(tied) > 0 and model_near_symmetries(carton, 0.99) == []
    assert model_near_symmetries(carton, 0.75) is tied  # computed once per model and threshold


def test_without_trimming_the_robust_weights_alone_reject_the_flying_pixels(tee):
    info, obs, model = tee
    points, normals = _lifted(obs, 0.12, np.random.default_rng(4))
    T, _, _ = _refine(points, normals, model, inlier_ratio=1.0)  # every correspondence kept
    err = errors(T, T_TRUE, info)
    assert err.trans_err_mm < 0.1 and err.rot_err_deg < 0.05, err


def test_the_median_of_a_sorted_array_is_nps_bit_for_bit():
    from scanbot.estimators.refine import median_of_sorted

    rng = np.random.default_rng(9)
    for n in (1, 2, 3, 4, 7, 200, 201):
        x = np.sort(np.abs(rng.normal(size=n)) * 1e-3)
        assert median_of_sorted(x) == np.median(x)


def test_the_tuned_model_tree_finds_the_neighbours_of_scipys_default_tree(tee):
    """refine.TREE_OPTIONS shape the tree for speed only: near queries (the cloud at the start
    pose), far ones (a half turn off: normals disagree) and random ones in the box, each within
    a coarse and a fine bound, get the same neighbour, and the same answer to whether one lies
    within the bound, as from scipy's default tree; ICP through either ends on the same pose."""
    from scipy.spatial import cKDTree

    from scanbot.estimators import refine
    from scanbot.geometry.se3 import transform_points

    info, obs, model = tee
    data = np.hstack([model.points, refine.NORMAL_WEIGHT_M * model.normals])
    tuned, default = refine._tree(model), cKDTree(data)
    assert tuned.leafsize == refine.TREE_OPTIONS["leafsize"] != default.leafsize
    rng = np.random.default_rng(5)
    queries = []
    for T in (T_START, T_START @ make_T(rpy_to_R([np.pi, 0.0, 0.0]), np.zeros(3))):
        T_obj_base = np.linalg.inv(T)
        p = transform_points(T_obj_base, obs.points_base)
        n = obs.normals_base @ T_obj_base[:3, :3].T
        queries.append(np.hstack([p, refine.NORMAL_WEIGHT_M * n]))
    lo, hi = data.min(0) - 0.02, data.max(0) + 0.02
    queries.append(rng.uniform(lo, hi, (2000, 6)))
    d = info.diameter_m
    for q in queries:
        for bound in (0.15 * d, 0.02 * d):
            (d_t, i_t), (d_d, i_d) = (
                tuned.query(q, distance_upper_bound=bound),
                default.query(q, distance_upper_bound=bound),
            )
            assert np.array_equal(i_t, i_d) and np.array_equal(np.isfinite(d_t), np.isfinite(d_d))
            assert np.array_equal(d_t, d_d)  # the same distance computation in the leaves
    T_tuned = _refine(obs.points_base, obs.normals_base, model)
    refine._TREES[id(model)] = (model, default)
    try:
        T_default = _refine(obs.points_base, obs.normals_base, model)
    finally:
        refine._TREES.pop(id(model))
    assert np.array_equal(T_tuned[0], T_default[0]) and T_tuned[1:] == T_default[1:]


def test_a_box_started_a_quarter_turn_off_is_turned_right_by_its_near_symmetries():
    """The carton's quarter turn about its vertical axis is no symmetry (its sides differ by 4
    mm), but ICP does not leave it: select_and_polish turns the winner by each near-symmetry,
    refines each, polishes the distinct poses they reach and keeps the best, the truth."""
    from scanbot.estimators.refine import select_and_polish

    info, obs = posed_cloud("carton", T_TRUE, camera_base=T_TRUE[:3, 3] + [0.1, -0.2, 0.45])
    model = make_estimator("ppf", "carton").model
    quarter = make_T(rpy_to_R([0.0, 0.0, np.pi / 2]), np.zeros(3))
    start = T_TRUE @ quarter @ make_T(np.eye(3), np.array([0.001, -0.001, 0.0]))
    assert errors(start, T_TRUE, info).rot_err_deg > 85  # no declared symmetry maps it home
    best = select_and_polish([start], obs.points_base, obs.normals_base, model, ICP).refined[0]
    err = errors(best.T_base_obj, T_TRUE, info)
    assert best.turned and err.rot_err_deg < 0.5 and err.trans_err_mm < 0.5, err
