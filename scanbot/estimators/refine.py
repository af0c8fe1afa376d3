"""ICP refinement of a coarse pose: the observed cloud aligned to the model, point-to-plane.

The observation is the source, because every observed point has a counterpart on the model while
most model points are unseen in a partial view. Correspondences are found in a 6D space of
position and scaled normal (x, NORMAL_WEIGHT_M * n), and kept only when the normals agree within
``max_normal_angle_deg``: the PVC models are hollow, and by position alone a scene surface
starting a centimetre off locks onto the inner bore instead of the outer wall. Of those, the best ``inlier_ratio`` are kept (trimming), and a
Tukey weight makes the step robust to the rest. The linearized point-to-plane step is a 6x6
solve, so one ICP costs a few milliseconds.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from scanbot.config import IcpSpec
from scanbot.estimators.base import ModelCloud
from scanbot.estimators.hypotheses import (
    AMBIGUOUS_MARGIN,
    Refined,
    Selection,
    distinct_poses,
    evidence_report,
    quick_tie_margin,
    settle_ties,
)
from scanbot.geometry.se3 import inv_T, make_T, so3_exp
from scanbot.geometry.symmetry import near_symmetries
from scanbot.perception.freespace import FreeSpace

_TREES: dict[int, tuple[ModelCloud, cKDTree]] = {}
MAX_STEP_RAD = np.radians(10.0)
NORMAL_WEIGHT_M = 0.02  # a normal 60 degrees off counts like 2 cm of distance
# fitness a near-symmetric turn must gain over the winner (the carton's: 0.019)
RESEED_MIN_GAIN = AMBIGUOUS_MARGIN
# The model's 6D tree: ICP's queries of a wrong candidate lie ~15 mm off the surface in 6D (its
# normals disagree), where a search visits many leaves; large leaves split at the sliding
# midpoint answer the run's query mix a third faster than scipy's defaults (leafsize 16, median
# splits, compacted), with the same nearest neighbours (scripts/bench/bench_icp_tree.py)
TREE_OPTIONS = {"leafsize": 64, "balanced_tree": False, "compact_nodes": False}


def _tree(model: ModelCloud) -> cKDTree:
    """KD-tree of the model's (point, weighted normal) pairs, built once per ModelCloud."""
    entry = _TREES.get(id(model))
    if entry is None or entry[0] is not model:
        entry = _TREES[id(model)] = (
            model,
            cKDTree(np.hstack([model.points, NORMAL_WEIGHT_M * model.normals]), **TREE_OPTIONS),
        )
    return entry[1]


def median_of_sorted(x: np.ndarray) -> float:
    """np.median of an ascending array, bit for bit, without its partition: the middle value,
    or the mean of the middle two."""
    mid = len(x) // 2
    return x[mid] if len(x) % 2 else (x[mid - 1] + x[mid]) / 2


def refine_pose(
    T_base_obj: np.ndarray,
    points_base: np.ndarray,
    normals_base: np.ndarray,
    model: ModelCloud,
    *,
    max_correspondence_m: float | tuple[float, ...],
    iterations: int,
    max_points: int,
    inlier_ratio: float,
    max_normal_angle_deg: float,
    tol_m: float = 1e-5,
    tol_rad: float = 1e-4,
) -> tuple[np.ndarray, float, float]:
    """Refined T_base_obj, the fitness (share of observed points with a compatible model point
    within the last correspondence distance) and the RMS point-to-plane residual of the kept
    correspondences (m). A tuple of distances runs coarse-to-fine passes."""
    if len(points_base) > max_points:  # even subsample: the cost grows with the source size
        pick = np.linspace(0, len(points_base) - 1, max_points).astype(int)
        points_base, normals_base = points_base[pick], normals_base[pick]
    tree = _tree(model)
    cos_max = np.cos(np.radians(max_normal_angle_deg))
    T = inv_T(T_base_obj)  # T_obj_base: moves observed points into the model frame
    distances = max_correspondence_m if isinstance(max_correspondence_m, tuple) else (max_correspondence_m,)
    fitness, r_last = 0.0, None
    query = np.empty((len(points_base), 6))  # (position, weighted normal) of each observed point
    for distance in distances:
        max_step_m = distance  # a step never jumps farther than the correspondences reach
        for _ in range(iterations):
            p = points_base @ T[:3, :3].T + T[:3, 3]
            n_src = normals_base @ T[:3, :3].T
            query[:, :3] = p
            np.multiply(NORMAL_WEIGHT_M, n_src, out=query[:, 3:])
            # in 6D, a kept match lies within the reach and within max_normal_angle_deg of normal
            bound = np.hypot(distance, NORMAL_WEIGHT_M * np.sqrt(2 - 2 * cos_max))
            d6, idx = tree.query(query, distance_upper_bound=bound)
            # the nearest in 6D counts if it lies within reach and its normal agrees
            rows = np.nonzero(np.isfinite(d6))[0]
            q = model.points[idx[rows]]
            near = np.linalg.norm(q - p[rows], axis=-1) < distance
            rows, q = rows[near], q[near]
            n = model.normals[idx[rows]]
            agree = (n * n_src[rows]).sum(-1) > cos_max
            if agree.sum() < 6:
                break
            rows, q, n = rows[agree], q[agree], n[agree]
            src = p[rows]
            r = ((src - q) * n).sum(1)
            keep = np.argsort(np.abs(r))[: max(6, int(inlier_ratio * len(r)))]
            src, n, r = src[keep], n[keep], r[keep]
            abs_r = np.abs(r)  # sorted now
            c = 4.685 * max(median_of_sorted(abs_r) / 0.6745, 1e-5)  # Tukey biweight, robust scale
            w = np.where(abs_r < c, (1 - (r / c) ** 2) ** 2, 0.0)
            A = np.empty((len(r), 6))  # (src x n, n), the cross product as np.cross computes it
            A[:, 0] = src[:, 1] * n[:, 2] - src[:, 2] * n[:, 1]
            A[:, 1] = src[:, 2] * n[:, 0] - src[:, 0] * n[:, 2]
            A[:, 2] = src[:, 0] * n[:, 1] - src[:, 1] * n[:, 0]
            A[:, 3:] = n
            Aw_T = (A * w[:, None]).T
            H = Aw_T @ A
            # damping: a flat or cylindrical patch leaves directions unconstrained; keep them still
            H += (1e-6 * np.trace(H) + 1e-12) * np.eye(6)
            x = -np.linalg.solve(H, Aw_T @ r)
            scale = min(
                1.0,
                max_step_m / max(np.linalg.norm(x[3:]), 1e-12),
                MAX_STEP_RAD / max(np.linalg.norm(x[:3]), 1e-12),
            )
            x *= scale
            step = make_T(so3_exp(x[:3]), x[3:])
            T = step @ T
            fitness, r_last = len(rows) / len(points_base), r
            if np.linalg.norm(x[3:]) < tol_m and np.linalg.norm(x[:3]) < tol_rad:
                break
    rmse = np.inf if r_last is None else float(np.sqrt(np.mean(r_last**2)))
    return inv_T(T), float(fitness), rmse


_NEAR: dict[tuple[int, float], tuple[ModelCloud, list[np.ndarray]]] = {}


def model_near_symmetries(model: ModelCloud, threshold: float) -> list[np.ndarray]:
    """The model's near-symmetries (scanbot.geometry.symmetry.near_symmetries), once per model."""
    key = (id(model), threshold)
    entry = _NEAR.get(key)
    if entry is None or entry[0] is not model:
        entry = _NEAR[key] = (model, near_symmetries(model.points, threshold))
    return entry[1]


def select_on_cloud(candidates: list[np.ndarray], cloud, model: ModelCloud, icp: IcpSpec) -> Selection:
    """select_and_polish on an object cloud with its depth images, settling ties by contest on a
    fused cloud of several views, not on one view's: the per-view estimates feed the fusion
    strategies, and contesting them moved the particle filter's translation median on the
    profile by 17 % (0.76 -> 0.89 mm over 20 trials) with no success gained; the fused views are
    where a neighbour hides the surface from some cameras and not from others."""
    return select_and_polish(
        candidates,
        cloud.points_base,
        cloud.normals_base,
        model,
        icp,
        free_space=cloud.free_space,
        settle=len(cloud.frames) > 1,
    )


def select_and_polish(
    candidates: list[np.ndarray],
    points_base: np.ndarray,
    normals_base: np.ndarray,
    model: ModelCloud,
    icp: IcpSpec,
    *,
    good_fitness: float | None = None,
    free_space: FreeSpace | None = None,
    settle: bool = False,
) -> Selection:
    """Refine each candidate with a quick coarse-to-fine ICP on ``icp.quick_points`` points, rank
    them by fitness less (with ``free_space``, the cloud's depth images) the share of their seen
    side the images saw through, then by residual, and polish the winner with a fine ICP on up
    to ``icp.fine_points``. Both shares count alike: a junction box turned a quarter fits every
    point (1.000) but 1 % of it is seen through; the right pose fits 0.998 and 0.01 %. With
    ``good_fitness``, stop trying candidates once one fits that well. A model with
    near-symmetries (nearly equal principal axes) has the winner tried again turned by each of
    them. With ``settle`` (and ``free_space``), a tie between distinct poses is contested on the
    surface they disagree on (hypotheses.settle_ties). Returns the refined candidates, best
    first, and the evidence of every pose it judged (``Selection.evidence``)."""
    d = model.info.diameter_m
    common = {"inlier_ratio": icp.inlier_ratio, "max_normal_angle_deg": icp.max_normal_angle_deg}

    def quick_icp(
        T: np.ndarray, fractions: tuple[float, ...] = icp.coarse_fractions
    ) -> tuple[np.ndarray, float, float]:
        return refine_pose(
            T,
            points_base,
            normals_base,
            model,
            max_correspondence_m=tuple(f * d for f in fractions),
            max_points=icp.quick_points,
            iterations=icp.quick_iterations,
            **common,
        )

    def fine_icp(T: np.ndarray) -> tuple[np.ndarray, float, float]:
        return refine_pose(
            T,
            points_base,
            normals_base,
            model,
            max_correspondence_m=icp.fine_fraction * d,
            max_points=icp.fine_points,
            iterations=icp.fine_iterations,
            **common,
        )

    seen_through: dict[int, float] = {}  # by id of the pose: every Refined stays alive in here

    def violation(r: Refined) -> float:
        """Free space breaks fitness ties (0 without depth images)."""
        if free_space is None:
            return 0.0
        key = id(r.T_base_obj)
        if key not in seen_through:
            seen_through[key] = free_space.violation(r.T_base_obj, model.points, model.normals)
        return seen_through[key]

    def rank(r: Refined) -> tuple[float, float]:
        return (-round(r.fitness - violation(r), 3), r.rmse_m)

    quick = []
    for T in candidates:
        quick.append(Refined(*quick_icp(T), T))
        if good_fitness is not None and quick[-1].fitness >= good_fitness:
            break
    order = sorted(range(len(quick)), key=lambda i: rank(quick[i]))  # stable: as quick.sort(key=rank)
    judged = [("quick", f"candidate {i + 1}", quick[i]) for i in order]
    quick = [quick[i] for i in order]
    best = Refined(*fine_icp(quick[0].T_base_obj), quick[0].T_base_obj_coarse)
    judged.append(("fine", f"candidate {order[0] + 1}", best))
    near = model_near_symmetries(model, icp.reseed_ratio_threshold)
    if near:
        # a box with nearly equal sides fits nearly as well turned a quarter, and ICP does not
        # leave such a minimum: each turn of the winner is refined too (it starts close: the
        # last, shortest reach only), and each distinct pose they reach finely (200 points
        # cannot tell them apart: fitness 0.974 against 0.993 on 2000), and the best fit wins
        start, reach = best.T_base_obj_coarse, icp.coarse_fractions[-1:]
        turned = sorted(
            (Refined(*quick_icp(best.T_base_obj @ S, reach), start, True) for S in near), key=rank
        )
        distinct = distinct_poses([r.T_base_obj for r in turned], model)
        polished = [Refined(*fine_icp(turned[i].T_base_obj), start, True) for i in distinct]
        judged += [("fine", f"candidate {order[0] + 1} turned", r) for r in polished]
        better = min(polished, key=rank)
        # a fitness tie is no evidence (the junction box's square shell fits turned a quarter as
        # well, 1.000 both ways): without depth images to break it, a turn wins only by fitting
        # RESEED_MIN_GAIN more of the points; with them, the rank with free space decides
        if (
            (rank(better) < rank(best))
            if free_space is not None
            else (better.fitness >= best.fitness + RESEED_MIN_GAIN)
        ):
            best = better
    contests, accounted = {}, frozenset()
    if settle and free_space is not None:  # a tie between distinct poses: the surface they disagree on
        best, contests, accounted = settle_ties(
            best,
            judged,
            lambda r: r.fitness - violation(r),
            lambda r: Refined(*fine_icp(r.T_base_obj), r.T_base_obj_coarse, r.turned),
            free_space,
            model,
            quick_tie_margin(icp.quick_points),
        )
    score = {id(r): r.fitness - violation(r) for _, _, r in judged}
    seen = {id(r): violation(r) if free_space is not None else None for _, _, r in judged}
    report = evidence_report(
        judged, best, score, seen, model, quick_tie_margin(icp.quick_points), contests, accounted
    )
    return Selection([best, *quick[1:]], report)


def icp_constraints(points_base: np.ndarray, normals_base: np.ndarray) -> dict:
    """How well point-to-plane ICP is constrained by a cloud: the eigen-decomposition of the
    normal matrix sum n n^T (translation) and of sum (r x n)(r x n)^T / L^2 (rotation about the
    centroid, r the lever arm, L its RMS length so both are unitless). A ratio of the smallest to
    the largest eigenvalue near 0 means ICP cannot see motion along (about) that direction: a plane
    slides within itself, a cylinder or an extrusion along its axis, a surface of revolution turns
    about it. Directions are unit vectors in the base frame."""
    n = np.asarray(normals_base, float)
    r = np.asarray(points_base, float) - np.mean(points_base, axis=0)
    lever = np.sqrt(np.mean((r**2).sum(1))) or 1.0
    report = {}
    for key, rows in (("translation", n), ("rotation", np.cross(r, n) / lever)):
        eigval, eigvec = np.linalg.eigh(rows.T @ rows / len(rows))
        report[key] = {
            "eigenvalue_ratio": float(eigval[0] / max(eigval[-1], 1e-300)),
            "weakest_direction_base": [float(x) for x in eigvec[:, 0]],
        }
    return report


def free_space_violation(cloud, T_base_obj: np.ndarray, model: ModelCloud) -> float | None:
    """The share of the model's seen side that the cloud's depth images saw through at this pose
    (scanbot.perception.freespace), or None for a cloud without depth images."""
    if cloud.free_space is None:
        return None
    return cloud.free_space.violation(T_base_obj, model.points, model.normals)
