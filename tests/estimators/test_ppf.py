"""Point Pair Features: features, known poses, the on-disk table cache."""

import numpy as np
import pytest

from scanbot.config import PPFSpec
from scanbot.errors import ScanbotError
from scanbot.estimators import model_cloud, parse_estimator_list
from scanbot.estimators.ppf import _align_to_x, load_or_train, pair_features
from scanbot.geometry.se3 import make_T, rpy_to_R, transform_points
from scanbot.models import get_model
from tests.helpers import cloud, errors, make_estimator


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SCANBOT_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_feature_is_invariant_to_rigid_motion():
    rng = np.random.default_rng(0)
    p1, p2 = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    n1 = rng.normal(size=(50, 3))
    n1 /= np.linalg.norm(n1, axis=1, keepdims=True)
    n2 = rng.normal(size=(50, 3))
    n2 /= np.linalg.norm(n2, axis=1, keepdims=True)
    T = make_T(rpy_to_R(np.array([0.4, 1.0, -2.0])), np.array([1.0, 2.0, 3.0]))
    R = T[:3, :3]
    a, _ = pair_features(p1, n1, p2, n2, 1e-3, 1000)  # fine bins: differences would show
    b, _ = pair_features(transform_points(T, p1), n1 @ R.T, transform_points(T, p2), n2 @ R.T, 1e-3, 1000)
    assert np.mean(a == b) > 0.95  # a few pairs sit on a bin edge


def test_features_of_a_pair_worked_by_hand():
    # p1 = 0 with n1 = z; p2 = (30, 0, 40) mm with n2 = x: d = 50 mm, d/|d| = (0.6, 0, 0.8), so
    # angle(n1, d) = acos 0.8 = 36.87 deg, angle(n2, d) = acos 0.6 = 53.13 deg, angle(n1, n2) = 90 deg.
    # In 6-degree bins (30 over pi) and 8 mm steps: (6, 6, 8, 15), key ((6*30 + 6)*30 + 8)*30 + 15.
    p1, n1 = np.array([[0.0, 0.0, 0.0]]), np.array([[0.0, 0.0, 1.0]])
    p2, n2 = np.array([[0.03, 0.0, 0.04]]), np.array([[1.0, 0.0, 0.0]])
    key, dist = pair_features(p1, n1, p2, n2, 0.008, 30)
    assert dist[0] == pytest.approx(0.05) and key[0] == ((6 * 30 + 6) * 30 + 8) * 30 + 15
    # the other way round: d/|d| = (-0.6, 0, -0.8), angle(n2, d) = 126.87 deg (bin 21),
    # angle(n1, d) = 143.13 deg (bin 23)
    key, _ = pair_features(p2, n2, p1, n1, 0.008, 30)
    assert key[0] == ((6 * 30 + 21) * 30 + 23) * 30 + 15


def test_alignment_rotations_send_normals_to_x():
    rng = np.random.default_rng(1)
    n = rng.normal(size=(100, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    n[0] = [-1.0, 0.0, 0.0]
    n[1] = [1.0, 0.0, 0.0]
    R = _align_to_x(n)
    assert np.allclose(np.einsum("kij,kj->ki", R, n), [1.0, 0.0, 0.0], atol=1e-9)
    assert np.allclose(np.linalg.det(R), 1.0)
    # normals within 1e-10 rad of +x or -x, their cosine a rounding below 1 (as a normalised
    # estimate comes out): +x stays, -x is turned half about z; neither is turned the other way
    near = np.array([[0.9999999999999999, 1e-10, 0.0], [-0.9999999999999999, 0.0, 1e-10]])
    R = _align_to_x(near)
    assert np.allclose(np.einsum("kij,kj->ki", R, near), [1.0, 0.0, 0.0], atol=1e-9)
    assert np.allclose(R[0], np.eye(3), atol=1e-9)
    assert np.allclose(R[1], np.diag([-1.0, -1.0, 1.0]), atol=1e-9)


@pytest.mark.parametrize("name", ["pvc_tee", "pvc_valve"])
@pytest.mark.parametrize("partial", [False, True], ids=["full", "partial"])
def test_ppf_recovers_a_known_pose_of_a_noise_free_model_cloud(name, partial):
    info = get_model(name)
    model = model_cloud(info)
    T = make_T(rpy_to_R(np.radians([20.0, -35.0, 110.0])), np.array([0.5, 0.05, 0.03]))
    pts = transform_points(T, model.points[::2])
    nrm = model.normals[::2] @ T[:3, :3].T
    if partial:  # what a camera above sees
        keep = ((np.array([0.5, 0.05, 0.6]) - pts) * nrm).sum(1) > 0
        pts, nrm = pts[keep], nrm[keep]
    ppf = make_estimator("ppf", name)
    est = ppf.estimate_cloud(cloud(pts, nrm))
    err = errors(est.best, T, info)
    assert err.rot_err_deg < 0.5 and err.trans_err_mm < 1.0
    d = est.details
    assert d["model_points"] == len(ppf.table.points) and 6 <= d["scene_points"] <= len(pts)
    assert 1 <= d["clusters"] and d["top_votes"] > 0
    assert d["icp_fitness"] == est.candidates[0][1] and 0 <= d["icp_rmse_mm"] < 0.5


def test_table_is_cached_and_a_corrupt_cache_is_rebuilt(cache):
    model = model_cloud(get_model("pvc_elbow"))
    params = PPFSpec()
    first, cached = load_or_train(model, params)
    assert not cached
    files = list((cache / "ppf").glob("*.npz"))
    assert len(files) == 1
    again, cached = load_or_train(model, params)
    assert cached and np.array_equal(again.keys, first.keys)
    files[0].write_bytes(b"not a table")
    rebuilt, cached = load_or_train(model, params)
    assert not cached and np.array_equal(rebuilt.keys, first.keys)
    # parameters the table depends on make another table, never the old one; the others do not
    other, cached = load_or_train(model, PPFSpec(angle_bins=20))
    assert not cached and len(list((cache / "ppf").glob("*.npz"))) == 2
    _, cached = load_or_train(model, PPFSpec(refine_clusters=2, alpha_bins=24))
    assert cached and len(list((cache / "ppf").glob("*.npz"))) == 2


def test_no_estimate_reasons():
    ppf = make_estimator("ppf", "pvc_tee")
    tiny = ppf.estimate_cloud(cloud(np.zeros((10, 3)), np.tile([0.0, 0.0, 1.0], (10, 1))))
    assert tiny.best is None and "needs at least 30" in tiny.no_estimate_reason
    rng = np.random.default_rng(0)
    dot = ppf.estimate_cloud(cloud(rng.normal(0, 1e-4, (60, 3)), np.tile([0.0, 0.0, 1.0], (60, 1))))
    step_mm = ppf.table.dist_step * 1000
    assert dot.best is None and dot.candidates == [] and dot.time_s >= 0
    assert dot.no_estimate_reason == f"1 points after {step_mm:.1f} mm subsampling, PPF needs 6"
    # points a metre apart: no pair is as close as the model is wide, so nothing votes
    far = np.c_[np.arange(60.0), np.zeros(60), np.zeros(60)]
    apart = ppf.estimate_cloud(cloud(far, np.tile([0.0, 0.0, 1.0], (60, 1))))
    assert apart.best is None and apart.candidates == []
    assert apart.no_estimate_reason == "no scene point pair matched the model's features"


def test_estimator_names():
    assert parse_estimator_list("pca, ppf") == ["pca", "ppf"]
    with pytest.raises(ScanbotError, match="choose from line2d, pca, ppf"):
        parse_estimator_list("pca,sift")
    from scanbot.estimators import get_estimator_class
    from scanbot.estimators.base import ESTIMATORS

    with pytest.raises(ScanbotError) as info:
        get_estimator_class("sift")
    known = ", ".join(sorted(ESTIMATORS))  # plugins registered by other tests included
    assert str(info.value).startswith(f"unknown estimator 'sift': known estimators are {known}")


def test_key_ranges_are_searchsorteds_in_the_dense_and_the_sparse_lookup(monkeypatch):
    import scanbot.estimators.ppf as ppf_module

    rng = np.random.default_rng(5)
    info = get_model("pvc_tee")
    table, _ = load_or_train(model_cloud(info, 0.004), PPFSpec())
    # scene keys: ones the table has, ones it lacks, and ones past its largest key
    keys = np.concatenate(
        [table.keys[[0, -1]], rng.choice(table.keys, 500), rng.integers(0, table.keys[-1] + 1000, 500)]
    )  # the first and the last key too: the ends of the lookup
    lo = np.searchsorted(table.keys, keys, side="left")
    count = np.searchsorted(table.keys, keys, side="right") - lo
    for dense_max in (ppf_module.DENSE_KEYS_MAX, 0):  # 0: the binary search among distinct keys
        monkeypatch.setattr(ppf_module, "DENSE_KEYS_MAX", dense_max)
        table.ranges = None
        got_lo, got_count = ppf_module.key_ranges(table, keys)
        assert (table.ranges[0] is None) == (dense_max > 0)
        np.testing.assert_array_equal(got_count, count)
        has = count > 0  # where a key is missing its first entry is never used
        np.testing.assert_array_equal(got_lo[has], lo[has])


def test_alpha_wrap_is_nps_remainder_bit_for_bit_also_at_the_edges():
    from scanbot.estimators.ppf import TWO_PI, wrap_2pi

    rng = np.random.default_rng(6)
    edges = [0.0, -0.0, TWO_PI, -TWO_PI, np.nextafter(TWO_PI, 0), np.nextafter(-TWO_PI, 0), 1e-300, -1e-300]
    # float32 alphas rounded past pi make differences just beyond +-2 pi
    beyond = [TWO_PI + 2e-7, -TWO_PI - 2e-7]
    d = np.concatenate([edges, beyond, rng.uniform(-TWO_PI, TWO_PI, 10_000)])
    got, expected = wrap_2pi(d), d % TWO_PI
    assert np.array_equal(got, expected)
    # a tiny negative difference rounds to 2 pi exactly (np.remainder's too): the binning's
    # min(..., alpha_bins - 1) keeps it in the last bin
    assert np.all((got >= 0) & (got <= TWO_PI))


def test_smoothed_peaks_equal_the_float_formula_with_its_first_of_equal_peaks():
    from scanbot.estimators.ppf import smoothed_peaks

    rng = np.random.default_rng(7)
    for n_alpha in (2, 3, 30):
        # few distinct counts, so that equal peaks (and the circular wrap) are common
        acc = rng.integers(0, 3, (50, 7, n_alpha))
        acc[0] = 0
        acc[1, 0, 0] = acc[1, 0, -1] = 5  # a peak across the wrap
        smooth = acc + 0.5 * (np.roll(acc, 1, axis=2) + np.roll(acc, -1, axis=2))
        best, votes = smoothed_peaks(acc)
        expected = smooth.reshape(len(acc), -1).argmax(axis=1)
        np.testing.assert_array_equal(best, expected)
        np.testing.assert_array_equal(votes, smooth.reshape(len(acc), -1)[np.arange(len(acc)), expected])


def test_votes_equal_the_textbook_accumulation():
    # the accumulation written plainly (two binary searches, np.remainder, float smoothing by
    # np.roll, the reference found by search): vote's peaks and votes must be these, bit for bit
    from scanbot.estimators.ppf import TWO_PI, _align_to_x, orient_from_mean, pair_alpha, subsample, vote

    info = get_model("pvc_tee")
    model = model_cloud(info, 0.004)
    table, _ = load_or_train(model, PPFSpec())
    T = make_T(rpy_to_R(np.array([0.3, -0.5, 1.1])), np.array([0.5, 0.1, 0.02]))
    points, normals = subsample(
        transform_points(T, model.points[::3]), model.normals[::3] @ T[:3, :3].T, table.dist_step
    )
    normals = orient_from_mean(points, normals)
    params, m, n_alpha = table.params, len(table.points), table.params.alpha_bins
    R_scene = _align_to_x(normals)
    expected = []
    for ref in range(0, len(points), params.reference_stride):
        others = np.array([j for j in range(len(points)) if j != ref])
        keys, dist = pair_features(points[[ref] * len(others)], normals[[ref] * len(others)], points[others],
                                   normals[others], table.dist_step, params.angle_bins)  # fmt: skip
        others, keys = others[dist <= table.max_dist], keys[dist <= table.max_dist]
        alpha_s = pair_alpha(R_scene[[ref] * len(others)], points[[ref] * len(others)], points[others])
        acc = np.zeros((m, n_alpha))
        lo, hi = np.searchsorted(table.keys, keys, "left"), np.searchsorted(table.keys, keys, "right")
        for k in range(len(keys)):
            for e in range(lo[k], hi[k]):
                a = (alpha_s[k] - table.alpha[e]) % TWO_PI
                acc[table.ref[e], min(int(a * (n_alpha / TWO_PI)), n_alpha - 1)] += 1
        smooth = acc + 0.5 * (np.roll(acc, 1, axis=1) + np.roll(acc, -1, axis=1))
        best = int(smooth.argmax())
        if smooth.flat[best] > 0:
            expected.append((ref, divmod(best, n_alpha), float(smooth.flat[best])))
    got = vote(table, points, normals)
    assert len(got) == len(expected) > 10
    for (T_got, votes), (ref, (mr, ab), votes_expected) in zip(got, expected, strict=True):
        assert votes == votes_expected
        # the pose is the one that reference point and peak make
        alpha = (ab + 0.5) * TWO_PI / n_alpha
        c, s = np.cos(alpha), np.sin(alpha)
        R = R_scene[ref].T @ np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]) @ table.R_align[mr]
        assert np.array_equal(T_got[:3, :3], R)
        assert np.array_equal(T_got[:3, 3], points[ref] - R @ table.points[mr])


def test_the_table_is_keyed_by_the_mesh_not_its_name(cache, tmp_path, status_lines, capsys):
    from tests.estimators.test_line2d_library import catalogue

    first, cached = load_or_train(model_cloud(get_model("pvc_elbow")), PPFSpec())
    err = capsys.readouterr().err
    assert not cached and "PPF table of pvc_elbow: training" in err and "trained in" in err
    renamed = catalogue(tmp_path / "mine", {"my_elbow": "pvc_elbow", "swapped_tee": "pvc_tee"})
    again, cached = load_or_train(model_cloud(get_model("my_elbow", renamed)), PPFSpec())
    assert cached and np.array_equal(again.keys, first.keys)
    assert "PPF table of my_elbow: reused from" in capsys.readouterr().err
    _, cached = load_or_train(model_cloud(get_model("swapped_tee", renamed)), PPFSpec())
    assert not cached and len(list((cache / "ppf").glob("*.npz"))) == 2
