"""se3 helpers against closed forms: URDF roll-pitch-yaw composed by hand, and the rotation
nearest a matrix."""

import numpy as np

from scanbot.geometry.se3 import project_to_so3, rpy_to_R


def _about(axis: int, angle: float) -> np.ndarray:
    """The right-handed rotation about x (0), y (1) or z (2), written out."""
    c, s = np.cos(angle), np.sin(angle)
    return [
        np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    ][axis]


def test_rpy_is_urdfs_fixed_axes_x_then_y_then_z():
    roll, pitch, yaw = 0.3, -0.7, 1.9
    expected = _about(2, yaw) @ _about(1, pitch) @ _about(0, roll)
    np.testing.assert_allclose(rpy_to_R(np.array([roll, pitch, yaw])), expected, atol=1e-12)


def test_the_nearest_rotation_of_a_stretched_rotation_is_the_rotation_and_a_reflection_is_turned():
    R = rpy_to_R(np.array([0.4, 0.2, -1.1]))
    # R scaled along its own axes by positive factors: the nearest rotation is R itself
    np.testing.assert_allclose(project_to_so3(R @ np.diag([1.3, 0.8, 0.5])), R, atol=1e-12)
    # a reflection: the nearest proper rotation flips the axis of the smallest singular value
    M = R @ np.diag([1.0, 0.9, -0.2])
    P = project_to_so3(M)
    assert np.isclose(np.linalg.det(P), 1.0) and np.allclose(P.T @ P, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(P, R, atol=1e-12)


def test_look_at_refuses_a_view_along_the_up_vector_saying_why():
    import pytest

    from scanbot.geometry.se3 import look_at

    with pytest.raises(ValueError, match=r"^look_at: viewing direction is parallel to the up vector$"):
        look_at(np.array([0.0, 0.0, 1.0]), np.zeros(3))
