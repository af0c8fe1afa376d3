"""PCA with the paper's sign fix: Algorithm 1, every row of Table 1, and known poses recovered."""

import itertools

import numpy as np
import pytest

from scanbot.config import ReconstructionSpec
from scanbot.estimators import model_cloud
from scanbot.estimators.pca import UNDETERMINED, fit_to_seen_part, get_sign_pca, pca_frame, table1_rotation
from scanbot.estimators.refine import icp_constraints
from scanbot.geometry.se3 import inv_T, look_at, make_T, rpy_to_R, transform_points
from scanbot.models import get_model
from scanbot.perception.freespace import FreeSpace
from scanbot.perception.reconstruct import _frame_cloud
from scanbot.perception.views import ObjectCloud
from tests.estimators.test_line2d import INTR, render
from tests.helpers import CONTEXT, cloud, errors, make_estimator

U = UNDETERMINED


def test_algorithm1_points_toward_the_largest_absolute_projection():
    r = np.array([1.0, 0.0, 0.0])
    pts = np.array([[-1.0, 0, 0], [3.0, 0, 0], [0.5, 0, 0]])
    assert np.array_equal(get_sign_pca(r, pts, 0.0), r)
    assert np.array_equal(get_sign_pca(r, -pts, 0.0), -r)  # projMax < -projMin: flipped
    symmetric = np.array([[-2.0, 0, 0], [2.0, 0, 0], [0.3, 0, 0]])
    assert get_sign_pca(r, symmetric, 0.0) == U  # projMax = -projMin: returns -1
    assert get_sign_pca(r, symmetric + [0.01, 0, 0], 0.01) == U  # within the tolerance
    assert np.array_equal(get_sign_pca(r, symmetric + [0.1, 0, 0], 0.01), r)


@pytest.fixture
def axes():
    R = rpy_to_R(np.array([0.3, -0.5, 1.1]))
    return R[:, 0], R[:, 1], R[:, 2]


# (sx, sy, sz) as determined (True) / undetermined (False), and the expected columns of Table 1
ROWS = [
    ((True, True, True), lambda x, y, z: (x, y, np.cross(x, y))),
    ((False, True, True), lambda x, y, z: (np.cross(y, z), y, z)),
    ((True, False, True), lambda x, y, z: (x, np.cross(z, x), z)),
    ((True, True, False), lambda x, y, z: (x, y, np.cross(x, y))),
    ((True, False, False), lambda x, y, z: (x, y, np.cross(x, y))),
    ((False, True, False), lambda x, y, z: (x, y, np.cross(x, y))),
    ((False, False, True), lambda x, y, z: (np.cross(y, z), y, z)),
    ((False, False, False), lambda x, y, z: (x, y, np.cross(x, y))),
]


@pytest.mark.parametrize(("determined", "expected"), ROWS, ids=[f"row{i + 1}" for i in range(8)])
@pytest.mark.parametrize("flips", list(itertools.product((1.0, -1.0), repeat=3)), ids=str)
def test_table1_row(axes, determined, expected, flips):
    rx, ry, rz = axes
    # determined axes come back from Algorithm 1 possibly flipped: every combination of flips,
    # so that a row using another row's axes (or the raw r* of an undetermined one) shows
    signed = [f * a for f, a in zip(flips, (rx, ry, rz), strict=True)]
    s = [a if d else U for a, d in zip(signed, determined, strict=True)]
    x, y, z = (signed[i] if determined[i] else (rx, ry, rz)[i] for i in range(3))
    R = table1_rotation(rx, ry, rz, *s)
    assert np.allclose(R, np.column_stack(expected(x, y, z)))
    assert np.isclose(np.linalg.det(R), 1.0)


def test_pca_frame_of_a_cloud_symmetric_along_its_third_axis_leaves_that_sign_to_table1():
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(2000, 3)) * [0.05, 0.02, 0.01]
    pts = np.vstack([pts, [[0.4, 0.15, 0.0]]])  # fixes the first two signs only
    pts = np.vstack([pts, pts * [1.0, 1.0, -1.0]])  # mirrored in z: projMax = -projMin there
    T, signs, _ = pca_frame(pts, 0.01)
    assert not isinstance(signs[0], int) and not isinstance(signs[1], int) and signs[2] == U
    assert np.isclose(np.linalg.det(T[:3, :3]), 1.0)
    np.testing.assert_allclose(T[:3, 2], np.cross(T[:3, 0], T[:3, 1]), atol=1e-12)  # Table 1, row 4


def test_pca_frame_of_an_asymmetric_cloud_is_well_defined():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(2000, 3)) * [0.05, 0.02, 0.01]
    pts = np.vstack([pts, [[0.4, 0.15, 0.08]]])  # one point beyond 7 sigma on every axis fixes the signs
    T, signs, _ = pca_frame(pts, 0.01)
    assert not any(isinstance(s, int) for s in signs)
    assert np.isclose(np.linalg.det(T[:3, :3]), 1.0)


@pytest.mark.parametrize("name", ["pvc_valve", "pvc_tee", "pvc_junction_box"])
def test_pca_icp_recovers_a_known_pose_of_a_noise_free_model_cloud(name):
    info = get_model(name)
    model = model_cloud(info)
    T = make_T(rpy_to_R(np.radians([10.0, -20.0, 140.0])), np.array([0.55, -0.02, 0.04]))
    obs = cloud(transform_points(T, model.points[::3]), model.normals[::3] @ T[:3, :3].T)
    est = make_estimator("pca", name).estimate_cloud(obs)
    err = errors(est.best, T, info)
    assert err.rot_err_deg < 0.5 and err.trans_err_mm < 1.0


def test_too_few_points_is_no_estimate():
    est = make_estimator("pca", "pvc_tee").estimate_cloud(cloud(np.zeros((5, 3)), np.ones((5, 3))))
    assert est.best is None and "needs at least" in est.no_estimate_reason


def test_a_view_without_object_pixels_says_so():
    from types import SimpleNamespace

    est = make_estimator("pca", "pvc_tee").estimate_view(SimpleNamespace(index=7, cloud=None))
    assert est.candidates == [] and est.best is None and 0 <= est.time_s < 1.0
    assert est.no_estimate_reason == "frame 7 has no object pixels after segmentation"


@pytest.mark.parametrize("flips", ["none", "undetermined", "all"])
def test_pca_details_and_candidates_per_flip_mode(flips):
    from scanbot.config import IcpSpec

    info = get_model("pvc_tee")
    model = model_cloud(info)
    T = make_T(rpy_to_R(np.radians([5.0, -8.0, 40.0])), np.array([0.5, 0.1, 0.03]))
    half = model.points[:, 2] > 0.0  # the top half: the scene's axes are decided where the model's are not
    normals = model.normals[half] @ T[:3, :3].T
    noise = np.random.default_rng(0).normal(0.0, 0.0002, (half.sum(), 1))  # 0.2 mm along the normals
    obs = cloud(transform_points(T, model.points[half]) + noise * normals, normals)
    coarse = make_estimator("pca", "pvc_tee", flips=flips, icp=IcpSpec(enabled=False)).estimate_cloud(obs)
    d = coarse.details
    scene_u, model_u = d["scene_axes_undetermined"], d["model_axes_undetermined"]
    assert all(isinstance(u, bool) for u in scene_u + model_u) and len(scene_u) == len(model_u) == 3
    either = sum(a or b for a, b in zip(scene_u, model_u, strict=True))
    assert either != sum(a and b for a, b in zip(scene_u, model_u, strict=True))  # the case tells them apart
    expected = {"none": 1, "undetermined": 1 + either, "all": 4}[flips]
    assert len(coarse.candidates) == expected and all(s == 1.0 for _, s in coarse.candidates)
    np.testing.assert_allclose(d["T_base_obj_coarse"], coarse.candidates[0][0])
    refined = make_estimator("pca", "pvc_tee", flips=flips).estimate_cloud(obs)
    r = refined.details
    assert r["candidates_tried"] == len(refined.candidates) == expected
    assert r["icp_fitness"] == refined.candidates[0][1] > 0.9
    assert 0.1 < r["icp_rmse_mm"] < 0.4  # millimetres: the 0.2 mm of noise
    np.testing.assert_allclose(r["T_base_obj_coarse"], coarse.candidates[0][0])


VALVE_T = make_T(rpy_to_R(np.radians([0.0, 0.0, 25.0])), np.array([0.55, 0.0, 0.0415]))  # on the table


def _seen_by_cameras(name: str, T_base_obj: np.ndarray, T_base_cams: list[np.ndarray]):
    """(ModelInfo, the ObjectCloud of the object rendered by MuJoCo from each camera, back-projected
    into the base frame with camera-facing normals, and the depth images as its free space)."""
    info = get_model(name)
    points, normals, depths = [], [], []
    for T_base_cam in T_base_cams:
        _, depth = render(info, inv_T(T_base_obj) @ T_base_cam)
        pcd = _frame_cloud(
            transform_points(T_base_cam, INTR.depth_to_points(depth)), T_base_cam[:3, 3], ReconstructionSpec()
        )
        points.append(np.asarray(pcd.points))
        normals.append(np.asarray(pcd.normals))
        depths.append(depth)
    free = FreeSpace.of_images(depths, T_base_cams, INTR.K)
    return info, ObjectCloud(np.vstack(points), np.vstack(normals), list(range(len(depths))), free)


def test_pca_refits_the_model_to_its_seen_part():
    # the valve seen by three cameras along an arc in front of it, 0.4 m above, as the scan's
    # keyframes: the principal axes of its seen part are 40-50 degrees from the whole model's,
    # beyond ICP's reach, and the paper's PCA ends 140 degrees off; fitted to the part the
    # cameras see, one candidate starts within reach and wins
    arc = ((-0.2, -0.2, 0.4), (0.0, -0.28, 0.4), (0.2, -0.2, 0.4))
    cams = [look_at(VALVE_T[:3, 3] + np.array(offset), VALVE_T[:3, 3]) for offset in arc]
    info, obs = _seen_by_cameras("pvc_valve", VALVE_T, cams)
    paper = errors(
        make_estimator("pca", "pvc_valve", visible_iterations=0).estimate_cloud(obs).best, VALVE_T, info
    )
    estimator = make_estimator("pca", "pvc_valve")
    estimate = estimator.estimate_cloud(obs)
    refit = errors(estimate.best, VALVE_T, info)
    assert paper.rot_err_deg > 20.0, paper
    assert refit.rot_err_deg < 1.0 and refit.trans_err_mm < 1.0, refit
    # the winner's free-space share is reported, as the depth images give it
    seen_through = obs.free_space.violation(estimate.best, estimator.model.points, estimator.model.normals)
    assert estimate.details["free_space_violation"] == seen_through
    assert estimate.details["icp_constraints"] == icp_constraints(obs.points_base, obs.normals_base)


def test_fitting_to_the_seen_part_keeps_a_pose_whose_seen_part_is_the_cloud():
    # the cloud is exactly the model's part visible at the truth: the truth is a fixed point
    info = get_model("pvc_valve")
    model = model_cloud(info)
    T_base_obj = VALVE_T
    cam = look_at(T_base_obj[:3, 3] + np.array([0.0, -0.3, 0.35]), T_base_obj[:3, 3])
    free = FreeSpace.of_images([np.full((240, 320), 0.5, np.float32)], [cam], CONTEXT.intrinsics.K)
    spacing_m = np.sqrt(model.area_m2 / len(model.points))
    seen = free.visible(T_base_obj, model.points, model.normals, 2 * spacing_m)
    obs = ObjectCloud(
        transform_points(T_base_obj, model.points[seen]),
        model.normals[seen] @ T_base_obj[:3, :3].T,
        [0],
        free,
    )
    T = fit_to_seen_part(T_base_obj, obs, model.points, model.normals, spacing_m, iterations=3)
    assert np.allclose(T, T_base_obj, atol=1e-9)
    # a pose 8 degrees off moves toward the truth
    T_off = T_base_obj @ make_T(rpy_to_R(np.radians([0.0, 8.0, 0.0])), np.zeros(3))
    start = errors(T_off, T_base_obj, info).rot_err_deg
    assert (
        errors(
            fit_to_seen_part(T_off, obs, model.points, model.normals, spacing_m, 3), T_base_obj, info
        ).rot_err_deg
        < start / 2
    )
