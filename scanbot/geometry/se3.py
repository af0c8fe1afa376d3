"""SE(3) / SO(3) tools: construction, inverse, log/exp, and the paper's distances.

Transforms are 4x4 float64 arrays named ``T_a_b`` (pose of frame b in frame a, ``p_a = T_a_b @ p_b``).
Quaternions stay out of the core: ``quat_wxyz_from_R`` at the bottom is the MuJoCo boundary
(Rerun takes rotation matrices).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

_EPS = 1e-12


def _fast_conversions_agree() -> bool:
    """Whether scipy's compiled rotation conversions (a private module, _rotation_cy with
    ``assume_valid`` in scipy 1.17) exist here and give Rotation's numbers on a sample, so that
    another scipy falls back to Rotation rather than to other numbers."""
    try:
        from scipy.spatial.transform import _rotation_cy as cy

        w = np.array([[0.3, -1.2, 2.0], [1e-5, 2e-5, -1e-5], [0.0, 0.0, 3.1415926]])
        R = Rotation.from_rotvec(w).as_matrix()
        return bool(
            np.array_equal(np.asarray(cy.as_matrix(cy.from_rotvec(w))), R)
            and np.array_equal(
                np.asarray(cy.as_rotvec(cy.from_matrix(R, assume_valid=True))),
                Rotation.from_matrix(R).as_rotvec(),
            )
        )
    except (ImportError, AttributeError, TypeError, ValueError):
        return False


# scipy's compiled conversions without Rotation's array-API wrapping (~30 us a call), where they
# agree with it; else Rotation itself, the same numbers a little slower
_FAST = _fast_conversions_agree()
if _FAST:
    from scipy.spatial.transform import _rotation_cy as _scipy_rotation
_EYE = np.eye(3)


def _rotvecs(R: np.ndarray) -> np.ndarray:
    """Rotation.from_matrix(R).as_rotvec() of (N, 3, 3) rotations, bit for bit. Rotation checks
    each matrix (determinant > 0, Gramian within np.isclose of I) and orthogonalises one that
    fails by SVD; where every one passes the same check here, its compiled conversion runs
    without repeating it, else Rotation does all."""
    if _FAST and len(R):
        G = R @ np.transpose(R, (0, 2, 1))  # as Rotation forms it; isclose(G, I, atol=1e-12):
        orthogonal = bool(np.all(np.abs(G - _EYE) <= 1e-12 + 1e-5 * _EYE))
        # the sign of a determinant within 1e-5 of +-1, by cofactors
        a = R.reshape(-1, 9).T
        det = (
            a[0] * (a[4] * a[8] - a[5] * a[7])
            - a[1] * (a[3] * a[8] - a[5] * a[6])
            + a[2] * (a[3] * a[7] - a[4] * a[6])
        )
        if orthogonal and bool(np.all(det > 0)):
            return np.asarray(_scipy_rotation.as_rotvec(_scipy_rotation.from_matrix(R, assume_valid=True)))
    return Rotation.from_matrix(R).as_rotvec()


def _matrices(w: np.ndarray) -> np.ndarray:
    """Rotation.from_rotvec(w).as_matrix() of (N, 3) rotation vectors, bit for bit."""
    if _FAST and len(w):
        return np.asarray(_scipy_rotation.as_matrix(_scipy_rotation.from_rotvec(w)))
    return Rotation.from_rotvec(w).as_matrix()


def make_T(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Build a transform from R, shape (3, 3), and t, shape (3,). Returns shape (4, 4) float64."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def inv_T(T_a_b: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform: T_a_b, shape (4, 4) -> T_b_a, shape (4, 4)."""
    R = T_a_b[:3, :3]
    return make_T(R.T, -R.T @ T_a_b[:3, 3])


def transform_points(T_a_b: np.ndarray, points_b: np.ndarray) -> np.ndarray:
    """Map points, shape (N, 3), from frame b to frame a."""
    return points_b @ T_a_b[:3, :3].T + T_a_b[:3, 3]


def rpy_to_R(rpy_rad: np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed axes X, then Y, then Z): R = Rz(yaw) Ry(pitch) Rx(roll)."""
    return Rotation.from_euler("xyz", rpy_rad).as_matrix()


def so3_exp(w: np.ndarray) -> np.ndarray:
    """Rodrigues: rotation vector w (axis * angle, rad), shape (3,) -> R, shape (3, 3)."""
    return _matrices(np.asarray(w, float).reshape(1, 3))[0]


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector of R (angle in [0, pi]); robust near 0 and pi, unlike the raw eq. (4)."""
    return _rotvecs(np.asarray(R, float).reshape(1, 3, 3))[0]


def so3_exp_batch(w: np.ndarray) -> np.ndarray:
    """so3_exp of each row: rotation vectors, shape (N, 3) -> rotations, shape (N, 3, 3); equal
    to so3_exp row by row, bit for bit."""
    return _matrices(np.asarray(w, float).reshape(-1, 3))


def so3_log_batch(R: np.ndarray) -> np.ndarray:
    """so3_log of each matrix: shape (N, 3, 3) -> (N, 3); equal to so3_log one by one."""
    return _rotvecs(np.asarray(R, float).reshape(-1, 3, 3))


def norms(V: np.ndarray) -> np.ndarray:
    """Euclidean norm of each row, shape (N, 3) -> (N,), equal to np.linalg.norm of each row (a
    dot product per row, as norm computes it for one vector)."""
    V = np.asarray(V, float)
    return np.sqrt((V[:, None, :] @ V[:, :, None])[:, 0, 0])


def rotation_distances(R1: np.ndarray, R2: np.ndarray) -> np.ndarray:
    """Eq. (3) between R1, shape (3, 3), and each of R2, shape (N, 3, 3): shape (N,), equal to
    rotation_distance one by one."""
    return norms(so3_log_batch(R1.T @ np.asarray(R2, float)))


def rotation_angle(R: np.ndarray) -> float:
    """theta(R) of eq. (5), in rad, computed stably from the rotation vector."""
    return float(np.linalg.norm(so3_log(R)))


def translation_distance(t1: np.ndarray, t2: np.ndarray) -> float:
    """Eq. (1): Euclidean distance between two translations (metres)."""
    return float(np.linalg.norm(np.asarray(t1) - np.asarray(t2)))


def rotation_distance(R1: np.ndarray, R2: np.ndarray) -> float:
    """Eq. (3): Riemannian distance (1/sqrt 2) ||log(R1^T R2)||_F, which equals the angle in rad."""
    return rotation_angle(R1.T @ R2)


def project_to_so3(M: np.ndarray) -> np.ndarray:
    """The rotation nearest a 3x3 matrix in the Frobenius norm (SVD; a reflection is turned into
    the nearest proper rotation). Used for averaged rotations."""
    U, _, Vt = np.linalg.svd(M)
    return U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = (0.0, 0.0, 1.0)) -> np.ndarray:
    """Camera pose T_world_cam (OpenCV axes: z toward target, x right, y down) at ``eye``.

    Raises ValueError when the viewing direction is parallel to ``up`` (the roll is undefined).
    """
    eye = np.asarray(eye, dtype=float)
    z = np.asarray(target, dtype=float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=float))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: viewing direction is parallel to the up vector")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return make_T(np.column_stack([x, y, z]), eye)


def quat_wxyz_from_R(R: np.ndarray) -> np.ndarray:
    """MuJoCo boundary: R, shape (3, 3) -> unit quaternion (w, x, y, z)."""
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z])


def R_from_quat_wxyz(q_wxyz: np.ndarray) -> np.ndarray:
    """ROS / MuJoCo boundary: quaternion (w, x, y, z), normalised here -> R, shape (3, 3)."""
    w, x, y, z = np.asarray(q_wxyz, float)
    return Rotation.from_quat([x, y, z, w]).as_matrix()
