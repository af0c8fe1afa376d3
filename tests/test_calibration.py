"""Hand-eye calibration: the AX = XB solver on exact data, and the whole simulated procedure."""

import numpy as np
import pytest

from scanbot.calibration import CV_METHODS, T_tool_cam_for_pipeline, calibrate, pose_error, solve_handeye
from scanbot.config import scenario_from_dict
from scanbot.errors import CalibrationError
from scanbot.geometry.se3 import inv_T, make_T, rpy_to_R, so3_exp

SMALL_CAMERA = {"width": 320, "height": 240, "fx": 285.15, "fy": 285.15}


@pytest.mark.parametrize("method", list(CV_METHODS))
def test_solver_recovers_X_from_exact_motions(method):
    rng = np.random.default_rng(4)
    X = make_T(rpy_to_R(np.array([0.1, -0.2, 1.4])), np.array([0.01, -0.06, 0.04]))  # T_tool_cam
    T_base_board = make_T(rpy_to_R(np.array([np.pi, 0.0, 0.3])), np.array([0.5, 0.1, 0.0]))
    T_base_tool = [
        make_T(so3_exp(rng.normal(0, 0.6, 3)), rng.uniform(-0.3, 0.3, 3) + [0.4, 0, 0.4]) for _ in range(10)
    ]
    T_cam_board = [inv_T(T @ X) @ T_base_board for T in T_base_tool]
    t_mm, r_deg = pose_error(solve_handeye(T_base_tool, T_cam_board, method), X)
    assert t_mm < 1e-3 and r_deg < 1e-4


@pytest.fixture(scope="module")
def small_calibration():
    scenario = scenario_from_dict({"seed": 2, "camera": SMALL_CAMERA, "calibration": {"poses": 8}})
    return scenario, calibrate(scenario)


def test_simulated_calibration_recovers_the_true_mount(small_calibration):
    _, result = small_calibration
    # 320x240 with 8 views: a looser bound than the 640x480 / 15-view target (1 mm, 0.2 deg)
    assert result.error_translation_mm < 1.5
    assert result.error_rotation_deg < 0.2
    data = result.to_dict()
    assert data["poses_used"] == 8
    assert set(data["methods"]) == set(CV_METHODS)
    assert all(p["reprojection_rms_px"] < 0.5 for p in data["per_pose"])


def test_pipeline_uses_estimate_truth_or_injected_error(small_calibration):
    scenario, result = small_calibration
    data = result.to_dict()
    assert np.allclose(T_tool_cam_for_pipeline(scenario.calibration, data), result.T_tool_cam)
    truth = scenario.replace(calibration=scenario.calibration.__class__(use_truth=True))
    assert np.allclose(T_tool_cam_for_pipeline(truth.calibration, data), result.T_tool_cam_true)
    injected = scenario_from_dict(
        {
            "calibration": {
                "use_truth": True,
                "inject_error": {"translation_m": [0.002, 0, 0], "rpy_deg": [0, 0, 1.0]},
            }
        }
    )
    t_mm, r_deg = pose_error(T_tool_cam_for_pipeline(injected.calibration, data), result.T_tool_cam_true)
    assert t_mm == pytest.approx(2.0, abs=1e-9) and r_deg == pytest.approx(1.0, abs=1e-9)


def test_views_without_the_board_are_skipped_and_said():
    scenario = scenario_from_dict(
        {
            "camera": SMALL_CAMERA,
            "calibration": {"poses": 8, "distance_range_m": [0.15, 0.5], "min_corners": 20},
        }
    )
    result = calibrate(scenario)
    skipped = [p for p in result.to_dict()["per_pose"] if not p["used"]]
    assert skipped and all("board not visible" in p["skipped"] for p in skipped)
    assert any("skipped, board not visible" in n for n in result.notes)


def test_too_few_board_views_fail_clearly():
    scenario = scenario_from_dict({"camera": SMALL_CAMERA, "calibration": {"poses": 4, "min_corners": 30}})
    with pytest.raises(CalibrationError, match="only 0 of 4 poses saw the board"):
        calibrate(scenario)


def test_unreachable_board_fails_clearly():
    scenario = scenario_from_dict(
        {"camera": SMALL_CAMERA, "calibration": {"poses": 4, "board": {"center_xy_m": [1.6, 0.0]}}}
    )
    with pytest.raises(CalibrationError, match="reachable board views"):
        calibrate(scenario)
