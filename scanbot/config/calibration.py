"""Specs of the hand-eye calibration: the ChArUco board and the views the arm visits."""

from __future__ import annotations

from dataclasses import dataclass

from scanbot.config.schema import SpecError, at_least, non_negative, one_of, param, positive, within
from scanbot.config.world import PoseSpec

HANDEYE_METHODS = ("tsai", "park", "horaud", "andreff", "daniilidis")


@dataclass(frozen=True)
class BoardSpec:
    """ChArUco calibration board lying on the table (cv2.aruco.CharucoBoard)."""

    squares_xy: tuple[int, int] = param((7, 5), at_least(3))
    square_m: float = param(0.04, positive)
    marker_m: float = param(0.03, positive)
    dictionary: str = "DICT_5X5_100"
    center_xy_m: tuple[float, float] = (0.5, 0.0)
    yaw_deg: float = 0.0

    def check(self) -> None:
        if self.marker_m >= self.square_m:
            raise SpecError(
                "marker_m", f"({self.marker_m}) must be smaller than 'square_m' ({self.square_m})"
            )
        import cv2  # only to know the dictionary names

        if not (self.dictionary.startswith("DICT_") and hasattr(cv2.aruco, self.dictionary)):
            raise SpecError(
                "dictionary",
                f"must name a cv2.aruco dictionary such as DICT_5X5_100, got '{self.dictionary}'",
            )


@dataclass(frozen=True)
class CalibrationSpec:
    """Hand-eye calibration: the arm visits ``poses`` random views of the board (tilted up to
    ``max_tilt_deg`` from vertical, rolled up to ``max_roll_deg`` about the optical axis) and
    cv2.calibrateHandEye solves AX = XB with ``method``.

    The rest of the pipeline uses the estimate, or the truth when ``use_truth``; ``inject_error``
    is composed onto whichever is used (T_tool_cam @ inject_error), for sweeps.
    """

    board: BoardSpec = BoardSpec()
    poses: int = param(15, at_least(3))  # AX = XB needs 3 views
    method: str = param("park", one_of(*HANDEYE_METHODS))
    distance_range_m: tuple[float, float] = param((0.38, 0.55), positive)
    max_tilt_deg: float = param(35.0, within(0, 80, open_hi=True))
    max_roll_deg: float = param(60.0, within(0, 180))
    settle_s: float = param(0.4, non_negative)
    min_corners: int = param(8, at_least(4))  # solvePnP needs 4 points
    use_truth: bool = False
    inject_error: PoseSpec = PoseSpec()

    def check(self) -> None:
        lo, hi = self.distance_range_m
        if lo > hi:
            raise SpecError("distance_range_m", f"must be [low, high] with low <= high, got [{lo}, {hi}]")
