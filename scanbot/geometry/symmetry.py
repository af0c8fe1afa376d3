"""Object symmetries as transforms of the model frame onto itself (T_obj_obj'), and the
symmetry-aware comparisons built on them."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from scanbot.geometry.se3 import make_T, rotation_distances, so3_exp

# BOP's discretization of continuous symmetries (bop_toolkit_lib.misc.get_symmetry_transformations,
# max_sym_disc_step of the BOP19 evaluation): the farthest vertex travels at most this fraction of
# the diameter between consecutive rotations, ceil(pi / step) rotations per turn (315).
MAX_SYM_DISC_STEP = 0.01


def continuous_steps(max_sym_disc_step: float = MAX_SYM_DISC_STEP) -> int:
    return int(np.ceil(np.pi / max_sym_disc_step))


def symmetry_transforms(
    discrete: Sequence[np.ndarray],
    continuous: Sequence[tuple[np.ndarray, np.ndarray]],
    *,
    max_sym_disc_step: float = MAX_SYM_DISC_STEP,
) -> list[np.ndarray]:
    """Every symmetry of a model, as the BOP toolkit builds them: the identity and the discrete
    ones (4x4, metres), each composed with every discretized rotation of every continuous one
    (unit axis, offset of a point on the axis, metres): C @ D, discrete outer, continuous inner."""
    disc = [np.eye(4), *[np.asarray(S, float) for S in discrete]]
    cont = []
    for axis, offset in continuous:
        n = continuous_steps(max_sym_disc_step)
        step = 2.0 * np.pi / n
        for i in range(n):
            R = so3_exp(np.asarray(axis, float) * (i * step))
            cont.append(make_T(R, offset - R @ offset))  # rotation about the axis through ``offset``
    if not cont:
        return disc
    return [C @ D for D in disc for C in cont]


def _stack(symmetries: list[np.ndarray]) -> np.ndarray:
    return np.asarray(symmetries, float).reshape(-1, 4, 4)


def symmetric_rotation_distance(Ra: np.ndarray, Rb: np.ndarray, symmetries: list[np.ndarray]) -> float:
    """Eq. (3) between Ra and the nearest symmetric equivalent of Rb (rad)."""
    return float(rotation_distances(Ra, Rb @ _stack(symmetries)[:, :3, :3]).min())


def align_to_symmetric(T_ref: np.ndarray, T: np.ndarray, symmetries: list[np.ndarray]) -> np.ndarray:
    """T @ S for the symmetry S that brings T's rotation nearest T_ref's (the first, on ties)."""
    candidates = T @ _stack(symmetries)
    return candidates[int(np.argmin(rotation_distances(T_ref[:3, :3], candidates[:, :3, :3])))]
