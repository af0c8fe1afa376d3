"""Point Pair Features (Drost, Ulrich, Navab, Ilic, "Model globally, match locally", CVPR 2010),
vectorized with numpy, refined by ICP.

Feature of an oriented pair: F = (||d||, angle(n1, d), angle(n2, d), angle(n1, n2)), quantized
with a distance step of ``sampling_fraction`` x the model diameter and ``angle_bins`` over
[0, pi]. The model's global table maps each quantized feature to (model reference point, alpha_m),
alpha being the angle of the second point about the reference normal once the reference point
sits at the origin with its normal along x. At match time every scene reference point votes over
(model point, alpha = alpha_s - alpha_m); each peak is a pose; poses are clustered and averaged,
and the best clusters are refined by ICP.

Normals are oriented as the paper does it (its Fig. 3): away from the cloud's mean, for the model
and the scene alike, so that corresponding normals agree.

The table is cached on disk, keyed by the model file's hash and the parameters it depends on.
Parameters: the scenario's ``estimators.ppf`` (scanbot.config.PPFSpec).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scanbot.config import PPFSpec
from scanbot.estimators.base import Estimate, Estimator, ModelCloud, register
from scanbot.estimators.refine import free_space_violation, icp_constraints, select_on_cloud
from scanbot.geometry.se3 import make_T, norms, project_to_so3, rotation_distances
from scanbot.io import atomic_path, cache_dir, digest
from scanbot.lazy import lazy_module
from scanbot.perception.views import ObjectCloud
from scanbot.progress import shown_path, status

o3d = lazy_module("open3d")  # imported on first use

TWO_PI = 2 * np.pi
TABLE_FORMAT = "ppf/2"


def orient_from_mean(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Flip each normal to point away from the cloud's mean (the paper's reference point)."""
    out = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    flip = ((points - points.mean(axis=0)) * out).sum(axis=1) < 0
    out[flip] *= -1
    return out


def subsample(points: np.ndarray, normals: np.ndarray, step_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Voxel-grid subsample at ``step_m`` (normals averaged, then renormalised)."""
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    pcd.normals = o3d.utility.Vector3dVector(normals)
    pcd = pcd.voxel_down_sample(step_m)
    n = np.asarray(pcd.normals)
    return np.asarray(pcd.points).copy(), n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def _align_to_x(normals: np.ndarray) -> np.ndarray:
    """Rotations R (K, 3, 3) with R n = e_x for each unit normal (K, 3)."""
    x = np.array([1.0, 0.0, 0.0])
    axis = np.cross(normals, x)
    s = np.linalg.norm(axis, axis=1)
    c = normals @ x
    R = np.empty((len(normals), 3, 3))
    small = s < 1e-9
    k = np.where(small[:, None], 0.0, axis / np.maximum(s, 1e-12)[:, None])
    K = np.zeros((len(normals), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    R[:] = np.eye(3) + s[:, None, None] * K + (1 - c)[:, None, None] * (K @ K)
    flipped = small & (c < 0)  # n = -x: a half turn about z
    R[flipped] = np.diag([-1.0, -1.0, 1.0])
    return R


def pair_features(p1, n1, p2, n2, dist_step: float, angle_bins: int) -> tuple[np.ndarray, np.ndarray]:
    """Quantized feature keys (P,) int64 and distances (P,) of pairs given as (P, 3) arrays."""
    d = p2 - p1
    dist = np.linalg.norm(d, axis=1)
    dn = d / np.maximum(dist, 1e-12)[:, None]
    f2 = np.arccos(np.clip((n1 * dn).sum(1), -1.0, 1.0))
    f3 = np.arccos(np.clip((n2 * dn).sum(1), -1.0, 1.0))
    f4 = np.arccos(np.clip((n1 * n2).sum(1), -1.0, 1.0))
    a = angle_bins / np.pi
    q = [np.minimum((f * a).astype(np.int64), angle_bins - 1) for f in (f2, f3, f4)]
    q1 = (dist / dist_step).astype(np.int64)
    return ((q1 * angle_bins + q[0]) * angle_bins + q[1]) * angle_bins + q[2], dist


def pair_alpha(R_ref: np.ndarray, p_ref: np.ndarray, p_other: np.ndarray) -> np.ndarray:
    """Angle (P,) of p_other about the reference normal, reference aligned to the x axis."""
    u = np.einsum("pij,pj->pi", R_ref, p_other - p_ref)
    return np.arctan2(u[:, 2], u[:, 1])


@dataclass
class PPFModel:
    params: PPFSpec
    points: np.ndarray  # subsampled model points (M, 3)
    normals: np.ndarray
    R_align: np.ndarray  # (M, 3, 3)
    keys: np.ndarray  # sorted feature keys (E,)
    ref: np.ndarray  # model reference index per entry
    alpha: np.ndarray  # alpha_m per entry
    dist_step: float
    max_dist: float
    ranges: tuple | None = None  # key_ranges' lookup, built on first use (not stored)


def train(model: ModelCloud, params: PPFSpec) -> PPFModel:
    """Build the global model description (all ordered pairs of subsampled model points)."""
    step = params.sampling_fraction * model.info.diameter_m
    points, normals = subsample(model.points, model.normals, step)
    normals = orient_from_mean(points, normals)
    m = len(points)
    i, j = np.nonzero(~np.eye(m, dtype=bool))
    keys, _ = pair_features(points[i], normals[i], points[j], normals[j], step, params.angle_bins)
    R = _align_to_x(normals)
    alpha = pair_alpha(R[i], points[i], points[j])
    order = np.argsort(keys, kind="stable")
    keys, i, alpha = keys[order], i[order], alpha[order]
    # A feature shared by hundreds of pairs says little and costs a vote each: keep an evenly
    # spaced subset of at most max_entries_per_key of its entries.
    _, start, count = np.unique(keys, return_index=True, return_counts=True)
    rank = np.arange(len(keys)) - np.repeat(start, count)
    stride = np.repeat(np.maximum(1, -(-count // params.max_entries_per_key)), count)
    keep = rank % stride == 0
    return PPFModel(
        params=params,
        points=points,
        normals=normals,
        R_align=R,
        keys=keys[keep],
        ref=i[keep].astype(np.int32),
        alpha=alpha[keep].astype(np.float32),
        dist_step=step,
        max_dist=float(model.info.diameter_m),
    )


def _cache_path(model: ModelCloud, params: PPFSpec) -> tuple[Path, str]:
    # the mesh's content and the diameter the table is cut at, not the model's name: the same
    # mesh under another name (a BOP export's obj_000002) reuses the table
    key = digest(
        {
            "model": model.info.file_hash(),
            "diameter_nm": round(float(model.info.diameter_m) * 1e9),
            "table": params.table_key(),
            "format": TABLE_FORMAT,
        }
    )
    return cache_dir() / "ppf" / f"{key}.npz", key


def load_or_train(model: ModelCloud, params: PPFSpec) -> tuple[PPFModel, bool]:
    """The cached table for this model file and parameters, else a freshly trained (and stored)
    one. A stale or corrupt file is rebuilt, never used. Returns (model, came_from_cache); a
    status line says which, and where the table is."""
    path, key = _cache_path(model, params)
    name = model.info.name
    if path.is_file():
        try:
            with np.load(path) as z:
                if str(z["digest"]) == key:
                    status(f"PPF table of {name}: reused from {shown_path(path)}", once=True)
                    return PPFModel(
                        params=params,
                        points=z["points"],
                        normals=z["normals"],
                        R_align=z["R_align"],
                        keys=z["keys"],
                        ref=z["ref"],
                        alpha=z["alpha"],
                        dist_step=float(z["dist_step"]),
                        max_dist=float(z["max_dist"]),
                    ), True
        except (OSError, ValueError, KeyError):
            pass  # corrupt: rebuild below
    status(f"PPF table of {name}: training (first use of this mesh and these table parameters)")
    t0 = time.perf_counter()
    ppf = train(model, params)
    train_s = time.perf_counter() - t0
    with atomic_path(path, suffix=".npz") as tmp:
        np.savez(
            tmp,
            digest=key,
            points=ppf.points,
            normals=ppf.normals,
            R_align=ppf.R_align,
            keys=ppf.keys,
            ref=ppf.ref,
            alpha=ppf.alpha,
            dist_step=ppf.dist_step,
            max_dist=ppf.max_dist,
        )
    status(f"PPF table of {name}: trained in {train_s:.1f} s -> {shown_path(path)}")
    return ppf, False


# a dense lookup up to this many keys: two int64 arrays, at most 64 MB (the default's: 9 MB)
DENSE_KEYS_MAX = 1 << 22


def key_ranges(ppf: PPFModel, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(first entry, entry count) of each feature key in the model's sorted table, as
    ``np.searchsorted`` left and right give them (a key it lacks: count 0). A dense table over the
    key space when it is small (the default's 567,000 keys), one gather instead of two binary
    searches; else a binary search among the distinct keys."""
    if ppf.ranges is None:  # built once, assigned whole (views vote on two threads)
        distinct, start, count = np.unique(ppf.keys, return_index=True, return_counts=True)
        ranges = (distinct, start, count)
        if len(distinct) and distinct[-1] < DENSE_KEYS_MAX:
            first = np.zeros(int(distinct[-1]) + 1, np.int64)
            n = np.zeros(int(distinct[-1]) + 1, np.int64)
            first[distinct], n[distinct] = start, count
            ranges = (None, first, n)
        ppf.ranges = ranges
    distinct, start, count = ppf.ranges
    if distinct is None:
        inside = keys < len(start)
        k = np.where(inside, keys, 0)
        return start[k], np.where(inside, count[k], 0)
    at = np.minimum(np.searchsorted(distinct, keys), max(len(distinct) - 1, 0))
    hit = distinct[at] == keys if len(distinct) else np.zeros(len(keys), bool)
    return np.where(hit, start[at], 0), np.where(hit, count[at], 0)


def wrap_2pi(d: np.ndarray) -> np.ndarray:
    """d % 2 pi, bit for bit as np.remainder gives it (fmod, then + 2 pi where the signs
    differ): by hand where |d| < 2 pi (fmod returns d there), by np.remainder beyond."""
    a = d + np.where(d < 0, TWO_PI, 0.0)
    wide = np.abs(d) >= TWO_PI
    if wide.any():
        a[wide] = d[wide] % TWO_PI
    return a


def smoothed_peaks(acc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per reference (first axis) of an (R, M, A) vote accumulator, smoothed circularly along
    alpha (acc + (left + right) / 2: a vote near a bin edge belongs to both neighbours), the flat
    index of the peak over (M, A), the first of equal ones, and its smoothed votes. Computed
    doubled in integers: the halves are exact either way, so peaks and votes are those of the
    float formula."""
    smooth = 2 * acc
    smooth[:, :, 1:] += acc[:, :, :-1]
    smooth[:, :, 0] += acc[:, :, -1]
    smooth[:, :, :-1] += acc[:, :, 1:]
    smooth[:, :, -1] += acc[:, :, 0]
    best = smooth.reshape(len(acc), -1).argmax(axis=1)
    return best, smooth.reshape(len(acc), -1)[np.arange(len(acc)), best] / 2


def vote(ppf: PPFModel, points: np.ndarray, normals: np.ndarray) -> list[tuple[np.ndarray, float]]:
    """One pose per scene reference point: the peak of its (model point, alpha) accumulator."""
    params = ppf.params
    stride = params.reference_stride
    refs = np.arange(0, len(points), stride)
    R_scene = _align_to_x(normals)
    m = len(ppf.points)
    n_alpha = params.alpha_bins
    poses = []
    # references per accumulator: 125,000 bins (1 MB) stay in the cache (4 M took twice as long)
    chunk = max(1, 125_000 // max(1, m * n_alpha))
    for start in range(0, len(refs), chunk):
        r = refs[start : start + chunk]
        ri, pj = np.meshgrid(r, np.arange(len(points)), indexing="ij")
        ri, pj = ri.ravel(), pj.ravel()
        keep = ri != pj
        ri, pj = ri[keep], pj[keep]
        keys, dist = pair_features(
            points[ri], normals[ri], points[pj], normals[pj], ppf.dist_step, params.angle_bins
        )
        near = dist <= ppf.max_dist
        ri, pj, keys = ri[near], pj[near], keys[near]
        alpha_s = pair_alpha(R_scene[ri], points[ri], points[pj])
        lo, counts = key_ranges(ppf, keys)
        total = int(counts.sum())
        if total == 0:
            continue
        # entry e of pair p: lo[p] + (e - the first entry index of p)
        entry = np.repeat(lo - (np.cumsum(counts) - counts), counts) + np.arange(total)
        a = wrap_2pi(np.repeat(alpha_s, counts) - ppf.alpha[entry])
        a_bin = np.minimum((a * (n_alpha / TWO_PI)).astype(np.int64), n_alpha - 1)
        local = np.repeat((ri - r[0]) // stride * m, counts)  # ri's place in r, times m
        flat = (local + ppf.ref[entry]) * n_alpha + a_bin
        acc = np.bincount(flat, minlength=len(r) * m * n_alpha).reshape(len(r), m, n_alpha)
        best, peak_votes = smoothed_peaks(acc)
        for k, ref_idx in enumerate(r):
            mr, ab = divmod(int(best[k]), n_alpha)
            votes = float(peak_votes[k])
            if votes <= 0:
                continue
            alpha = (ab + 0.5) * TWO_PI / n_alpha
            c, s = np.cos(alpha), np.sin(alpha)
            R_x = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
            R = R_scene[ref_idx].T @ R_x @ ppf.R_align[mr]
            poses.append((make_T(R, points[ref_idx] - R @ ppf.points[mr]), votes))
    return poses


def cluster_poses(
    poses: list[tuple[np.ndarray, float]], *, translation_m: float, rotation_rad: float
) -> list[tuple[np.ndarray, float]]:
    """Greedy clustering (highest votes first); each cluster's pose is the vote-weighted mean
    (translation mean, chordal rotation mean), its score the summed votes. Best first."""
    clusters: list[list[tuple[np.ndarray, float]]] = []
    heads = np.empty((len(poses), 4, 4))  # each cluster's first pose
    for T, v in sorted(poses, key=lambda x: -x[1]):
        # the first cluster whose head is near, all heads at once (the distances equal
        # np.linalg.norm's and rotation_distance's one by one)
        H = heads[: len(clusters)]
        near = (
            (norms(H[:, :3, 3] - T[:3, 3]) < translation_m)
            & (rotation_distances(T[:3, :3], H[:, :3, :3]) < rotation_rad)
            if clusters
            else np.zeros(0, bool)
        )
        if near.any():
            clusters[int(np.argmax(near))].append((T, v))
        else:
            heads[len(clusters)] = T
            clusters.append([(T, v)])
    out = []
    for members in clusters:
        w = np.array([v for _, v in members])
        t = np.average([T[:3, 3] for T, _ in members], axis=0, weights=w)
        M = np.einsum("k,kij->ij", w, np.array([T[:3, :3] for T, _ in members]))
        out.append((make_T(project_to_so3(M), t), float(w.sum())))
    return sorted(out, key=lambda x: -x[1])


@register
class PPFEstimator(Estimator):
    name = "ppf"
    spec_class = PPFSpec
    min_points = 30

    def __init__(self, spec: PPFSpec, *, model: ModelCloud, context) -> None:
        super().__init__(spec, model=model, context=context)
        # once, shared by every view; whether it came from the cache is no result, so not reported
        self.table, _ = load_or_train(model, spec)

    def _estimate_cloud(self, cloud: ObjectCloud) -> Estimate:
        spec, model = self.spec, self.model
        ppf = self.table
        points, normals = subsample(cloud.points_base, cloud.normals_base, ppf.dist_step)
        if len(points) < 6:
            return Estimate(
                [], 0.0, f"{len(points)} points after {ppf.dist_step * 1000:.1f} mm subsampling, PPF needs 6"
            )
        normals = orient_from_mean(points, normals)
        poses = vote(ppf, points, normals)
        if not poses:
            return Estimate([], 0.0, "no scene point pair matched the model's features")
        clusters = cluster_poses(
            poses,
            translation_m=spec.cluster_translation_fraction * model.info.diameter_m,
            rotation_rad=np.radians(spec.cluster_rotation_deg),
        )
        details = {
            "model_points": len(ppf.points),
            "scene_points": len(points),
            "clusters": len(clusters),
            "top_votes": clusters[0][1],
        }
        best = clusters[: spec.refine_clusters]
        if not spec.icp.enabled:  # scores: each cluster's share of all votes
            total = sum(v for _, v in clusters)
            return Estimate([(T, v / total) for T, v in best], details=details)
        refined, evidence = select_on_cloud([T for T, _ in best], cloud, model, spec.icp)
        details["icp_constraints"] = icp_constraints(cloud.points_base, cloud.normals_base)
        details["free_space_violation"] = free_space_violation(cloud, refined[0].T_base_obj, model)
        details["icp_fitness"] = refined[0].fitness
        details["icp_rmse_mm"] = refined[0].rmse_m * 1000
        details.update(evidence)
        return Estimate(
            [(r.T_base_obj, r.fitness) for r in refined],
            details=details,
            coarse=[r.T_base_obj_coarse for r in refined],
        )
