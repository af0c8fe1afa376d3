"""Pinocchio forward and inverse kinematics of the UR5, on the same URDF the simulator loads."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pinocchio as pin

from scanbot.errors import IKError
from scanbot.geometry.se3 import rotation_angle
from scanbot.robot_description import BASE_LINK, JOINT_NAMES, TOOL_LINK, urdf_text_for_simulation


class UR5Kinematics:
    """FK ``T_base_tool(q)`` and damped-least-squares IK. q: joint angles in rad, shape (6,),
    in JOINT_NAMES order."""

    def __init__(self) -> None:
        self.model = pin.buildModelFromXML(urdf_text_for_simulation())
        self.data = self.model.createData()
        names = [self.model.names[i] for i in range(1, self.model.njoints)]
        if tuple(names) != JOINT_NAMES:
            raise RuntimeError(f"unexpected UR5 joint order {names}")
        self.tool_id = self.model.getFrameId(TOOL_LINK)
        self.base_id = self.model.getFrameId(BASE_LINK)
        self.q_lower = self.model.lowerPositionLimit.copy()
        self.q_upper = self.model.upperPositionLimit.copy()
        self.v_max = self.model.velocityLimit.copy()

    def _frame(self, q: np.ndarray, frame_id: int) -> np.ndarray:
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        pin.updateFramePlacements(self.model, self.data)
        return self.data.oMf[frame_id].homogeneous.copy()

    def fk(self, q: np.ndarray) -> np.ndarray:
        """T_base_tool, shape (4, 4): pose of ``tool0`` in ``base_link`` at joint angles q."""
        T_world_base = self._frame(q, self.base_id)  # identity for this URDF; kept for rigour
        T_world_tool = self.data.oMf[self.tool_id].homogeneous
        return np.linalg.solve(T_world_base, T_world_tool)

    def ik(
        self,
        T_base_tool: np.ndarray,
        q_seed: np.ndarray,
        *,
        tol_m: float = 1e-6,
        tol_rad: float = 1e-6,
        max_iters: int = 300,
        damping: float = 1e-4,
    ) -> np.ndarray:
        """Joint angles q, shape (6,), that put tool0 at T_base_tool, starting from q_seed.

        Damped least squares on the local SE(3) error, clamped to the joint limits. Raises
        IKError when the pose is not reached within tol_m / tol_rad.
        """
        target = pin.SE3(T_base_tool[:3, :3].copy(), T_base_tool[:3, 3].copy())
        q = np.asarray(q_seed, dtype=float).copy()
        for _ in range(max_iters):
            pin.forwardKinematics(self.model, self.data, q)
            pin.updateFramePlacements(self.model, self.data)
            current = self.data.oMf[self.tool_id]
            err = pin.log6(current.actInv(target)).vector  # twist in the tool frame
            if np.linalg.norm(err[:3]) < tol_m and np.linalg.norm(err[3:]) < tol_rad:
                return q
            J = pin.computeFrameJacobian(self.model, self.data, q, self.tool_id, pin.LOCAL)
            dq = J.T @ np.linalg.solve(J @ J.T + damping * np.eye(6), err)
            step = np.linalg.norm(dq)
            if step > 0.5:
                dq *= 0.5 / step
            q = np.clip(pin.integrate(self.model, q, dq), self.q_lower, self.q_upper)
        T = self.fk(q)
        pos_err = np.linalg.norm(T[:3, 3] - T_base_tool[:3, 3])
        rot_err = rotation_angle(T[:3, :3].T @ T_base_tool[:3, :3])
        raise IKError(
            f"view pose at {np.round(T_base_tool[:3, 3], 3).tolist()} m is out of the UR5's reach "
            f"(best IK residual {pos_err * 1000:.1f} mm / {np.degrees(rot_err):.2f} deg): reduce "
            "'trajectory.standoff_m', raise 'trajectory.elevation_deg', narrow the azimuth range, "
            "or move the object closer to the robot"
        )


@lru_cache(maxsize=1)
def ur5() -> UR5Kinematics:
    """Shared instance (the Pinocchio model is read once per process)."""
    return UR5Kinematics()
