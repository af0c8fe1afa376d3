"""Pose metrics against hand-computed cases."""

import numpy as np
import pytest

from scanbot.evaluation.median import deviation_from_median, median_pose
from scanbot.evaluation.metrics import ar_mspd, ar_mssd
from scanbot.evaluation.metrics import pose_errors as _pose_errors
from scanbot.geometry.se3 import make_T, rpy_to_R, so3_exp
from scanbot.models import ModelInfo


def info(discrete=(), continuous=(), diameter=0.1) -> ModelInfo:
    return ModelInfo(
        name="synthetic",
        obj_id=0,
        mesh_path=None,
        diameter_m=diameter,
        min_m=(0, 0, 0),
        size_m=(0, 0, 0),
        symmetries_discrete=tuple(discrete),
        symmetries_continuous=tuple(continuous),
    )


def pose_errors(T_est, T_gt, model: ModelInfo, points):
    return _pose_errors(
        T_est, T_gt, points_obj=points, symmetries=model.symmetries(), diameter_m=model.diameter_m
    )


SQUARE = np.array([[0.05, 0.0, 0.0], [-0.05, 0.0, 0.0], [0.0, 0.02, 0.0], [0.0, -0.02, 0.0]])


def test_add_adds_mssd_for_a_pure_translation():
    T_gt = np.eye(4)
    T_est = make_T(np.eye(3), np.array([0.003, 0.004, 0.0]))  # 5 mm
    e = pose_errors(T_est, T_gt, info(), SQUARE)
    assert e.add_mm == pytest.approx(5.0) and e.mssd_mm == pytest.approx(5.0)
    assert e.trans_err_mm == pytest.approx(5.0) and e.rot_err_deg == pytest.approx(0.0, abs=1e-6)
    # ADD-S: each moved point's nearest true point; for (+-50, 0) -> nearest is itself, 5 mm
    assert e.add_s_mm == pytest.approx(5.0)
    assert e.success  # 5 mm < 0.1 x 100 mm


def test_half_turn_is_an_error_unless_it_is_a_symmetry():
    half_turn = make_T(rpy_to_R(np.array([0.0, 0.0, np.pi])), np.zeros(3))
    plain = pose_errors(half_turn, np.eye(4), info(), SQUARE)
    # each point goes to its mirror image: 100, 100, 40, 40 mm away
    assert plain.rot_err_deg == pytest.approx(180.0) and plain.add_mm == pytest.approx(
        (100 + 100 + 40 + 40) / 4
    )
    assert plain.add_s_mm == pytest.approx(0.0, abs=1e-9)  # the square maps onto itself
    assert plain.mssd_mm == pytest.approx(100.0) and not plain.success
    sym = pose_errors(half_turn, np.eye(4), info(discrete=[half_turn]), SQUARE)
    assert sym.rot_err_deg == pytest.approx(0.0, abs=1e-6) and sym.mssd_mm == pytest.approx(0.0, abs=1e-9)
    assert sym.success


def test_continuous_symmetry_ignores_rotation_about_its_axis():
    cylinder = info(continuous=[(np.array([0.0, 0.0, 1.0]), np.zeros(3))])
    assert len(cylinder.symmetries()) == 315
    on_grid = 32 * 2 * np.pi / 315  # 36.6 deg, one of the discretized rotations
    T_est = make_T(so3_exp(np.array([0.0, 0.0, on_grid])), np.zeros(3))
    e = pose_errors(T_est, np.eye(4), cylinder, SQUARE)
    assert e.rot_err_deg == pytest.approx(0.0, abs=1e-6)
    # 37 deg lies between two of them: the error is the distance to the nearer one
    off_grid = pose_errors(
        make_T(so3_exp(np.array([0, 0, np.radians(37.0)])), np.zeros(3)), np.eye(4), cylinder, SQUARE
    )
    assert off_grid.rot_err_deg == pytest.approx(37.0 - np.degrees(on_grid), rel=1e-6)
    # turned about the axis, then tilted 2 deg: only the tilt is an error
    tilted = make_T(
        so3_exp(np.array([0.0, 0.0, on_grid])) @ so3_exp(np.array([np.radians(2.0), 0, 0])),
        np.zeros(3),
    )
    assert pose_errors(tilted, np.eye(4), cylinder, SQUARE).rot_err_deg == pytest.approx(2.0, abs=1e-6)


def test_discrete_symmetry_with_an_offset_axis():
    # 180 degrees about a vertical axis through (0.01, 0, 0): T = [R | c - R c]
    R = rpy_to_R(np.array([0.0, 0.0, np.pi]))
    c = np.array([0.01, 0.0, 0.0])
    S = make_T(R, c - R @ c)
    e = pose_errors(S, np.eye(4), info(discrete=[S]), SQUARE)
    assert e.rot_err_deg == pytest.approx(0.0, abs=1e-6) and e.trans_err_mm == pytest.approx(0.0, abs=1e-9)


def test_deviation_from_the_median_by_hand():
    # translations along x at 0, 1, 2, 10 mm: median 1.5 mm; deviations 1.5, 0.5, 0.5, 8.5 -> mean 2.75 mm
    poses = [make_T(np.eye(3), np.array([x, 0.0, 0.0]) * 1e-3) for x in (0.0, 1.0, 2.0, 10.0)]
    # rotations about z at 0, 1, 2, 10 degrees: the medoid is 1 or 2 degrees (sum of distances 11)
    for T, a in zip(poses, (0.0, 1.0, 2.0, 10.0), strict=True):
        T[:3, :3] = rpy_to_R(np.array([0.0, 0.0, np.radians(a)]))
    d = deviation_from_median(poses)
    assert d["position_m"] == pytest.approx(2.75e-3)
    med = np.degrees(np.arctan2(median_pose(poses)[1, 0], median_pose(poses)[0, 0]))
    assert med == pytest.approx(1.0) or med == pytest.approx(2.0)
    expected = np.mean([abs(a - med) for a in (0.0, 1.0, 2.0, 10.0)])
    assert d["rotation"] == pytest.approx(np.radians(expected))  # eq. (3) is the angle in radians


def test_deviation_counts_symmetric_equivalents_as_the_same_pose():
    half_turn = make_T(rpy_to_R(np.array([0.0, np.pi, 0.0])), np.zeros(3))
    T = make_T(rpy_to_R(np.array([0.1, 0.2, 0.3])), np.array([0.5, 0.0, 0.02]))
    poses = [T, T @ half_turn, T, T @ half_turn]
    assert deviation_from_median(poses)["rotation"] == pytest.approx(
        np.pi / 2
    )  # two camps, half a turn apart
    assert deviation_from_median(poses, [np.eye(4), half_turn])["rotation"] == pytest.approx(0.0, abs=1e-9)


def test_add_s_goes_from_each_true_point_to_the_nearest_estimated_one():
    # uneven density: ten points at the origin and one at x = 1 m; the estimate moved 0.6 m along x
    points = np.vstack([np.zeros((10, 3)), [[1.0, 0.0, 0.0]]])
    T_est = make_T(np.eye(3), np.array([0.6, 0.0, 0.0]))
    e = pose_errors(T_est, np.eye(4), info(diameter=1.0), points)
    # true -> estimated (BOP's adi): ten at 0 -> 0.6 away, the one at 1 -> 0.4 away: 6.4 / 11 m
    assert e.add_s_mm == pytest.approx(6400 / 11)
    # the other direction would be 4.6 / 11 m: the test tells the two apart
    assert abs(6400 / 11 - 4600 / 11) > 100


def test_continuous_symmetries_are_discretized_as_the_bop_toolkit_does():
    axis = (np.array([0.0, 0.0, 1.0]), np.zeros(3))
    assert len(info(continuous=[axis]).symmetries()) == 315  # ceil(pi / 0.01)
    half_turn = make_T(rpy_to_R(np.array([np.pi, 0.0, 0.0])), np.zeros(3))
    both = info(discrete=[half_turn], continuous=[axis]).symmetries()
    assert len(both) == 2 * 315 and np.allclose(both[0], np.eye(4))
    # the discretization error: a turn between two steps is at most half a step (0.57 deg) off
    between = make_T(so3_exp(np.array([0.0, 0.0, np.pi / 315])), np.zeros(3))  # half of 2 pi / 315
    e = pose_errors(between, np.eye(4), info(continuous=[axis]), SQUARE)
    assert e.rot_err_deg == pytest.approx(180 / 315, rel=1e-6)


def test_mspd_of_a_sideways_shift_seen_face_on():
    # a planar square 0.5 m in front of a camera with f = 500 px; 1 mm sideways = 1 px everywhere
    K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])
    T_gt = make_T(np.eye(3), np.array([0.0, 0.0, 0.5]))
    T_est = make_T(np.eye(3), np.array([0.001, 0.0, 0.5]))
    e = _pose_errors(
        T_est, T_gt, points_obj=SQUARE, symmetries=[np.eye(4)], diameter_m=0.1, K=K, T_cam_base=np.eye(4)
    )
    assert e.mspd_px == pytest.approx(1.0)
    # the same estimate seen from a camera 1 m away: half a pixel
    far = make_T(np.eye(3), np.array([0.0, 0.0, 0.5]))  # T_cam_base: the camera 0.5 m further back
    e = _pose_errors(
        T_est, T_gt, points_obj=SQUARE, symmetries=[np.eye(4)], diameter_m=0.1, K=K, T_cam_base=far
    )
    assert e.mspd_px == pytest.approx(0.5)


def test_average_recalls_over_bop_thresholds():
    d = 100.0  # mm
    # 0.06 d is below 9 of the 10 thresholds (0.1 ... 0.5 d), 0.26 d below 5 (0.3 ... 0.5 d), None below none
    assert ar_mssd([6.0, 26.0, None], d) == pytest.approx((0.9 + 0.5 + 0.0) / 3)
    # MSPD thresholds scale with the image width: 10 px at 320 px wide counts as 20 px at 640
    assert ar_mspd([10.0], 320) == pytest.approx(0.6)  # below 25, 30, ..., 50: 6 of 10
    assert ar_mspd([10.0], 640) == pytest.approx(0.8)  # below 15 ... 50
    assert ar_mssd([], d) == 0.0


def test_the_median_rotation_is_chosen_modulo_the_symmetries():
    # about z at 0, 6 (turned half about x, a symmetry), 4, 10 and 30 degrees: modulo the half
    # turn the medoid is the 6-degree result (summed distance 36 degrees); ignoring it, the
    # 4-degree one (38): the mean deviations differ, 36 / 5 against 38 / 5 degrees
    half_turn = make_T(rpy_to_R(np.array([np.pi, 0.0, 0.0])), np.zeros(3))
    poses = [make_T(rpy_to_R(np.array([0.0, 0.0, np.radians(a)])), np.zeros(3)) for a in (0, 6, 4, 10, 30)]
    poses[1] = poses[1] @ half_turn
    d = deviation_from_median(poses, [np.eye(4), half_turn])
    assert d["rotation"] == pytest.approx(np.radians(36 / 5))
    np.testing.assert_allclose(np.degrees(d["rotation_deviations"]), [6, 0, 2, 4, 24], atol=1e-9)
    np.testing.assert_allclose(d["position_deviations_m"], np.zeros(5), atol=1e-12)
    with pytest.raises(ValueError, match="^median_pose needs at least one pose$"):
        median_pose([])


def test_mspd_recall_scales_the_error_to_a_640_pixel_wide_image():
    # 12.49 px at 320 px wide is 24.98 px at 640: below 25 ... 50, 6 of 10 thresholds
    assert ar_mspd([12.49], 320) == pytest.approx(0.6)
    assert ar_mspd([12.51], 320) == pytest.approx(0.5)
    assert ar_mspd([None, 1.0], 640) == pytest.approx(0.5)  # no estimate counts as wrong


def test_success_is_mssd_below_a_tenth_of_the_diameter_on_both_sides_of_the_limit():
    points = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.0, 0.03, 0.0], [0.0, 0.0, 0.02]])
    diameter = 0.12
    for fraction, expected in ((0.09995, True), (0.10005, False)):
        # a pure translation moves every point by the same distance: the MSSD is that distance
        T_est = np.eye(4)
        T_est[:3, 3] = [fraction * diameter, 0.0, 0.0]
        e = _pose_errors(T_est, np.eye(4), points_obj=points, symmetries=[np.eye(4)], diameter_m=diameter)
        assert np.isclose(e.mssd_mm, fraction * diameter * 1000) and e.success is expected
        # without a camera (or without its pose) there is no MSPD, and the entry leaves it out
        assert e.mspd_px is None
        d = e.to_dict()
        assert d["success"] is expected and "mspd_px" not in d
        assert all(type(v) is float for k, v in d.items() if k != "success")
    alone = _pose_errors(T_est, np.eye(4), points_obj=points, symmetries=[np.eye(4)], diameter_m=diameter,
                        T_cam_base=np.eye(4))  # fmt: skip
    assert alone.mspd_px is None
