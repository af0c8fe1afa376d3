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


def _rotation_cases(rng: np.random.Generator) -> list[np.ndarray]:
    """Rotations of every kind the conversions branch on: random, tiny angles (the Taylor
    series), angles within 1e-6 of pi, products of rotations, and a transposed (strided) view."""
    from scipy.spatial.transform import Rotation

    axes = rng.normal(size=(40, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    R = Rotation.random(40, rng=rng).as_matrix()
    return [
        R,
        Rotation.from_rotvec(axes * rng.uniform(0, 1e-3, (40, 1))).as_matrix(),
        Rotation.from_rotvec(axes * (np.pi - rng.uniform(0, 1e-6, (40, 1)))).as_matrix(),
        R @ R[::-1] @ R,
        np.swapaxes(R, 1, 2),
        R[:1],
    ]


def test_log_and_exp_equal_scipys_rotation_bit_for_bit():
    # se3 calls scipy's compiled conversions directly where Rotation's own checks would pass:
    # results must be those of Rotation, or every cached figure and golden value would move
    from scipy.spatial.transform import Rotation

    from scanbot.geometry.se3 import so3_exp, so3_exp_batch, so3_log, so3_log_batch

    rng = np.random.default_rng(3)
    for R in _rotation_cases(rng):
        assert np.array_equal(so3_log_batch(R), Rotation.from_matrix(R).as_rotvec())
        assert np.array_equal(so3_log(R[0]), Rotation.from_matrix(R[0]).as_rotvec())
        w = Rotation.from_matrix(R).as_rotvec()
        assert np.array_equal(so3_exp_batch(w), Rotation.from_rotvec(w).as_matrix())
        assert np.array_equal(so3_exp(w[0]), Rotation.from_rotvec(w[0]).as_matrix())


def test_log_of_a_matrix_off_orthogonal_takes_rotations_svd_path_and_a_reflection_is_refused():
    import pytest
    from scipy.spatial.transform import Rotation

    from scanbot.geometry.se3 import so3_log, so3_log_batch

    rng = np.random.default_rng(4)
    R = Rotation.random(10, rng=rng).as_matrix()
    # 1e-9 off: past np.isclose(G, I, atol=1e-12) for the first matrix only, so Rotation
    # orthogonalises it by SVD; the others pass, and the batch must still equal Rotation's
    R[0] += 1e-9 * rng.normal(size=(3, 3))
    assert np.array_equal(so3_log_batch(R), Rotation.from_matrix(R).as_rotvec())
    with pytest.raises(ValueError, match="Non-positive determinant"):
        so3_log(np.diag([1.0, 1.0, -1.0]))
    assert so3_log_batch(np.zeros((0, 3, 3))).shape == (0, 3)
