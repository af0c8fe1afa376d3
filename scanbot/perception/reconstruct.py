"""Multi-view reconstruction of the object in the base frame (paper §2.1).

Per keyframe: segment the object by colour, smooth the depth with an edge-preserving bilateral
filter (as KinectFusion does: Newcombe et al., ISMAR 2011; without it the sensor noise, about as
large as the point spacing, biases ICP by millimetres), back-project with K, place in the base frame with
FK(encoders) . T_tool_cam (or the pose a BOP scene states); refine with trimmed ICP (target: the accumulated reconstruction,
source: the new frame); merge, voxel-grid filter and remove statistical outliers. Normals point
outward: each frame's are turned toward the camera that saw them and carried through the merge.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import cv2
import numpy as np

from scanbot.config import ReconstructionSpec, SegmentationSpec
from scanbot.errors import ReconstructionError
from scanbot.geometry.camera import Intrinsics
from scanbot.geometry.se3 import project_to_so3, transform_points
from scanbot.kinematics import ur5
from scanbot.lazy import lazy_module
from scanbot.perception.consensus import KeyframeMask, consensus_keep
from scanbot.perception.depth_segment import segment_by_depth
from scanbot.perception.icp import trimmed_icp
from scanbot.perception.segment import segment_object
from scanbot.sim.scan import Frame, believed_T_base_cam

o3d = lazy_module("open3d")  # imported on first use


@dataclass
class FrameStep:
    """What happened to one keyframe."""

    index: int
    points: int
    T_base_cam_fk: np.ndarray  # believed: FK(encoders) . T_tool_cam, or a BOP scene's stated pose
    T_base_cam_refined: np.ndarray  # after the ICP correction
    icp_rmse_m: float | None
    icp_iterations: int
    icp_accepted: bool
    icp_weak_motions: int  # motions ICP could not see, kept at the encoders' pose
    mask: np.ndarray  # the segmentation eroded by reconstruction.mask_erosion_px: the pixels fused
    segmented_mask: np.ndarray  # the segmentation's own mask, before the erosion
    time_s: float
    raw_points_base: np.ndarray = field(repr=False, default=None)
    refined_points_base: np.ndarray = field(repr=False, default=None)


@dataclass
class Reconstruction:
    points_base: np.ndarray  # (N, 3)
    normals_base: np.ndarray  # (N, 3), outward
    steps: list[FrameStep]
    skipped: list[str]
    # reconstruction.mask_consensus as applied: {"share", "removed_points"}; None when off
    consensus: dict | None = None

    def to_point_cloud(self) -> o3d.geometry.PointCloud:
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(self.points_base))
        pcd.normals = o3d.utility.Vector3dVector(self.normals_base)
        return pcd


def filter_depth(depth_m: np.ndarray, spec: ReconstructionSpec) -> np.ndarray:
    """Bilateral filter of a z-depth image (H, W) float32 metres; holes stay holes, and the depth
    range kernel keeps object and background apart at silhouettes."""
    if spec.bilateral_diameter_px <= 0:
        return depth_m
    smooth = cv2.bilateralFilter(
        depth_m, spec.bilateral_diameter_px, spec.bilateral_sigma_depth_m, spec.bilateral_sigma_space_px
    )
    return np.where(depth_m > 0, smooth, np.float32(0.0)).astype(np.float32)


def frame_view(
    frame: Frame,
    *,
    intr: Intrinsics,
    T_tool_cam: np.ndarray,
    spec: ReconstructionSpec,
    segmentation: SegmentationSpec,
    kin=None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, o3d.geometry.PointCloud, np.ndarray] | None:
    """One frame's object: (mask, the believed T_base_cam (believed_T_base_cam), raw points in the
    base frame (N, 3), filtered cloud with camera-facing normals, the mask before its erosion),
    or None when the segmentation is empty. The single-view estimators see exactly this cloud."""
    T_base_cam = believed_T_base_cam(frame, T_tool_cam, kin)
    return segment_and_backproject(
        frame.rgb,
        frame.depth_m,
        T_base_cam,
        intr=intr,
        spec=spec,
        segmentation=segmentation,
        truth_mask=frame.truth_mask if segmentation.method == "truth" else None,
    )


def segment_and_backproject(
    rgb: np.ndarray,
    depth_m: np.ndarray,
    T_base_cam: np.ndarray,
    *,
    intr: Intrinsics,
    spec: ReconstructionSpec,
    segmentation: SegmentationSpec,
    truth_mask: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, o3d.geometry.PointCloud] | None:
    """``frame_view`` for an image pair seen from T_base_cam; ``truth_mask``: the target's pixels
    by the scan's instance mask, which ``segmentation.method: truth`` takes. The fifth element is
    the segmentation's own mask, before the erosion (what its IoU against the truth judges)."""
    if segmentation.method == "truth":
        segmented = truth_mask & (depth_m > 0)
    elif segmentation.method == "depth":
        segmented = segment_by_depth(depth_m, T_base_cam, intr, segmentation)
    else:
        segmented = segment_object(rgb, depth_m, segmentation)
    mask = segmented
    if spec.mask_erosion_px > 0:  # silhouette pixels mix object and background depth
        size = 2 * spec.mask_erosion_px + 1
        mask = cv2.erode(mask.astype(np.uint8), np.ones((size, size), np.uint8)).astype(bool)
    if mask.sum() < segmentation.min_pixels:
        return None
    raw = transform_points(T_base_cam, intr.depth_to_points(filter_depth(depth_m, spec), mask))
    return mask, T_base_cam, raw, _frame_cloud(raw, T_base_cam[:3, 3], spec), segmented


def _frame_cloud(
    points_base: np.ndarray, camera_base: np.ndarray, spec: ReconstructionSpec
) -> o3d.geometry.PointCloud:
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points_base))
    pcd = pcd.voxel_down_sample(spec.voxel_m)
    if len(pcd.points) > spec.sor_neighbors:  # flying pixels at the silhouette, before ICP sees them
        pcd, _ = pcd.remove_statistical_outlier(spec.sor_neighbors, spec.sor_std_ratio)
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=spec.normal_radius_m, max_nn=30))
    pcd.orient_normals_towards_camera_location(camera_base)
    return pcd


def reconstruct(
    frames: Iterable[Frame],
    *,
    intr: Intrinsics,
    T_tool_cam: np.ndarray,
    spec: ReconstructionSpec,
    segmentation: SegmentationSpec,
    on_step: Callable[[FrameStep, np.ndarray], None] | None = None,
    segmented: Callable[[Frame], tuple | None] | None = None,
) -> Reconstruction:
    """Fuse the given frames (the keyframes). ``on_step(step, model_points)`` is called after
    each merged frame (for Rerun). ``segmented(frame)``: the frame's ``frame_view`` computed
    already (the estimators' views of the keyframes), not changed here. Raises
    ReconstructionError when no frame has object points."""
    kin = ur5()
    model: o3d.geometry.PointCloud | None = None
    steps: list[FrameStep] = []
    skipped: list[str] = []
    depths: dict[int, np.ndarray] = {}  # the keyframes' depth, for the masks' consensus
    for frame in frames:
        t0 = time.perf_counter()
        if segmented is None:
            view = frame_view(
                frame, intr=intr, T_tool_cam=T_tool_cam, spec=spec, segmentation=segmentation, kin=kin
            )
        else:
            view = segmented(frame)
        if view is None:
            skipped.append(f"frame {frame.index}: empty segmentation, skipped")
            continue
        mask, T_base_cam, raw, cloud, segmented_mask = view
        if segmented is not None:
            cloud = o3d.geometry.PointCloud(cloud)  # a copy: ICP moves it, the merge grows it
        correction = np.eye(4)
        rmse, iterations, weak = None, 0, 0
        if model is not None and spec.refine and len(cloud.points) >= 6:
            result = trimmed_icp(
                np.asarray(cloud.points),
                np.asarray(model.points),
                np.asarray(model.normals),
                inlier_ratio=spec.icp_inlier_ratio,
                max_iterations=spec.icp_max_iterations,
                degenerate_ratio=spec.icp_degenerate_ratio,
            )
            rmse, iterations, weak = result.rmse_m, result.iterations, result.weak_motions
            if result.rmse_m > spec.icp_max_rmse_m:
                skipped.append(
                    f"frame {frame.index}: {result.rmse_m * 1000:.1f} mm from the model after ICP "
                    f"(reconstruction.icp_max_rmse_m = {spec.icp_max_rmse_m * 1000:g} mm), left out"
                )
                continue
            # Keep the encoder pose unless ICP explains the data clearly better: on a clean pose
            # ICP only fits noise, and those small fits accumulate as drift.
            if result.rmse_m < (1.0 - spec.icp_min_improvement) * result.initial_rmse_m:
                correction = result.T_target_source
                cloud.transform(correction)
        model = cloud if model is None else _merge(model, cloud, spec)
        step = FrameStep(
            index=frame.index,
            points=int(mask.sum()),
            T_base_cam_fk=T_base_cam,
            T_base_cam_refined=correction @ T_base_cam,
            icp_rmse_m=rmse,
            icp_iterations=iterations,
            icp_accepted=bool(not np.array_equal(correction, np.eye(4))),
            icp_weak_motions=weak,
            mask=mask,
            segmented_mask=segmented_mask,
            time_s=time.perf_counter() - t0,
            raw_points_base=raw,
            refined_points_base=transform_points(correction, raw),
        )
        steps.append(step)
        depths[frame.index] = frame.depth_m
        if on_step is not None:
            on_step(step, np.asarray(model.points))
    if model is None:
        raise ReconstructionError(
            "no keyframe holds object pixels after segmentation: check 'segmentation' (hsv_low/high) "
            "or that the scan sees the object"
        )
    t0 = time.perf_counter()
    if spec.refine and spec.anchor == "mean" and len(steps) > 1:
        G = _mean_anchor(steps, np.asarray(model.points).mean(axis=0))
        model.transform(G)
        for step in steps:
            step.T_base_cam_refined = G @ step.T_base_cam_refined
            step.refined_points_base = transform_points(G, step.refined_points_base)
    share, consensus = mask_consensus_share(spec, segmentation), None
    if share is not None and len(steps) > 1:
        keys = [KeyframeMask(s.T_base_cam_refined, depths[s.index], s.segmented_mask) for s in steps]
        keep = consensus_keep(np.asarray(model.points), keys, intr, share)
        if keep.any():
            model = model.select_by_index(np.flatnonzero(keep))
        consensus = {"share": share, "removed_points": int((~keep).sum()) if keep.any() else 0}
    carried = np.asarray(model.normals).copy()
    model.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=spec.normal_radius_m, max_nn=30))
    normals = np.asarray(model.normals)
    flip = (normals * carried).sum(1) < 0  # agree with the camera-facing normals carried through
    normals[flip] *= -1
    if steps:
        steps[-1].time_s += time.perf_counter() - t0
    return Reconstruction(np.asarray(model.points).copy(), normals.copy(), steps, skipped, consensus)


def mask_consensus_share(spec: ReconstructionSpec, segmentation: SegmentationSpec) -> float | None:
    """reconstruction.mask_consensus as it applies (None: off)."""
    if spec.mask_consensus is not None:
        return spec.mask_consensus
    return 0.6 if segmentation.method == "depth" else None


def _mean_anchor(steps: list[FrameStep], centre_base: np.ndarray) -> np.ndarray:
    """Global transform G that puts the ICP-consistent reconstruction where the FK poses put it
    on average, instead of where the first frame alone put it.

    ICP makes the frames agree with the first one, so that frame's pose error (calibration,
    latency, vibration) would move the whole result. Each frame's correction C_i = T_refined
    T_fk^-1 is expressed about the object centre c; G undoes their mean (chordal mean of the
    rotations, mean of the translations), which averages the errors of all frames.
    """
    rotations, translations = [], []
    for step in steps:
        C = step.T_base_cam_refined @ np.linalg.inv(step.T_base_cam_fk)
        rotations.append(C[:3, :3])
        translations.append(C[:3, :3] @ centre_base + C[:3, 3] - centre_base)  # motion of c
    R_mean = project_to_so3(np.mean(rotations, axis=0))
    t_mean = np.mean(translations, axis=0)
    # mean correction M: p -> R_mean (p - c) + c + t_mean; G = M^-1
    M = np.eye(4)
    M[:3, :3] = R_mean
    M[:3, 3] = centre_base + t_mean - R_mean @ centre_base
    return np.linalg.inv(M)


def _merge(
    model: o3d.geometry.PointCloud, cloud: o3d.geometry.PointCloud, spec: ReconstructionSpec
) -> o3d.geometry.PointCloud:
    merged = (model + cloud).voxel_down_sample(spec.voxel_m)
    if len(merged.points) > spec.sor_neighbors:
        merged, _ = merged.remove_statistical_outlier(spec.sor_neighbors, spec.sor_std_ratio)
    normals = np.asarray(merged.normals)
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    return merged
