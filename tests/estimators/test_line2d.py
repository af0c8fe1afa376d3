"""LINE-2D: pose recovery from a rendered view of a known pose, and the template cache."""

import dataclasses
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from scanbot.config import IcpSpec, Line2DSpec
from scanbot.estimators.base import EstimatorContext, model_cloud
from scanbot.estimators.line2d import Line2DEstimator, match_frame
from scanbot.estimators.line2d_library import _template_world, load_or_build_library, view_directions
from scanbot.geometry.camera import Intrinsics, convert_camera_axes
from scanbot.geometry.se3 import inv_T, look_at, make_T, quat_wxyz_from_R, rpy_to_R
from scanbot.models import get_model
from scanbot.perception.views import ObjectCloud
from scanbot.sim.camera import RGBDRenderer
from tests.helpers import errors

INTR = Intrinsics(width=320, height=240, fx=285.15, fy=285.15, cx=159.5, cy=119.5)
SPEC = Line2DSpec(subdivisions=1, min_elevation_deg=30.0, inplane_step_deg=15.0, similarity_threshold=70.0)


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SCANBOT_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


def render(info, T_obj_cam):
    world = _template_world(info, INTR)
    data = mujoco.MjData(world.model)
    T_mj = convert_camera_axes(T_obj_cam)
    data.mocap_pos[0] = T_mj[:3, 3]
    data.mocap_quat[0] = quat_wxyz_from_R(T_mj[:3, :3])
    mujoco.mj_forward(world.model, data)
    renderer = RGBDRenderer(world)
    rgb, depth, _ = renderer.render(data)
    renderer.close()
    return rgb, depth


def test_view_directions_cover_the_upper_sphere():
    v = view_directions(2, 20.0)
    assert np.allclose(np.linalg.norm(v, axis=1), 1.0)
    assert np.all(v[:, 2] >= np.sin(np.radians(20.0)) - 1e-9)
    assert len(v) > 40


@pytest.mark.parametrize("name", ["pvc_valve", "pvc_tee", "freeform"])
def test_pose_recovery_from_a_rendered_view(name):
    info = get_model(name)
    lib = load_or_build_library(info, INTR, SPEC, (0.45,), progress=False)
    # a template's viewing direction, but 3 cm farther, the camera turned 3 degrees off the
    # 15-degree in-plane grid and tilted so that the object sits 2.5 degrees off the optical axis:
    # the recovered pose may be off by the 3 degrees of in-plane quantization, plus perspective
    direction = view_directions(SPEC.subdivisions, SPEC.min_elevation_deg)[2]
    T_obj_cam = look_at(0.48 * direction, np.zeros(3)) @ make_T(
        rpy_to_R(np.radians([2.0, -1.5, 3.0])), np.zeros(3)
    )
    rgb, depth = render(info, T_obj_cam)
    matches = match_frame(lib, rgb, depth, INTR, SPEC)
    assert 0 < len(matches) <= SPEC.matches_per_frame
    err = errors(matches[0].T_cam_obj, inv_T(T_obj_cam), info)
    assert err.rot_err_deg < 5.0
    assert err.trans_err_mm < 5.0
    # the frame's best matches only, best first: at most matches_per_frame of them
    three = match_frame(lib, rgb, depth, INTR, dataclasses.replace(SPEC, matches_per_frame=3))
    two = match_frame(lib, rgb, depth, INTR, dataclasses.replace(SPEC, matches_per_frame=2))
    assert len(three) == 3 and [m.template for m in two] == [m.template for m in three[:2]]


def test_template_cache_round_trip_and_rebuild(cache):
    info = get_model("pvc_elbow")
    spec = Line2DSpec(subdivisions=0, min_elevation_deg=20.0, inplane_step_deg=90.0)
    built = load_or_build_library(info, INTR, spec, (0.45,), progress=False)
    assert not built.from_cache and len(built) > 0
    loaded = load_or_build_library(info, INTR, spec, (0.45,), progress=False)
    assert loaded.from_cache and len(loaded) == len(built)
    assert np.allclose(loaded.R_cam_obj, built.R_cam_obj)
    assert all(np.array_equal(a, b) for a, b in zip(loaded.masks, built.masks, strict=True))
    folder = next((cache / "line2d").iterdir())
    (folder / "meta.npz").write_bytes(b"garbage")
    rebuilt = load_or_build_library(info, INTR, spec, (0.45,), progress=False)
    assert not rebuilt.from_cache and len(rebuilt) == len(built)
    # another camera is another library
    other = Intrinsics(width=320, height=240, fx=300.0, fy=300.0, cx=159.5, cy=119.5)
    assert not load_or_build_library(info, other, spec, (0.45,), progress=False).from_cache


def test_blank_frame_has_no_match():
    info = get_model("pvc_valve")
    lib = load_or_build_library(info, INTR, SPEC, (0.45,), progress=False)
    blank = np.full((240, 320, 3), 40, np.uint8)
    assert match_frame(lib, blank, np.zeros((240, 320), np.float32), INTR, SPEC) == []


def off_grid_view(info):
    """The object from a template's direction, 3 cm farther and turned off the grid (as in the
    pose-recovery test): rgb, depth and T_obj_cam."""
    direction = view_directions(SPEC.subdivisions, SPEC.min_elevation_deg)[2]
    T_obj_cam = look_at(0.48 * direction, np.zeros(3)) @ make_T(
        rpy_to_R(np.radians([2.0, -1.5, 3.0])), np.zeros(3)
    )
    return (*render(info, T_obj_cam), T_obj_cam)


def rendered_view(info, T_base_cam):
    """off_grid_view with the camera placed at T_base_cam."""
    rgb, depth, T_obj_cam = off_grid_view(info)
    view = SimpleNamespace(rgb=rgb, depth_m=depth, intrinsics=INTR, T_base_cam=T_base_cam, cloud=None)
    return view, T_base_cam @ inv_T(T_obj_cam)


def test_estimate_view_gives_base_frame_candidates_scored_in_0_1_and_a_trace():
    info = get_model("pvc_tee")
    model = model_cloud(info)
    est = Line2DEstimator(SPEC, model=model, context=EstimatorContext(INTR, standoff_m=0.45))
    T_base_cam = make_T(rpy_to_R(np.radians([170.0, 10.0, 40.0])), np.array([0.5, -0.2, 0.6]))
    view, T_base_obj = rendered_view(info, T_base_cam)
    e = est.estimate_view(view)
    assert e.no_estimate_reason is None and e.candidates and 0 < e.time_s < 60
    err = errors(e.best, T_base_obj, info)  # in the base frame: the camera pose was applied
    assert err.rot_err_deg < 5.0 and err.trans_err_mm < 5.0
    scores = [s for _, s in e.candidates]
    assert all(SPEC.similarity_threshold / 100 <= s <= 1.0 for s in scores)
    assert e.trace["labels"] == [f"{100 * s:.1f} %" for s in scores]
    boxes = e.trace["boxes_xywh"]
    assert len(boxes) == len(scores) and all(w > 10 and h > 10 for _, _, w, h in boxes)
    assert est.entry_extras() == {"templates": len(est.library), "template_build_s": est.library.build_s}
    # with ICP on a cloud of the object: the candidates are polished onto it, scores kept
    polish = dataclasses.replace(SPEC, icp=IcpSpec(enabled=True))
    est = Line2DEstimator(polish, model=model, context=EstimatorContext(INTR, standoff_m=0.45))
    R = T_base_obj[:3, :3]
    view.cloud = ObjectCloud(model.points @ R.T + T_base_obj[:3, 3], model.normals @ R.T)
    polished = est.estimate_view(view)
    err = errors(polished.best, T_base_obj, info)
    assert err.rot_err_deg < 0.1 and err.trans_err_mm < 0.1
    assert [s for _, s in polished.candidates] == scores[: len(polished.candidates)]
    # each polished candidate keeps the match it started from, and the trace of the matches
    assert [T.tolist() for T in polished.coarse] == [
        T.tolist() for T, _ in e.candidates[: len(polished.coarse)]
    ]
    assert len(polished.coarse) == len(polished.candidates) and polished.trace == e.trace
    assert 0 < polished.time_s < 60


def test_estimate_view_without_a_match_says_why():
    info = get_model("pvc_valve")
    est = Line2DEstimator(SPEC, model=model_cloud(info), context=EstimatorContext(INTR, standoff_m=0.45))
    blank = SimpleNamespace(
        rgb=np.full((240, 320, 3), 40, np.uint8), depth_m=np.zeros((240, 320), np.float32),
        intrinsics=INTR, T_base_cam=np.eye(4), cloud=None,
    )  # fmt: skip
    e = est.estimate_view(blank)
    assert e.candidates == [] and e.best is None and e.time_s > 0
    assert e.no_estimate_reason == "no template matched above 70 % similarity"
    assert e.trace == {"boxes_xywh": [], "labels": []}


def test_line2d_refuses_point_clouds_and_every_estimator_checks_them_first():
    info = get_model("pvc_tee")
    model = model_cloud(info)
    est = Line2DEstimator(SPEC, model=model, context=EstimatorContext(INTR, standoff_m=0.45))
    e = est.estimate_cloud(ObjectCloud(model.points, model.normals))
    assert e.candidates == [] and e.no_estimate_reason == "line2d does not estimate from point clouds"
    assert e.time_s >= 0
    few = est.estimate_cloud(ObjectCloud(model.points[:49], model.normals[:49]))
    assert few.no_estimate_reason == "49 object points, line2d needs at least 50"
    assert few.candidates == [] and few.time_s >= 0
    bad = model.points.copy()
    bad[3, 1] = np.nan
    assert est.estimate_cloud(ObjectCloud(bad, model.normals)).no_estimate_reason == (
        "the object cloud holds non-finite points"
    )


def test_pose_recovery_holds_off_the_optical_axis_and_for_a_model_off_its_origin(tmp_path, monkeypatch):
    # the tee's mesh 40 / -25 / 10 mm off its origin (templates aim at its bounding-box centre),
    # seen 9 degrees off the optical axis (the match's ray turns the template's rotation)
    import shutil

    from tests.test_catalogue import REPO, offset_origin

    models = tmp_path / "models"
    shutil.copytree(REPO / "models", models)
    monkeypatch.setenv("SCANBOT_MODELS_DIR", str(models))
    offset_origin(models)
    info = get_model("pvc_tee")
    assert np.linalg.norm(info.centre_m) > 0.045
    lib = load_or_build_library(info, INTR, SPEC, (0.45,), progress=False)
    direction = view_directions(SPEC.subdivisions, SPEC.min_elevation_deg)[2]
    T_obj_cam = look_at(info.centre_m + 0.48 * direction, info.centre_m) @ make_T(
        rpy_to_R(np.radians([1.0, 9.0, 3.0])), np.zeros(3)
    )
    rgb, depth = render(info, T_obj_cam)
    u = (depth > 0).nonzero()[1].mean()
    assert abs(u - INTR.cx) > 50  # the object is well off the image centre
    matches = match_frame(lib, rgb, depth, INTR, SPEC)
    assert matches
    T_est, T_true = matches[0].T_cam_obj, inv_T(T_obj_cam)
    assert errors(T_est, T_true, info).rot_err_deg < 5.0
    # where the bounding-box centre lies (the origin is 48 mm from it, so 3 degrees of in-plane
    # quantization move the origin 2.5 mm more): within 4 pixels of match position at 0.48 m,
    # which is what a template at its own pose, only 3 cm farther, gives (5 mm)
    centre_err_m = np.linalg.norm((T_est - T_true)[:3] @ np.append(info.centre_m, 1.0))
    assert centre_err_m < 4 * 0.48 / INTR.fx, centre_err_m


def test_the_ray_rotation_turns_the_optical_axis_onto_the_ray_and_nothing_more():
    from scanbot.estimators.line2d import _ray_rotation

    assert np.array_equal(_ray_rotation(np.array([0.0, 0.0, 2.0])), np.eye(3))  # on the axis
    for ray in ([0.3, -0.2, 1.0], [-0.05, 0.4, 0.9], [1e-7, 0.0, 1.0]):
        ray = np.asarray(ray)
        R = _ray_rotation(ray)
        np.testing.assert_allclose(R @ [0.0, 0.0, 1.0], ray / np.linalg.norm(ray), atol=1e-12)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.isclose(np.linalg.det(R), 1.0)
        # the smallest such rotation: about an axis perpendicular to both, by the angle between
        axis = np.cross([0.0, 0.0, 1.0], ray)
        np.testing.assert_allclose(R @ axis, axis, atol=1e-12)
