"""Result entries: an estimate judged against the ground truth (the entries of results.json), the
results payload, and the printed table."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scanbot.config import EstimationSpec, Scenario
from scanbot.estimators import Estimate, ModelCloud
from scanbot.evaluation.metrics import pose_errors, symmetric_rt_errors
from scanbot.geometry.se3 import inv_T

RESULTS_FORMAT = "scanbot-results/1"
NO_ERRORS = {
    "T_base_obj": None,
    "rot_err_deg": None,
    "trans_err_mm": None,
    "add_mm": None,
    "add_s_mm": None,
    "mssd_mm": None,
    "mspd_px": None,
    "success": False,
}


@dataclass(frozen=True)
class Truth:
    """What estimates are judged against: the true pose T_base_obj, the model (its vertices for
    ADD/ADD-S/MSSD/MSPD) and its symmetries (T_obj_obj', identity first), and the scan's true
    camera poses and intrinsics (for MSPD). Multi-view estimates are projected into the camera of
    ``reference_frame`` (the single-view keyframe), so that single and multi compare in one
    image."""

    T_base_obj: np.ndarray | None  # None: a recording without ground truth (estimates only)
    model: ModelCloud
    symmetries: list[np.ndarray]
    K: np.ndarray
    T_base_cam_gt: dict[int, np.ndarray]
    reference_frame: int

    @classmethod
    def of(cls, scan, model: ModelCloud, reference_frame: int) -> Truth:
        cameras = {f["index"]: None if f["T_base_cam_gt"] is None else np.asarray(f["T_base_cam_gt"])
                   for f in scan.frames}  # fmt: skip
        return cls(
            scan.T_base_obj_gt, model, model.info.symmetries(), scan.intrinsics.K, cameras, reference_frame
        )


def entry(
    estimate: Estimate, truth: Truth, *, frames: list[int], points: int, camera_frame: int | None = None
) -> dict:
    """One results.json entry: the estimate, its errors (or why there is none) and its details.
    ``frames`` are the scan frames it used, ``points`` the object points it saw (0 for images);
    MSPD is measured in the true camera of ``camera_frame`` (default: the reference frame)."""
    out = {
        "T_base_obj_gt": None if truth.T_base_obj is None else truth.T_base_obj.tolist(),
        "time_s": estimate.time_s,
        "frames": list(frames),
        "points": points,
        "candidates": len(estimate.candidates),
    }
    if estimate.best is None:
        out.update(NO_ERRORS, no_estimate_reason=estimate.no_estimate_reason)
        out["coarse"] = coarse_errors(None, truth)
    else:
        out["T_base_obj"] = estimate.best.tolist()
        out["score"] = estimate.candidates[0][1]
        if truth.T_base_obj is None:  # nothing to judge it against
            out.update({k: v for k, v in NO_ERRORS.items() if k != "T_base_obj"}, success=None)
            out["coarse"] = coarse_errors(None, truth)
            out["details"] = estimate.details
            return out
        camera = truth.reference_frame if camera_frame is None else camera_frame
        errors = pose_errors(
            estimate.best,
            truth.T_base_obj,
            points_obj=truth.model.vertices,
            symmetries=truth.symmetries,
            diameter_m=truth.model.info.diameter_m,
            K=truth.K,
            T_cam_base=inv_T(truth.T_base_cam_gt[camera]),
        )
        out.update(errors.to_dict())
        out["mspd_frame"] = camera
        out["coarse"] = coarse_errors(estimate.coarse_candidates[0][0], truth)
    out["details"] = estimate.details
    return out


def coarse_errors(T_base_obj_coarse: np.ndarray | None, truth: Truth) -> dict:
    """The errors of the pose before ICP (the symmetry-aware rotation and translation errors of
    the entry itself), so that estimators can be compared before ICP takes them to one minimum."""
    if T_base_obj_coarse is None or truth.T_base_obj is None:
        return {"rot_err_deg": None, "trans_err_mm": None}
    rot_rad, trans_m = symmetric_rt_errors(T_base_obj_coarse, truth.T_base_obj, truth.symmetries)
    return {"rot_err_deg": float(np.degrees(rot_rad)), "trans_err_mm": float(trans_m * 1000)}


NO_TRUTH = "no ground truth (a recorded scan): the estimates are in results.json, their errors are not known."
TABLE_LEGEND = """\
time ms: the row's own computation. views ms: the per-view estimates it builds on (one per keyframe,
  or per frame for LINE-2D), summed; not counted in time ms.
success: MSSD < 0.1 x the object's diameter.
coarse deg / mm: the errors before ICP refinement (a fusion: the strategy over the pre-ICP poses)."""


def results_table(payload: dict) -> str:
    """The printed summary: one row per estimator and mode, fusion strategies as +name, and a
    legend of the columns. A multi-view estimate made by fusing the views (LINE-2D's RANSAC)
    shows its fusion time apart from the views' time, as the fusion rows do."""
    head = (
        f"{'estimator':<10}{'mode':<10}{'rot err deg':>12}{'trans err mm':>13}{'ADD-S mm':>10}{'MSSD mm':>9}"
        f"{'success':>8}{'time ms':>10}{'views ms':>10}{'coarse deg':>11}{'coarse mm':>10}"
    )
    rows = [head, "-" * len(head)]
    timings = payload.get("timings") or {}
    for name, modes in payload["estimators"].items():
        views_s = timings.get(f"{name}_view_s_sum")
        flat = {k: v for k, v in modes.items() if k != "fusion"}
        flat.update({f"+{k}": v for k, v in modes.get("fusion", {}).items()})
        for mode, r in flat.items():
            if r["T_base_obj"] is None:
                rows.append(f"{name:<10}{mode:<10}  no estimate: {r['no_estimate_reason']}")
                continue
            own_s, over_s = r["time_s"], None
            fused = mode.startswith("+") or (mode == "multi" and "views" in r)
            if fused and views_s is not None:
                over_s = views_s
                own_s = r["time_s"] - views_s if mode == "multi" else r["time_s"]
            coarse = r.get("coarse") or {}
            success = "-" if r["success"] is None else "yes" if r["success"] else "no"
            rows.append(
                f"{name:<10}{mode:<10}{_number(r['rot_err_deg'], 12)}{_number(r['trans_err_mm'], 13)}"
                f"{_number(r['add_s_mm'], 10)}{_number(r.get('mssd_mm'), 9)}{success:>8}{own_s * 1000:>10.1f}"
                f"{_number(None if over_s is None else over_s * 1000, 10, 0)}"
                f"{_number(coarse.get('rot_err_deg'), 11)}{_number(coarse.get('trans_err_mm'), 10)}"
            )
    legend = TABLE_LEGEND
    doubts = ambiguity_lines(payload)
    if doubts:
        rows += ["", *doubts]
    if not payload.get("ground_truth", True):
        legend += "\n" + NO_TRUTH
    return "\n".join([*rows, "", legend])


def ambiguity_lines(payload: dict) -> list[str]:
    """A line for each single or multi estimate whose ranking tied with a distinct pose that no
    contest decided (scanbot.estimators.hypotheses): the views did not show what tells the two
    apart."""
    lines = []
    for name, modes in payload["estimators"].items():
        for mode in ("single", "multi"):
            details = (modes.get(mode) or {}).get("details") or {}
            rival = details.get("rival")
            if not details.get("ambiguous") or rival is None:
                continue
            # the rival tied with the best of its own ICP stage (the quick one ranks first of its)
            chosen = next(
                h
                for h in details["hypotheses"]
                if (h["chosen"] if rival["stage"] == "fine" else h["stage"] == "quick")
            )
            lines.append(
                f"{name} {mode}: ambiguous: a pose {rival['rotation_to_chosen_deg']:.1f} deg / "
                f"{rival['translation_to_chosen_mm']:.1f} mm away explains the views nearly as well (score "
                f"{rival['score']:.3f}, the chosen {chosen['score']:.3f}, {rival['stage']} ICP), and no "
                "contest of the surface they disagree on settled it (docs/estimators.md)."
            )
    return lines


def _number(value: float | None, width: int, digits: int = 3) -> str:
    return f"{'-':>{width}}" if value is None else f"{value:>{width}.{digits}f}"


def estimate_poses(payload: dict) -> dict[str, np.ndarray]:
    """Every estimate of a results.json payload that has a pose, as T_base_obj by "estimator
    mode" ("ppf single", "ppf ransac", ...): what two runs of one scan are compared by."""
    out = {}
    for name, entries in payload["estimators"].items():
        modes = {k: v for k, v in entries.items() if k != "fusion"} | entries.get("fusion", {})
        out.update(
            {
                f"{name} {m}": np.asarray(e["T_base_obj"])
                for m, e in modes.items()
                if e["T_base_obj"] is not None
            }
        )
    return out


def reference_frame(scan, estimation: EstimationSpec) -> int:
    """The single-view keyframe: ``estimation.single_frame``, else the middle keyframe."""
    keyframes = scan.keyframes
    single = estimation.single_frame
    return keyframes[len(keyframes) // 2] if single is None else single


def segmentation_summary(scenario: Scenario, report: dict) -> dict:
    """The segmentation method and, with ground truth, each fused keyframe's target IoU (the
    segmentation's mask before erosion against the target's visible pixels) and visib_fract."""
    frames = [f for f in report["per_frame"] if "target_iou" in f]
    ious = [f["target_iou"] for f in frames]
    return {
        "method": scenario.segmentation.method,
        "target_iou_median": float(np.median(ious)) if ious else None,
        "target_iou_min": float(np.min(ious)) if ious else None,
        "per_frame": [
            {"index": f["index"], "target_iou": f["target_iou"], "visib_fract": f["visib_fract"]}
            for f in frames
        ],
    }


def results_payload(scenario: Scenario, scan, rec, estimators: dict) -> dict:
    """results.json: the run's identity, the reconstruction's figures (``rec``, a
    ReconstructionResult) and every estimate."""
    return {
        "format": RESULTS_FORMAT,
        "scenario": scenario.name,
        "seed": scenario.seed,
        "object": scan.target["model"],
        "image_width": scan.intrinsics.width,
        "single_frame": reference_frame(scan, scenario.estimation),
        **({} if scan.has_truth else {"ground_truth": False, "note": NO_TRUTH}),
        "reconstruction": {
            k: rec.report[k]
            for k in ("points", "mean_surface_distance_mm", "p95_surface_distance_mm", "completeness_2mm")
        },
        "handeye": rec.report["handeye"],
        "segmentation": segmentation_summary(scenario, rec.report),
        "estimators": estimators,
    }
