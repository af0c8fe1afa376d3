import mujoco
import numpy as np
import pytest

from scanbot.geometry.se3 import make_T, rotation_distance
from scanbot.kinematics import ur5
from scanbot.sim.world import build_world


@pytest.fixture(scope="module")
def world(tiny):
    return build_world(tiny)


def test_pinocchio_fk_matches_mujoco_tool0(world):
    """Same URDF, two parsers: tool0 must agree to 1e-9 m / 1e-9 rad for random joint angles."""
    rng = np.random.default_rng(0)
    kin = ur5()
    data = mujoco.MjData(world.model)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 6)
        data.qpos[world.qpos_adr] = q
        mujoco.mj_kinematics(world.model, data)
        b = world.tool_body_id
        T_mj = make_T(data.xmat[b].reshape(3, 3), data.xpos[b])
        T_pin = kin.fk(q)
        assert np.linalg.norm(T_mj[:3, 3] - T_pin[:3, 3]) < 1e-9
        assert rotation_distance(T_mj[:3, :3], T_pin[:3, :3]) < 1e-9


def test_ik_recovers_a_reachable_pose():
    kin = ur5()
    q_true = np.array([0.3, -1.7, 1.6, -1.4, -1.5, 0.4])
    q = kin.ik(kin.fk(q_true), q_true + 0.15)
    T = kin.fk(q)
    assert np.linalg.norm(T[:3, 3] - kin.fk(q_true)[:3, 3]) < 1e-6
    assert rotation_distance(T[:3, :3], kin.fk(q_true)[:3, :3]) < 1e-6


def test_ik_reports_unreachable_pose():
    from scanbot.errors import IKError

    kin = ur5()
    T = make_T(np.eye(3), np.array([2.0, 0.0, 0.5]))  # 2 m away: beyond the 0.85 m reach
    with pytest.raises(IKError, match="out of the UR5's reach"):
        kin.ik(T, np.array([0.0, -1.9, 1.9, -1.6, -1.5708, 0.0]))
