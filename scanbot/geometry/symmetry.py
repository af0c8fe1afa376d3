"""Object symmetries as transforms of the model frame onto itself (T_obj_obj'), and the
symmetry-aware comparisons built on them."""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np

from scanbot.geometry.se3 import make_T, norms, rotation_distances, so3_exp, so3_log_batch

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


def align_all_to_symmetric(
    R: np.ndarray, t: np.ndarray, R_ref: np.ndarray, S: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """align_to_symmetric for many poses at once: each pose (R (k, 3, 3), t (k, 3)) as T @ S for
    the symmetry S of ``S`` (s, 4, 4) whose rotation is nearest R_ref (the first, on ties)."""
    if len(S) == 1:
        return R, t
    return apply_symmetries(R, t, S[np.argmax(symmetric_traces(R, R_ref, S), axis=1)])


def symmetric_traces(R: np.ndarray, R_ref: np.ndarray, S: np.ndarray) -> np.ndarray:
    """tr(R_ref^T R S) (k, s) for every rotation of R (k, 3, 3) and symmetry of S (s, 4, 4): the
    largest is the symmetric copy nearest R_ref (the angle is arccos((tr - 1) / 2))."""
    M = (R_ref.T @ R).reshape(len(R), 9)  # tr(M S) = sum of M_jl S_lj
    return M @ np.swapaxes(S[:, :3, :3], 1, 2).reshape(len(S), 9).T


def apply_symmetries(R: np.ndarray, t: np.ndarray, picks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each pose (R (k, 3, 3), t (k, 3)) composed with its symmetry (picks (k, 4, 4)): T @ S."""
    return R @ picks[:, :3, :3], t + (R @ picks[:, :3, 3:])[:, :, 0]


def axis_exchanges(tied: Sequence[bool]) -> list[np.ndarray]:
    """The proper signed permutations P (3 x 3, det +1) of three principal axes (largest
    eigenvalue first) that only exchange axes tied by ``tied`` ([axes 1-2 tied, axes 2-3 tied]):
    the 24 rotations of the octahedral group when both are, 8 when one is, and the 4 sign cases
    alone when none is; identity first. Model axis i goes to axis perm[i]."""
    group = [0, 1 if not tied[0] else 0, 0]
    group[2] = group[1] if tied[1] else 2
    out = []
    for perm in itertools.permutations(range(3)):
        if any(group[perm[i]] != group[i] for i in range(3)):
            continue
        for signs in itertools.product((1.0, -1.0), repeat=3):
            P = np.zeros((3, 3))
            P[list(perm), [0, 1, 2]] = signs
            if np.linalg.det(P) > 0:
                out.append(P)
    return out


def principal_axes(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T 4x4: the centroid and the principal axes as a proper rotation, largest first;
    eigenvalues, largest first)."""
    mean = points.mean(axis=0)
    eigval, eigvec = np.linalg.eigh(np.cov((points - mean).T))
    order = np.argsort(eigval)[::-1]
    R = eigvec[:, order]
    if np.linalg.det(R) < 0:
        R[:, 2] = -R[:, 2]
    return make_T(R, mean), eigval[order]


def eigenvalue_ratios(eigval: np.ndarray) -> list[float]:
    """lambda_2 / lambda_1 and lambda_3 / lambda_2 of eigenvalues largest first (1 = two axes
    the cloud cannot tell apart)."""
    return [float(eigval[k + 1] / max(eigval[k], 1e-300)) for k in (0, 1)]


def tied_axes(eigval: np.ndarray, threshold: float) -> list[bool]:
    """Whether principal axes 1-2 and 2-3 have eigenvalues within ``threshold`` (ratio)."""
    return [r >= threshold for r in eigenvalue_ratios(eigval)]


def near_symmetries(points: np.ndarray, threshold: float) -> list[np.ndarray]:
    """The turns T_obj_obj' about a cloud's centroid that exchange its nearly equal principal
    axes (a box with nearly equal sides: its quarter turns), identity excluded; [] when no two
    eigenvalues are within ``threshold``."""
    T, eigval = principal_axes(points)
    tied = tied_axes(eigval, threshold)
    if not any(tied):
        return []
    R = T[:3, :3]
    return [
        make_T(R @ P @ R.T, T[:3, 3] - R @ P @ R.T @ T[:3, 3])
        for P in axis_exchanges(tied)
        if not np.allclose(P, np.eye(3))
    ]


def median_pose(poses: list[np.ndarray], symmetries: list[np.ndarray] | None = None) -> np.ndarray:
    """The results' median: as rotation, the medoid (the result minimising the summed eq. (3)
    distance to all others, modulo the symmetries), which stays on SO(3); component-wise median
    translation of the results turned to their equivalent nearest the medoid."""
    if not poses:
        raise ValueError("median_pose needs at least one pose")
    symmetries = symmetries or [np.eye(4)]
    sym = _stack(symmetries)[:, :3, :3]
    R = np.asarray([T[:3, :3] for T in poses], float)
    n = len(R)
    RS = R[:, None] @ sym[None]  # (n, K, 3, 3): every result turned by every symmetry
    # per pair, the symmetry with the largest trace of Ra^T Rb S is the nearest (the angle falls
    # as the trace grows); its eq. (3) distance is then taken exactly, from the rotation vector
    nearest = np.einsum("aij,bkij->abk", R, RS).argmax(axis=2)
    pair = np.swapaxes(R, 1, 2)[:, None] @ RS[np.arange(n)[None, :], nearest]
    dist = norms(so3_log_batch(pair.reshape(-1, 3, 3))).reshape(n, n)
    medoid = poses[int(np.argmin(dist.sum(axis=1)))]
    aligned = [align_to_symmetric(medoid, T, symmetries) for T in poses]
    return make_T(medoid[:3, :3], np.median(np.array([T[:3, 3] for T in aligned]), axis=0))
