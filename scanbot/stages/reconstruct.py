"""The reconstruction stage: fuse a scan's keyframes into one object cloud in the base frame
(scanbot.perception.reconstruct) and judge it against the ground truth (reconstruction.json)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from scanbot.calibration import T_tool_cam_for_pipeline, pose_error
from scanbot.config import CalibrationSpec, ReconstructionSpec, SegmentationSpec
from scanbot.evaluation.surface import (
    aligned_surface_distance_m,
    completeness,
    surface_distance_m,
    visible_surface_samples,
)
from scanbot.models import get_model, load_mesh
from scanbot.perception.depth_segment import for_target
from scanbot.perception.freespace import FreeSpace
from scanbot.perception.reconstruct import Reconstruction, reconstruct
from scanbot.perception.segment import mask_iou
from scanbot.perception.views import ObjectCloud, ViewSource, target_diameter_m
from scanbot.sim.scan import Frame
from scanbot.viz.rerun_log import RerunLog

RECONSTRUCTION_FORMAT = "scanbot-reconstruction/1"


@dataclass
class ReconstructionResult:
    """The reconstruction with its report, the keyframes it used (loaded once, shared with the
    estimation stage) and the hand-eye transform it placed them with."""

    report: dict
    reconstruction: Reconstruction
    keyframes: dict[int, Frame]
    T_tool_cam: np.ndarray
    notes: list[str] = field(default_factory=list)
    K: np.ndarray | None = None  # the scan's camera matrix (free space of the cloud)

    @cached_property
    def cloud(self) -> ObjectCloud:
        """The reconstruction as an object cloud, with its keyframes' depth images placed at the
        camera poses ICP refined (those the cloud was fused with)."""
        rec = self.reconstruction
        free = None
        if self.K is not None:
            free = FreeSpace.of_images(
                [self.keyframes[s.index].depth_m for s in rec.steps],
                [s.T_base_cam_refined for s in rec.steps],
                self.K,
            )
        return ObjectCloud(rec.points_base, rec.normals_base, [s.index for s in rec.steps], free)


def reconstruct_scan(
    scan,
    handeye: dict,
    *,
    calibration: CalibrationSpec,
    segmentation: SegmentationSpec,
    reconstruction: ReconstructionSpec,
    handeye_source: str = "given",
    rlog: RerunLog | None = None,
    views: ViewSource | None = None,
) -> ReconstructionResult:
    """Reconstruct the keyframes of a scan (on disk or in memory) with the given calibration;
    writes nothing. The recording gets each keyframe's step. ``views``: the estimators' views of
    the scan, whose keyframe segmentations the reconstruction shares when they were made with
    the same settings (each keyframe is segmented once)."""
    T_tool_cam = T_tool_cam_for_pipeline(calibration, handeye)
    segmentation = for_target(segmentation, target_diameter_m(scan))
    shared = views is not None and views.same_views(
        intrinsics=scan.intrinsics,
        T_tool_cam=T_tool_cam,
        segmentation=segmentation,
        reconstruction=reconstruction,
    )

    def segmented(frame: Frame):
        return views.view(frame.index).segmentation()

    t0 = time.perf_counter()
    frames = {i: scan.load_frame(i) for i in scan.keyframes}
    load_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    rec = reconstruct(
        frames.values(),
        intr=scan.intrinsics,
        T_tool_cam=T_tool_cam,
        spec=reconstruction,
        segmentation=segmentation,
        on_step=(lambda step, model: rlog.log_reconstruction_step(step, model)) if rlog else None,
        segmented=segmented if shared else None,
    )
    reconstruct_s = time.perf_counter() - t0
    report = {
        "format": RECONSTRUCTION_FORMAT,
        "refine": reconstruction.refine,
        "handeye": {
            "source": handeye_source,
            "method": handeye.get("method"),
            "use_truth": calibration.use_truth,
            "error_translation_mm": handeye.get("error_translation_mm"),
            "error_rotation_deg": handeye.get("error_rotation_deg"),
        },
        "keyframes_used": [s.index for s in rec.steps],
        "load_time_s": load_s,
        "reconstruction_time_s": reconstruct_s,
        **reconstruction_report(rec, frames, scan, T_tool_cam=T_tool_cam),
    }
    return ReconstructionResult(report, rec, frames, T_tool_cam, list(rec.skipped), K=scan.intrinsics.K)


def _pose_error_stats(errors: list[tuple[float, float]]) -> dict:
    e = np.asarray(errors, dtype=float).reshape(-1, 2)
    return {
        "mean_translation_mm": float(e[:, 0].mean()),
        "max_translation_mm": float(e[:, 0].max()),
        "mean_rotation_deg": float(e[:, 1].mean()),
        "max_rotation_deg": float(e[:, 1].max()),
    }


def reconstruction_report(
    rec: Reconstruction, frames: dict[int, Frame], scan, *, T_tool_cam: np.ndarray
) -> dict:
    """Ground-truth figures of a reconstruction (metres in, mm / deg out); without ground truth
    (a recording) only what needs none."""
    if not scan.has_truth:
        return {
            "points": len(rec.points_base),
            **{
                k: None
                for k in (
                    "mean_surface_distance_mm",
                    "p95_surface_distance_mm",
                    "aligned_mean_surface_distance_mm",
                    "completeness_2mm",
                    "segmentation_iou_mean",
                    "camera_pose_error",
                )
            },  # fmt: skip
            "time_per_frame_s": float(np.mean([s.time_s for s in rec.steps])),
            "T_tool_cam_used": T_tool_cam.tolist(),
            "per_frame": [
                {
                    "index": s.index,
                    "object_pixels": s.points,
                    "icp_rmse_mm": None if s.icp_rmse_m is None else s.icp_rmse_m * 1000,
                    "icp_accepted": s.icp_accepted,
                    "time_s": s.time_s,
                }
                for s in rec.steps
            ],  # fmt: skip
            "skipped": rec.skipped,
            "mask_consensus": rec.consensus,
        }
    mesh = load_mesh(get_model(scan.target["model"], scan.models_dir))
    T_base_obj = scan.T_base_obj_gt
    target_id = scan.target["instance_id"]
    dist = surface_distance_m(mesh, T_base_obj, rec.points_base)
    aligned = aligned_surface_distance_m(mesh, T_base_obj, rec.points_base)
    used = [frames[s.index] for s in rec.steps]
    visible = visible_surface_samples(mesh, T_base_obj, [f.T_base_cam_gt for f in used], scan.intrinsics)
    per_frame, before, after = [], [], []
    for step in rec.steps:
        gt = frames[step.index]
        e0 = pose_error(step.T_base_cam_fk, gt.T_base_cam_gt)
        e1 = pose_error(step.T_base_cam_refined, gt.T_base_cam_gt)
        before.append(e0)
        after.append(e1)
        per_frame.append(
            {
                "index": step.index,
                "object_pixels": step.points,
                "segmentation_iou": mask_iou(step.mask, gt.mask == target_id),
                # the segmentation's own mask (before the erosion) against the target's visible
                # pixels with depth: what a segmentation method is judged by (docs/clutter.md)
                "target_iou": mask_iou(step.segmented_mask, (gt.mask == target_id) & (gt.depth_m > 0)),
                "visib_fract": float(scan.frames[step.index].get("visib_fract", 1.0)),
                "icp_rmse_mm": None if step.icp_rmse_m is None else step.icp_rmse_m * 1000,
                "icp_iterations": step.icp_iterations,
                "icp_accepted": step.icp_accepted,
                "icp_weak_motions": step.icp_weak_motions,
                "camera_error_before_icp": {"translation_mm": e0[0], "rotation_deg": e0[1]},
                "camera_error_after_icp": {"translation_mm": e1[0], "rotation_deg": e1[1]},
                "time_s": step.time_s,
            }
        )
    return {
        "points": len(rec.points_base),
        "mean_surface_distance_mm": float(dist.mean() * 1000),
        "p95_surface_distance_mm": float(np.quantile(dist, 0.95) * 1000),
        "aligned_mean_surface_distance_mm": float(aligned.mean() * 1000),
        "completeness_2mm": completeness(visible, rec.points_base, 0.002),
        "segmentation_iou_mean": float(np.mean([f["segmentation_iou"] for f in per_frame])),
        "camera_pose_error": {"before_icp": _pose_error_stats(before), "after_icp": _pose_error_stats(after)},
        "time_per_frame_s": float(np.mean([s.time_s for s in rec.steps])),
        "T_tool_cam_used": T_tool_cam.tolist(),
        "per_frame": per_frame,
        "skipped": rec.skipped,
        "mask_consensus": rec.consensus,
    }
