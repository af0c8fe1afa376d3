"""Pose metrics against hand-computed cases."""

import numpy as np
import pytest

from scanbot.evaluation.median import deviation_from_median, median_pose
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
    assert len(cylinder.symmetries()) == 360
    T_est = make_T(so3_exp(np.array([0.0, 0.0, np.radians(37.0)])), np.zeros(3))
    e = pose_errors(T_est, np.eye(4), cylinder, SQUARE)
    assert e.rot_err_deg == pytest.approx(0.0, abs=1e-6)
    # turned 37 deg about the axis, then tilted 2 deg: only the tilt is an error
    tilted = make_T(
        so3_exp(np.array([0.0, 0.0, np.radians(37.0)])) @ so3_exp(np.array([np.radians(2.0), 0, 0])),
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
