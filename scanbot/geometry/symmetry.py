"""Object symmetries as transforms of the model frame onto itself (T_obj_obj'), and the
symmetry-aware comparisons built on them."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from scanbot.geometry.se3 import make_T, rotation_distance, so3_exp

CONTINUOUS_STEPS = 360  # samples of a continuous symmetry (1 degree)


def symmetry_transforms(
    discrete: Sequence[np.ndarray], continuous: Sequence[tuple[np.ndarray, np.ndarray]]
) -> list[np.ndarray]:
    """Identity plus every discrete symmetry (4x4, metres), and each continuous one (unit axis,
    offset of a point on the axis, metres) sampled at 1 degree and combined with the discrete
    ones."""
    discrete = [np.eye(4), *[np.asarray(S) for S in discrete]]
    if not continuous:
        return discrete
    out = []
    for axis, offset in continuous:
        for angle in np.linspace(0.0, 2 * np.pi, CONTINUOUS_STEPS, endpoint=False):
            R = so3_exp(axis * angle)
            C = make_T(R, offset - R @ offset)  # rotation about the axis through ``offset``
            out.extend(C @ S for S in discrete)
    return out


def symmetric_rotation_distance(Ra: np.ndarray, Rb: np.ndarray, symmetries: list[np.ndarray]) -> float:
    """Eq. (3) between Ra and the nearest symmetric equivalent of Rb (rad)."""
    return min(rotation_distance(Ra, Rb @ S[:3, :3]) for S in symmetries)


def align_to_symmetric(T_ref: np.ndarray, T: np.ndarray, symmetries: list[np.ndarray]) -> np.ndarray:
    """T @ S for the symmetry S that brings T's rotation nearest T_ref's."""
    return min((T @ S for S in symmetries), key=lambda C: rotation_distance(T_ref[:3, :3], C[:3, :3]))
