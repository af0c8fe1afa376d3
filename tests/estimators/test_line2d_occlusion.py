"""Occlusion-aware LINE-2D: OpenCV's similarity reproduced feature by feature, a part hidden by
an occluder in front recovered from what stays visible, and a part that is missing (nothing in
front) not excused."""

import dataclasses

import numpy as np
import pytest

from scanbot.config import Line2DSpec
from scanbot.estimators.line2d import match_frame
from scanbot.estimators.line2d_library import CLASS_ID, load_or_build_library
from scanbot.estimators.line2d_occlusion import (
    HIDDEN_SCORE,
    FrameImages,
    _row_medians,
    feature_scores,
    judge,
    occluded_similarity,
    spread,
)
from scanbot.geometry.se3 import inv_T
from scanbot.models import get_model
from tests.estimators.test_line2d import INTR, off_grid_view
from tests.estimators.test_line2d import SPEC as OPENCV_SPEC
from tests.helpers import errors

SPEC = dataclasses.replace(OPENCV_SPEC, max_occluded_fraction=0.3)  # as the clutter scenes set it


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SCANBOT_CACHE_DIR", str(tmp_path / "cache"))


def scene(name: str):
    """The model seen from a template's direction, 3 cm farther and turned off the grid."""
    info = get_model(name)
    lib = load_or_build_library(info, INTR, SPEC, (0.45,), progress=False)
    rgb, depth, T_obj_cam = off_grid_view(info)
    return info, lib, rgb, depth, inv_T(T_obj_cam)


def test_the_lut_is_opencvs_cosine_table():
    # OpenCV's create_similarity_lut.py: 4 for the same orientation, one less per 22.5 degrees
    # of circular distance (orientations modulo 180 degrees), the best of the bits set
    labels = np.arange(8)
    for j in range(8):
        d = np.minimum(np.abs(labels - j), 8 - np.abs(labels - j))
        assert np.array_equal(feature_scores(labels, np.full(8, 1 << j)), 4 - d)
    assert np.array_equal(feature_scores(labels, np.zeros(8, int)), np.zeros(8))
    assert np.array_equal(feature_scores(labels, np.full(8, 0xFF)), np.full(8, 4))
    assert feature_scores(np.array([0]), np.array([(1 << 3) | (1 << 6)]))[0] == 2  # 6: distance 2
    # OpenCV's table itself (linemod.cpp), label 0: its lower and upper nibble halves
    lower = [0, 4, 3, 4, 2, 4, 3, 4, 1, 4, 3, 4, 2, 4, 3, 4]
    upper = [0, 0, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3, 3, 3, 3, 3]
    assert feature_scores(np.zeros(16, int), np.arange(16)).tolist() == lower
    assert feature_scores(np.zeros(16, int), np.arange(16) << 4).tolist() == upper
    assert feature_scores(np.array([-1]), np.array([0xFF]))[0] == 0  # padding scores nothing


def test_occluded_similarity_of_an_unhidden_match_is_opencvs_similarity():
    _, lib, rgb, _, _ = scene("pvc_valve")
    matches, quantized = lib.detector.match([rgb[..., ::-1].copy()], 50.0, [CLASS_ID])
    assert len(matches) > 20  # many templates at many places, good and bad
    t = np.array([m.template_id for m in matches])
    x, y = np.array([m.x for m in matches]), np.array([m.y for m in matches])
    F = lib.occlusion.features[t]
    frame = FrameImages(np.zeros((240, 320)), quantized[0], lib.detector.getT(0))
    mine = occluded_similarity(F, np.zeros(F.shape[:2], bool), x, y, frame)
    np.testing.assert_allclose(mine, [m.similarity for m in matches], atol=1e-3)
    # the stored features are OpenCV's own
    f0 = lib.detector.getTemplates(CLASS_ID, int(t[0]))[0].features
    assert [(f.x, f.y, f.label) for f in f0] == [tuple(r) for r in F[0] if r[2] >= 0]


def band(depth: np.ndarray, share: float) -> np.ndarray:
    """Rows covering the top ``share`` of the object's image height."""
    rows = np.flatnonzero((depth > 0).any(axis=1))
    cut = rows[0] + int(share * (rows[-1] - rows[0]))
    mask = np.zeros(depth.shape, bool)
    mask[: cut + 1] = True
    return mask


def test_a_part_hidden_in_front_is_matched_on_what_stays_visible():
    info, lib, rgb, depth, T_cam_obj = scene("pvc_tee")
    hide = band(depth, 0.2)  # a sixth of the silhouette's features
    near = float(depth[depth > 0].min())
    occluded_rgb, occluded_depth = rgb.copy(), depth.copy()
    occluded_rgb[hide] = (96, 70, 52)  # a brown part 5 cm in front, with its own flat face
    occluded_depth[hide] = near - 0.05
    spec = dataclasses.replace(SPEC, similarity_threshold=88.0)
    # OpenCV's score of all features: the true template drops below the threshold
    strict = dataclasses.replace(spec, max_occluded_fraction=0.0)
    full = match_frame(
        lib, occluded_rgb, occluded_depth, INTR, dataclasses.replace(strict, similarity_threshold=50)
    )
    assert full and full[0].similarity < spec.similarity_threshold
    assert match_frame(lib, occluded_rgb, occluded_depth, INTR, strict) == []
    aware = match_frame(lib, occluded_rgb, occluded_depth, INTR, spec)
    assert aware, "the visible part matches"
    best = aware[0]
    assert best.template == full[0].template and best.similarity > full[0].similarity + 5
    assert 0.1 < best.hidden_fraction <= spec.max_occluded_fraction
    err = errors(best.T_cam_obj, T_cam_obj, info)
    assert err.rot_err_deg < 5.0 and err.trans_err_mm < 5.0, err
    # its depth is the object's, not the occluder's: the strict match's translation is worse
    assert err.trans_err_mm < errors(full[0].T_cam_obj, T_cam_obj, info).trans_err_mm


def test_a_missing_part_is_not_excused():
    # the same band as the occluder above, but behind the object (a part that is not there, the
    # background shows): its features are not hidden, and the match stays below the threshold
    # that the occluded view passes
    info, lib, rgb, depth, _ = scene("pvc_tee")
    hide = band(depth, 0.2)
    cut_rgb, cut_depth = rgb.copy(), depth.copy()
    cut_rgb[hide] = (96, 70, 52)
    cut_depth[hide] = float(depth.max()) + 0.3
    spec = dataclasses.replace(SPEC, similarity_threshold=88.0)
    assert match_frame(lib, cut_rgb, cut_depth, INTR, spec) == []
    low = match_frame(lib, cut_rgb, cut_depth, INTR, dataclasses.replace(spec, similarity_threshold=50.0))
    matches, quantized = lib.detector.match([cut_rgb[..., ::-1].copy()], 50.0, [CLASS_ID])
    frame = FrameImages(cut_depth, quantized[0], lib.detector.getT(0))
    m = next(m for m in matches if m.template_id == low[0].template)
    judged = judge(
        lib.occlusion, frame, np.array([m.template_id]), np.array([m.x]), np.array([m.y]), [0.0], 0.3
    )
    F = lib.occlusion.features[m.template_id]
    in_band = hide[np.clip(m.y + F[:, 1], 0, 239), np.clip(m.x + F[:, 0], 0, 319)] & (F[:, 2] >= 0)
    assert in_band.sum() > 5 and not (judged.hidden[0] & in_band).any()


@pytest.mark.parametrize("name", ["pvc_valve", "pvc_tee", "freeform"])
def test_the_true_match_of_an_unoccluded_view_hides_nothing(name):
    # the object's own creases (its nearer surface a pixel beside the silhouette) are not an
    # occluder: the best match is OpenCV's, with its similarity and pose. Wrong templates may
    # find the object "in front of" them and be scored on the rest; they stay below it
    info, lib, rgb, depth, T_cam_obj = scene(name)
    spec = dataclasses.replace(SPEC, matches_per_frame=5)
    aware = match_frame(lib, rgb, depth, INTR, spec)
    strict = match_frame(lib, rgb, depth, INTR, dataclasses.replace(spec, max_occluded_fraction=0))
    assert aware[0].hidden_fraction == 0
    assert (aware[0].template, aware[0].similarity) == (strict[0].template, strict[0].similarity)
    assert np.array_equal(aware[0].T_cam_obj, strict[0].T_cam_obj)
    assert errors(aware[0].T_cam_obj, T_cam_obj, info).rot_err_deg < 5.0
    # best first, ties in template order whatever order OpenCV gave them
    keys = [(-m.similarity, m.template, m.y, m.x) for m in aware]
    assert keys == sorted(keys)


def test_the_matcher_floor_follows_the_hidden_share(monkeypatch):
    _, lib, rgb, depth, _ = scene("pvc_valve")
    seen = []
    match = lib.detector.match

    class Spy:
        def __getattr__(self, name):
            return getattr(lib.detector, name)

        def match(self, sources, threshold, ids):
            seen.append(threshold)
            return match(sources, threshold, ids)

    spied = dataclasses.replace(lib, detector=Spy())
    match_frame(spied, rgb, depth, INTR, Line2DSpec(similarity_threshold=80.0, max_occluded_fraction=0.25))
    match_frame(spied, rgb, depth, INTR, Line2DSpec(similarity_threshold=80.0, max_occluded_fraction=0.0))
    assert seen == [pytest.approx(80.0 - 25.0 * HIDDEN_SCORE / 4), 80.0]


def test_spread_and_row_medians_agree_with_their_plain_definitions():
    rng = np.random.default_rng(3)
    q = (1 << rng.integers(0, 8, (30, 40))).astype(np.uint8) * (rng.random((30, 40)) < 0.3)
    s = spread(q, 5)
    for r, c in [(0, 0), (7, 11), (29, 39), (26, 3)]:
        window = q[r : r + 5, c : c + 5]  # below and to the right, cut at the border
        assert s[r, c] == np.bitwise_or.reduce(window.ravel())
    z = rng.normal(size=(50, 32))
    z[rng.random(z.shape) < 0.4] = np.nan
    z[7] = np.nan
    with np.errstate(all="ignore"), pytest.warns(RuntimeWarning):
        expected = np.nanmedian(z, axis=1)
    np.testing.assert_allclose(_row_medians(z), expected, equal_nan=True)


def test_hiding_never_lowers_a_score_and_too_much_hidden_excuses_nothing():
    # a noisy occluder: its random gradients match hidden features by chance, and those keep
    # their score; a match with more than max_occluded_fraction hidden keeps OpenCV's
    _, lib, rgb, depth, _ = scene("pvc_tee")
    hide = band(depth, 0.35)
    noisy, near = rgb.copy(), depth.copy()
    noisy[hide] = np.random.default_rng(0).integers(0, 255, (hide.sum(), 3))
    near[hide] = float(depth[depth > 0].min()) - 0.05
    matches, quantized = lib.detector.match([noisy[..., ::-1].copy()], 50.0, [CLASS_ID])
    t, x, y = (np.array([getattr(m, k) for m in matches]) for k in ("template_id", "x", "y"))
    raw = np.array([m.similarity for m in matches])
    frame = FrameImages(near, quantized[0], lib.detector.getT(0))
    judged = judge(lib.occlusion, frame, t, x, y, raw, 0.3)
    assert np.all(judged.similarity >= raw - 1e-3)
    assert (judged.hidden_fraction > 0).any() and np.all(judged.hidden_fraction <= 0.3)
    unexcused = judged.hidden_fraction == 0
    np.testing.assert_array_equal(judged.similarity[unexcused], raw[unexcused])
    everything = judge(lib.occlusion, frame, t, x, y, raw, 1.0)
    assert (everything.hidden_fraction > 0.3).any()  # some had more hidden: not excused above
