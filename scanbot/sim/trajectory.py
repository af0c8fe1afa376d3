"""Pre-scan trajectory: view poses on an arc around the object, joint waypoints by Pinocchio IK,
and a smooth time parameterization the servos follow."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from scanbot.config import TrajectorySpec
from scanbot.errors import IKError
from scanbot.geometry.se3 import inv_T, look_at
from scanbot.kinematics import UR5Kinematics

if TYPE_CHECKING:
    from scipy.interpolate import CubicSpline


def arc_view_poses(spec: TrajectorySpec, target_base: np.ndarray) -> list[np.ndarray]:
    """Camera poses T_base_cam (OpenCV axes) on the arc, each looking at ``target_base`` (m)."""
    el = np.radians(spec.elevation_deg)
    poses = []
    for az in np.radians(np.linspace(spec.azimuth_start_deg, spec.azimuth_end_deg, spec.waypoints)):
        direction = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        poses.append(look_at(target_base + spec.standoff_m * direction, target_base))
    return poses


@dataclass
class JointTrajectory:
    """q_ref(t), rad, for t in [0, duration_s]; constant outside (zero velocity at both ends)."""

    times_s: np.ndarray
    waypoints_rad: np.ndarray  # shape (W, 6)
    spline: CubicSpline

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1])

    def __call__(self, t_s: float) -> np.ndarray:
        return self.spline(np.clip(t_s, 0.0, self.duration_s))

    def max_speed_rad_s(self) -> np.ndarray:
        t = np.linspace(0.0, self.duration_s, 400)
        return np.abs(self.spline(t, 1)).max(axis=0)


def plan_scan(
    kin: UR5Kinematics,
    spec: TrajectorySpec,
    *,
    target_base: np.ndarray,
    T_tool_cam: np.ndarray,
    q_seed: np.ndarray,
) -> JointTrajectory:
    """Solve every view pose to joint angles (each IK seeded by the previous solution, so the arm
    stays in one configuration) and fit a clamped cubic spline over ``spec.duration_s``."""
    T_cam_tool = inv_T(T_tool_cam)
    q = np.asarray(q_seed, dtype=float)
    waypoints = []
    for i, T_base_cam in enumerate(arc_view_poses(spec, np.asarray(target_base, dtype=float))):
        try:
            q = kin.ik(T_base_cam @ T_cam_tool, q)
        except IKError as exc:
            raise IKError(f"trajectory waypoint {i + 1}/{spec.waypoints}: {exc}") from None
        waypoints.append(q)
    waypoints = np.unwrap(np.array(waypoints), axis=0)
    times = np.linspace(0.0, spec.duration_s, spec.waypoints)
    traj = JointTrajectory(times, waypoints, _cubic_spline()(times, waypoints, axis=0, bc_type="clamped"))
    speed = traj.max_speed_rad_s()
    if np.any(speed > kin.v_max):
        j = int(np.argmax(speed / kin.v_max))
        raise IKError(
            f"the scan needs {speed[j]:.2f} rad/s on joint {j + 1} (limit {kin.v_max[j]:.2f}): "
            "raise 'trajectory.duration_s' or narrow the azimuth range"
        )
    return traj


def _cubic_spline():
    from scipy.interpolate import CubicSpline  # imported on first use: 0.3 s of scipy

    return CubicSpline
