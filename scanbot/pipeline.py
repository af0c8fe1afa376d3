"""Stage wiring for the CLI: each function runs one pipeline stage end to end and writes its
outputs atomically."""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import open3d as o3d
from tqdm import tqdm

from scanbot import __version__
from scanbot.calibration import (
    HandEyeResult,
    T_tool_cam_for_pipeline,
    calibrate,
    load_handeye,
    pose_error,
    write_handeye,
)
from scanbot.config import Scenario, scenario_from_dict
from scanbot.errors import OutputError, ScanbotError
from scanbot.estimators import (
    Estimate,
    ModelCloud,
    Observation,
    get_estimator,
    model_cloud,
    parse_estimator_list,
)
from scanbot.estimators.line2d import load_or_build_library
from scanbot.estimators.refine import select_and_polish
from scanbot.evaluation.metrics import pose_errors, symmetry_transforms
from scanbot.evaluation.surface import (
    aligned_surface_distance_m,
    completeness,
    surface_distance_m,
    visible_surface_samples,
)
from scanbot.fusion import STRATEGIES, ViewEstimates
from scanbot.fusion.ransac import ransac_se3
from scanbot.kinematics import ur5
from scanbot.models import get_model, load_mesh
from scanbot.perception.reconstruct import Reconstruction, frame_view, reconstruct
from scanbot.perception.segment import mask_iou
from scanbot.robot_description import JOINT_NAMES
from scanbot.scan_io import (
    DEPTH_SCALE_M,
    SCAN_FORMAT,
    ScanRecord,
    ScanWriter,
    check_output_dir,
    check_same_result,
    load_scan,
    write_json_atomic,
)
from scanbot.sim.scan import Frame, Scanner
from scanbot.sim.world import TABLE_THICKNESS_M, World
from scanbot.viz.rerun_log import RerunLog, optional_recording


def scan_header(scenario: Scenario, scanner: Scanner) -> dict:
    world = scanner.world
    return {
        "format": SCAN_FORMAT,
        "scanbot_version": __version__,
        "fingerprint": scenario.scan_fingerprint(),
        "scenario": scenario.name,
        "seed": scenario.seed,
        "config": scenario.to_dict(),
        "intrinsics": world.intrinsics.to_dict(),
        "depth_scale_m": DEPTH_SCALE_M,
        "T_tool_cam_true": world.T_tool_cam.tolist(),
        "joint_names": list(JOINT_NAMES),
        "objects": [
            {"instance_id": o.instance_id, "model": o.info.name, "T_base_obj_gt": o.T_base_obj.tolist()}
            for o in world.objects
        ],
        "target_instance_id": world.target.instance_id,
        "keyframes": scanner.keyframes,
    }


@dataclass
class ScanSummary:
    out_dir: Path
    frames: int
    frames_with_target: int
    wall_s: float
    rerun_path: Path | None = None
    warnings: list[str] = field(default_factory=list)


def _log_scene(rlog: RerunLog, world: World, scenario: Scenario) -> None:
    rlog.log_robot()
    rlog.log_camera_model(world.intrinsics, world.T_tool_cam)
    rlog.log_table(scenario.table.center_xy_m, scenario.table.size_xy_m, TABLE_THICKNESS_M)
    for obj, spec in zip(world.objects, scenario.objects, strict=True):
        rlog.log_object(obj.instance_id, obj.info.name, load_mesh(obj.info), obj.T_base_obj, spec.rgb)


def _log_frame(rlog: RerunLog, world: World, frame: Frame, T_tool_cam: np.ndarray) -> None:
    # the cloud goes where the robot believes the camera is: FK(encoders) . T_tool_cam
    T_base_cam = ur5().fk(frame.joints_rad) @ T_tool_cam
    on_target = frame.mask == world.target.instance_id
    context = np.zeros_like(on_target)
    context[::4, ::4] = True  # the surroundings, sparsely
    rlog.log_frame(
        index=frame.index,
        time_s=frame.time_s,
        joints_rad=frame.joints_rad,
        T_base_cam_gt=frame.T_base_cam_gt,
        rgb=frame.rgb,
        depth_m=frame.depth_m,
        mask=frame.mask,
        target_points_cam=world.intrinsics.depth_to_points(frame.depth_m, on_target),
        context_points_cam=world.intrinsics.depth_to_points(frame.depth_m, context & ~on_target),
        T_base_cam=T_base_cam,
    )


def run_scan(
    scenario: Scenario,
    out_dir: Path,
    *,
    rerun_path: Path | None = None,
    progress: bool = True,
) -> ScanSummary:
    """Simulate the scan and write it to ``out_dir`` (see scan_io for the layout)."""
    out_dir = Path(out_dir)
    check_output_dir(out_dir, marker="scan.json", fingerprint=scenario.scan_fingerprint(), what="scan")
    start = time.perf_counter()
    scanner = Scanner(scenario)
    world = scanner.world
    seen = 0
    with (
        optional_recording(rerun_path, f"scan-{scenario.name}-{scenario.seed}") as rlog,
        ScanWriter(out_dir, header=scan_header(scenario, scanner)) as writer,
    ):
        if rlog:
            _log_scene(rlog, world, scenario)
        bar = tqdm(
            scanner.frames(), total=len(scanner.times_s), desc="scan", unit="frame", disable=not progress
        )
        for frame in bar:
            writer.add(frame)
            seen += bool((frame.mask == world.target.instance_id).any())
            if rlog:
                _log_frame(rlog, world, frame, world.T_tool_cam)
        writer.commit()
    warnings = []
    if seen < len(scanner.times_s):
        warnings.append(
            f"the target is out of view in {len(scanner.times_s) - seen} of {len(scanner.times_s)} frames"
        )
    return ScanSummary(
        out_dir=out_dir,
        frames=len(scanner.times_s),
        frames_with_target=seen,
        wall_s=time.perf_counter() - start,
        rerun_path=Path(rerun_path) if rerun_path else None,
        warnings=warnings,
    )


# ---------------------------------------------------------------------------------------------
# Calibration


def run_calibrate(
    scenario: Scenario, out_dir: Path, *, method: str | None = None, rerun_path: Path | None = None
) -> HandEyeResult:
    """Simulate the board views, solve the hand-eye transform, write ``out_dir/handeye.json``."""
    result = calibrate(scenario, method=method)
    if rerun_path:
        with optional_recording(rerun_path, f"calibrate-{scenario.name}-{scenario.seed}") as rlog:
            log_calibration(rlog, scenario, result)
    write_handeye(result, out_dir)
    return result


def ensure_handeye(scenario: Scenario, cache_dir: Path) -> tuple[dict, str]:
    """The calibration for this scenario: ``cache_dir/handeye.json`` when it matches the
    scenario's calibration fingerprint, else computed and stored there. Returns (data, source)."""
    path = Path(cache_dir) / "handeye.json"
    cached = load_handeye(path)
    if cached is not None and cached.get("fingerprint") == scenario.calibration_fingerprint():
        return cached, f"cached {path}"
    result = calibrate(scenario)
    write_handeye(result, cache_dir)
    return result.to_dict(), f"computed, stored in {path}"


# ---------------------------------------------------------------------------------------------
# Reconstruction

RECONSTRUCTION_FORMAT = "scanbot-reconstruction/1"


def _pose_error_stats(errors: list[tuple[float, float]]) -> dict:
    e = np.asarray(errors, dtype=float).reshape(-1, 2)
    return {
        "mean_translation_mm": float(e[:, 0].mean()),
        "max_translation_mm": float(e[:, 0].max()),
        "mean_rotation_deg": float(e[:, 1].mean()),
        "max_rotation_deg": float(e[:, 1].max()),
    }


def reconstruction_report(
    rec: Reconstruction, frames: dict[int, Frame], scan: ScanRecord, *, T_tool_cam: np.ndarray
) -> dict:
    """Ground-truth figures of a reconstruction (metres in, mm / deg out)."""
    target = scan.meta["objects"][scan.meta["target_instance_id"] - 1]
    mesh = load_mesh(get_model(target["model"]))
    T_base_obj = np.asarray(target["T_base_obj_gt"])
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
                "segmentation_iou": mask_iou(step.mask, gt.mask == scan.meta["target_instance_id"]),
                "icp_rmse_mm": None if step.icp_rmse_m is None else step.icp_rmse_m * 1000,
                "icp_iterations": step.icp_iterations,
                "icp_accepted": step.icp_accepted,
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
    }


def _reconstruction_fingerprint(scenario: Scenario, scan_fp: str, handeye: dict) -> str:
    blob = {
        "scan": scan_fp,
        "handeye": handeye.get("fingerprint"),
        "T_tool_cam": handeye["T_tool_cam"],
        "segmentation": scenario.to_dict()["segmentation"],
        "reconstruction": scenario.to_dict()["reconstruction"],
        "use_truth": scenario.calibration.use_truth,
        "inject_error": scenario.to_dict()["calibration"]["inject_error"],
    }
    return hashlib.sha256(json.dumps(blob, sort_keys=True).encode()).hexdigest()[:16]


def _check_reconstruct_dir(out_dir: Path, scan_given: bool, *, extra: set[str] = frozenset()) -> None:
    if not out_dir.exists():
        return
    if not out_dir.is_dir():
        raise OutputError(f"--out {out_dir} is a file, not a directory: choose another path")
    allowed = {"calibration", "reconstruction.json", "reconstruction.ply"} | (
        set() if scan_given else {"scan"}
    )
    foreign = sorted(
        p.name for p in out_dir.iterdir() if p.name not in allowed and not p.name.startswith(".")
    )
    if foreign:
        raise OutputError(
            f"--out {out_dir} holds files that are not a reconstruction's ({', '.join(foreign[:4])}): "
            "choose an empty or new directory"
        )


@dataclass
class ReconstructionStage:
    report: dict
    notes: list[str]
    reconstruction: Reconstruction
    frames: dict[int, Frame]
    scan: ScanRecord
    T_tool_cam: np.ndarray
    view_cache: dict = field(default_factory=dict)  # frame index -> (Observation | None, T_base_cam, time_s)


def run_reconstruct(
    scenario: Scenario,
    out_dir: Path,
    *,
    scan_dir: Path | None = None,
    handeye_path: Path | None = None,
    rerun_path: Path | None = None,
    progress: bool = True,
) -> tuple[dict, list[str]]:
    """Calibrate (cached), scan (unless given), reconstruct; write reconstruction.ply/.json."""
    out_dir = Path(out_dir)
    _check_reconstruct_dir(out_dir, scan_dir is not None)
    with optional_recording(rerun_path, f"reconstruct-{scenario.name}-{scenario.seed}") as rlog:
        stage = reconstruction_stage(
            scenario, out_dir, scan_dir=scan_dir, handeye_path=handeye_path, rlog=rlog, progress=progress
        )
    return stage.report, stage.notes


def reconstruction_stage(
    scenario: Scenario,
    out_dir: Path,
    *,
    scan_dir: Path | None = None,
    handeye_path: Path | None = None,
    rlog: RerunLog | None = None,
    progress: bool = True,
) -> ReconstructionStage:
    """The work of ``run_reconstruct``, logging into an open recording if given."""
    notes: list[str] = []
    if handeye_path is not None:
        handeye = load_handeye(handeye_path)
        if handeye is None:
            raise ScanbotError(
                f"--handeye {handeye_path} is not a handeye.json written by 'scanbot calibrate'"
            )
        handeye_source = str(handeye_path)
    else:
        handeye, handeye_source = ensure_handeye(scenario, out_dir / "calibration")
    notes.append(f"hand-eye calibration: {handeye_source}")

    if scan_dir is None:
        scan_dir = out_dir / "scan"
        existing = load_scan(scan_dir) if (scan_dir / "scan.json").is_file() else None
        if existing is None or existing.meta.get("fingerprint") != scenario.scan_fingerprint():
            run_scan(scenario, scan_dir, progress=progress)
        else:
            notes.append(f"reusing the scan in {scan_dir}")
    scan = load_scan(scan_dir)
    if scan.meta.get("fingerprint") != scenario.scan_fingerprint():
        notes.append(f"the scan in {scan_dir} was made with other scan settings than {scenario.name}")
    fingerprint = _reconstruction_fingerprint(scenario, scan.meta["fingerprint"], handeye)
    if (out_dir / "reconstruction.json").is_file():
        check_same_result(out_dir / "reconstruction.json", fingerprint=fingerprint, what="reconstruction")
    stage = reconstruct_scan(scenario, scan, handeye, handeye_source=handeye_source, rlog=rlog)
    stage.report = {"fingerprint": fingerprint, "scan_dir": str(scan_dir), **stage.report}
    out_dir.mkdir(parents=True, exist_ok=True)
    tmp_ply = out_dir / f".reconstruction.tmp-{os.getpid()}.ply"
    if not o3d.io.write_point_cloud(str(tmp_ply), stage.reconstruction.to_point_cloud(), write_ascii=False):
        raise OutputError(f"could not write {tmp_ply}")
    os.replace(tmp_ply, out_dir / "reconstruction.ply")
    write_json_atomic(out_dir / "reconstruction.json", stage.report)
    stage.notes = notes + stage.notes
    return stage


def reconstruct_scan(
    scenario: Scenario, scan, handeye: dict, *, handeye_source: str = "given", rlog: RerunLog | None = None
) -> ReconstructionStage:
    """Reconstruct the keyframes of a scan (on disk or in memory) with the given calibration;
    writes nothing."""
    T_tool_cam = T_tool_cam_for_pipeline(scenario, handeye)

    t0 = time.perf_counter()
    frames = {i: scan.load_frame(i) for i in scan.meta["keyframes"]}
    load_s = time.perf_counter() - t0
    if rlog:
        rlog.log_table(scenario.table.center_xy_m, scenario.table.size_xy_m, TABLE_THICKNESS_M)
        for o in scan.meta["objects"]:
            info = get_model(o["model"])
            rlog.log_object(
                o["instance_id"],
                info.name,
                load_mesh(info),
                np.asarray(o["T_base_obj_gt"]),
                (0.8, 0.8, 0.8),
            )
    t0 = time.perf_counter()
    rec = reconstruct(
        frames.values(),
        intr=scan.intrinsics,
        T_tool_cam=T_tool_cam,
        spec=scenario.reconstruction,
        segmentation=scenario.segmentation,
        on_step=(lambda step, model: rlog.log_reconstruction_step(step, model)) if rlog else None,
    )
    reconstruct_s = time.perf_counter() - t0
    report = reconstruction_report(rec, frames, scan, T_tool_cam=T_tool_cam)
    report = {
        "format": RECONSTRUCTION_FORMAT,
        "scenario": scenario.name,
        "seed": scenario.seed,
        "refine": scenario.reconstruction.refine,
        "handeye": {
            "source": handeye_source,
            "method": handeye.get("method"),
            "use_truth": scenario.calibration.use_truth,
            "error_translation_mm": handeye.get("error_translation_mm"),
            "error_rotation_deg": handeye.get("error_rotation_deg"),
        },
        "keyframes_used": [s.index for s in rec.steps],
        "load_time_s": load_s,
        "reconstruction_time_s": reconstruct_s,
        **report,
    }
    return ReconstructionStage(report, list(rec.skipped), rec, frames, scan, T_tool_cam)


def log_calibration(rlog: RerunLog, scenario: Scenario, result: HandEyeResult) -> None:
    world_T_board = None
    for v in result.views:
        if v.skipped is None:
            world_T_board = v.T_base_tool @ result.T_tool_cam_true @ v.T_cam_board
            break
    rlog.log_board(scenario.calibration.board, world_T_board)
    for v in result.views:
        rlog.log_calibration_view(v, scenario.camera, result.T_tool_cam)


# ---------------------------------------------------------------------------------------------
# The main job: estimators, single view and multi view, judged against the ground truth

RESULTS_FORMAT = "scanbot-results/1"


def _single_keyframe(scenario: Scenario, keyframes: list[int]) -> int:
    if scenario.estimation.single_keyframe is not None:
        return scenario.estimation.single_keyframe
    return keyframes[len(keyframes) // 2]


def frame_observation(
    stage: ReconstructionStage, scenario: Scenario, index: int
) -> tuple[Observation | None, np.ndarray, float]:
    """One frame's object cloud as the reconstruction processes it (None when the segmentation is
    empty), its FK camera pose and time; computed once per frame and stage, shared by the
    single-view estimates and the per-view estimates of the fusion strategies."""
    if index not in stage.view_cache:
        frame = stage.frames.get(index) or stage.scan.load_frame(index)
        kin = ur5()
        view = frame_view(
            frame,
            intr=stage.scan.intrinsics,
            T_tool_cam=stage.T_tool_cam,
            spec=scenario.reconstruction,
            segmentation=scenario.segmentation,
            kin=kin,
        )
        obs = None
        if view is not None:
            cloud = view[3]
            obs = Observation(np.asarray(cloud.points), np.asarray(cloud.normals), "single", [index])
        stage.view_cache[index] = (obs, kin.fk(frame.joints_rad) @ stage.T_tool_cam, frame.time_s)
    return stage.view_cache[index]


def observations(
    stage: ReconstructionStage, scenario: Scenario
) -> tuple[dict[str, Observation | None], dict]:
    """``single``: one keyframe's cloud (as the reconstruction processes it); ``multi``: the
    reconstruction. A single frame with no object pixels gives None (no estimate)."""
    index = _single_keyframe(scenario, stage.scan.meta["keyframes"])
    single, _, _ = frame_observation(stage, scenario, index)
    rec = stage.reconstruction
    multi = Observation(rec.points_base, rec.normals_base, "multi", [s.index for s in rec.steps])
    return {"single": single, "multi": multi}, {"single_frame": index}


def _entry(estimate: Estimate, observation: Observation | None, T_gt: np.ndarray, model: ModelCloud) -> dict:
    entry = {
        "T_base_obj_gt": T_gt.tolist(),
        "time_s": estimate.time_s,
        "frames": [] if observation is None else observation.frames,
        "points": 0 if observation is None else len(observation.points_base),
        "candidates": len(estimate.candidates),
    }
    if estimate.best is None:
        entry.update(
            T_base_obj=None,
            rot_err_deg=None,
            trans_err_mm=None,
            add_mm=None,
            add_s_mm=None,
            mssd_mm=None,
            success=False,
            no_estimate_reason=estimate.no_estimate_reason,
        )
    else:
        entry["T_base_obj"] = estimate.best.tolist()
        entry["score"] = estimate.candidates[0][1]
        entry.update(pose_errors(estimate.best, T_gt, model.info, model.vertices).to_dict())
    entry["details"] = estimate.details
    return entry


def run_main(
    scenario: Scenario,
    out_dir: Path,
    *,
    estimators: list[str] | None = None,
    rerun_path: Path | None = None,
    progress: bool = True,
    fusion: list[str] | None = None,
) -> tuple[dict, list[str]]:
    """scan -> calibration (cached) -> reconstruction -> each estimator, single and multi view,
    and each fusion strategy; writes ``out_dir/results.json``."""
    names = list(estimators or scenario.estimation.estimators)
    parse_estimator_list(",".join(names))  # unknown names fail before any work
    out_dir = Path(out_dir)
    _check_reconstruct_dir(out_dir, False, extra={"results.json"})
    with optional_recording(rerun_path, f"run-{scenario.name}-{scenario.seed}") as rlog:
        stage = reconstruction_stage(scenario, out_dir, rlog=rlog, progress=progress)
        payload = estimate_all(stage, scenario, names, rlog=rlog, progress=progress, fusion=fusion)
        write_json_atomic(out_dir / "results.json", payload)
    return payload, stage.notes


def estimate_all(
    stage: ReconstructionStage,
    scenario: Scenario,
    names: list[str],
    *,
    rlog: RerunLog | None = None,
    progress: bool = False,
    fusion: list[str] | None = None,
) -> dict:
    """Every named estimator in single and multi mode on a reconstructed scan, and each fusion
    strategy over its per-view estimates: the results.json payload (nothing is written)."""
    fusion = list(scenario.estimation.fusion if fusion is None else fusion)
    target = stage.scan.meta["objects"][stage.scan.meta["target_instance_id"] - 1]
    info = get_model(target["model"])
    model = model_cloud(info)
    T_gt = np.asarray(target["T_base_obj_gt"])
    obs, extra = observations(stage, scenario)
    results = {}
    for name in names:
        if name == "line2d":
            single_entry, multi_entry, views = run_line2d(stage, scenario, info, model, rlog, progress)
            results[name] = {"single": single_entry, "multi": multi_entry}
            if rlog:
                for mode, entry in results[name].items():
                    if entry["T_base_obj"] is not None:
                        rlog.log_estimate(name, mode, load_mesh(info), np.asarray(entry["T_base_obj"]))
            if fusion:
                results[name]["fusion"] = fuse_views(views, fusion, scenario, info, model, T_gt, line2d=True)
            continue
        estimator = get_estimator(name)
        results[name] = {}
        for mode in ("single", "multi"):
            if obs[mode] is None:
                est = Estimate(
                    [], 0.0, f"keyframe {extra['single_frame']} has no object pixels after segmentation"
                )
            else:
                est = estimator.estimate(obs[mode], model)
            results[name][mode] = _entry(est, obs[mode], T_gt, model)
            if rlog and est.best is not None:
                rlog.log_estimate(name, mode, load_mesh(info), est.best)
        if fusion:
            views = keyframe_views(stage, scenario, estimator, model)
            results[name]["fusion"] = fuse_views(views, fusion, scenario, info, model, T_gt, line2d=False)
    payload = {
        "format": RESULTS_FORMAT,
        "scenario": scenario.name,
        "seed": scenario.seed,
        "object": info.name,
        "single_frame": extra["single_frame"],
        "reconstruction": {
            k: stage.report[k]
            for k in ("points", "mean_surface_distance_mm", "p95_surface_distance_mm", "completeness_2mm")
        },
        "handeye": stage.report["handeye"],
        "estimators": results,
    }
    return payload


def results_table(payload: dict) -> str:
    """The printed summary: one row per estimator and mode."""
    head = f"{'estimator':<10}{'mode':<8}{'rot err deg':>12}{'trans err mm':>14}{'ADD-S mm':>10}{'success':>9}{'time ms':>9}"
    rows = [head, "-" * len(head)]
    for name, modes in payload["estimators"].items():
        flat = {k: v for k, v in modes.items() if k != "fusion"}
        flat.update({f"+{k}": v for k, v in modes.get("fusion", {}).items()})
        for mode, r in flat.items():
            if r["T_base_obj"] is None:
                rows.append(f"{name:<10}{mode:<8}  no estimate: {r['no_estimate_reason']}")
                continue
            rows.append(
                f"{name:<10}{mode:<8}{r['rot_err_deg']:>12.3f}{r['trans_err_mm']:>14.3f}{r['add_s_mm']:>10.3f}"
                f"{'yes' if r['success'] else 'no':>9}{r['time_s'] * 1000:>9.1f}"
            )
    return "\n".join(rows)


def run_line2d(
    stage: ReconstructionStage,
    scenario: Scenario,
    info,
    model: ModelCloud,
    rlog: RerunLog | None,
    progress: bool,
) -> tuple[dict, dict]:
    """LINE-2D on every frame of the scan: ``single`` = the middle frame's best match, ``multi``
    = RANSAC on SE(3) over all frames' matches. Returns the two results.json entries."""
    spec = scenario.estimation.line2d
    scan = stage.scan
    distances = spec.distances_m or (scenario.trajectory.standoff_m,)
    lib = load_or_build_library(info, scan.intrinsics, spec, tuple(distances), progress=progress)
    estimator = get_estimator("line2d", spec=spec)
    kin = ur5()
    n = len(scan.frames)
    middle = n // 2
    poses, scores, owners, match_times = [], [], [], []
    views: list[ViewEstimates] = []
    single = None
    for i in tqdm(range(n), desc="line2d", unit="frame", disable=not progress):
        frame = scan.load_frame(i)
        T_base_cam = kin.fk(frame.joints_rad) @ stage.T_tool_cam
        est, matches = estimator.estimate_frame(lib, frame.rgb, frame.depth_m, scan.intrinsics, T_base_cam)
        if spec.icp and est.best is not None:
            est = _icp_on_frame(est, frame, stage, scenario, model)
        match_times.append(est.time_s)
        for T, score in est.candidates:
            poses.append(T)
            scores.append(score)
            owners.append(i)
        views.append(ViewEstimates(i, frame.time_s, T_base_cam, [(T, s / 100.0) for T, s in est.candidates]))
        if i == middle:
            single = est
        if rlog:
            rlog.log_line2d_frame(i, frame.rgb, matches, lib)
    T_gt = np.asarray(scan.meta["objects"][scan.meta["target_instance_id"] - 1]["T_base_obj_gt"])
    single_entry = _entry(single, None, T_gt, model)
    single_entry.update(frames=[middle], templates=len(lib), template_build_s=lib.build_s)
    t0 = time.perf_counter()
    fused = ransac_se3(
        poses,
        scores,
        translation_threshold_m=spec.ransac_translation_threshold_m,
        rotation_threshold_rad=np.radians(spec.ransac_rotation_threshold_deg),
        min_inliers=spec.ransac_min_inliers,
        symmetries=symmetry_transforms(info),
    )
    ransac_s = time.perf_counter() - t0
    multi = Estimate(
        [] if fused.T_base_obj is None else [(fused.T_base_obj, fused.confidence)],
        float(np.sum(match_times)) + ransac_s,
        fused.no_estimate_reason,
        details={"ransac_s": ransac_s},
    )
    multi_entry = _entry(multi, None, T_gt, model)
    multi_entry.update(
        frames=sorted({owners[k] for k in fused.inliers}),
        frames_with_matches=len(set(owners)),
        estimates=len(poses),
        ransac_inliers=len(fused.inliers),
        match_time_per_frame_s=float(np.mean(match_times)),
        templates=len(lib),
    )
    if rlog:
        inlier_set = set(fused.inliers)
        rlog.log_line2d_estimates(poses, [k in inlier_set for k in range(len(poses))])
    return single_entry, multi_entry, views


def keyframe_views(
    stage: ReconstructionStage, scenario: Scenario, estimator, model: ModelCloud
) -> list[ViewEstimates]:
    """A 3D estimator's per-view estimates: its top candidates on every keyframe's own cloud."""
    views = []
    for index in stage.scan.meta["keyframes"]:
        obs, T_base_cam, time_s = frame_observation(stage, scenario, index)
        candidates = []
        if obs is not None:
            est = estimator.estimate(obs, model)
            candidates = [(T, float(np.clip(s, 0.0, 1.0))) for T, s in est.candidates[:3]]
        views.append(ViewEstimates(index, time_s, T_base_cam, candidates))
    return views


def fuse_views(
    views: list[ViewEstimates],
    names: list[str],
    scenario: Scenario,
    info,
    model: ModelCloud,
    T_gt: np.ndarray,
    *,
    line2d: bool,
) -> dict:
    """Each fusion strategy on the same per-view estimates: entries with the single/multi keys."""
    spec = scenario.estimation.line2d
    out = {}
    for name in names:
        cls = STRATEGIES[name]
        if name == "ransac":
            strategy = cls(
                translation_threshold_m=spec.ransac_translation_threshold_m,
                rotation_threshold_deg=spec.ransac_rotation_threshold_deg,
                min_inliers=spec.ransac_min_inliers if line2d else 3,
            )
        elif name == "particle":
            strategy = cls(seed=scenario.seed)
        else:
            strategy = cls()
        t0 = time.perf_counter()
        fused = strategy.fuse(views, symmetries=symmetry_transforms(info), diameter_m=info.diameter_m)
        est = Estimate(
            [] if fused.T_base_obj is None else [(fused.T_base_obj, fused.confidence)],
            time.perf_counter() - t0,
            fused.no_estimate_reason,
            details=fused.details,
        )
        entry = _entry(est, None, T_gt, model)
        entry["views"] = len(views)
        entry["views_with_estimates"] = sum(1 for v in views if v.candidates)
        out[name] = entry
    return out


def _icp_on_frame(
    est: Estimate, frame: Frame, stage: ReconstructionStage, scenario: Scenario, model: ModelCloud
) -> Estimate:
    """LINE-2D's optional refinement: ICP of the model onto the frame's segmented depth."""
    view = frame_view(
        frame,
        intr=stage.scan.intrinsics,
        T_tool_cam=stage.T_tool_cam,
        spec=scenario.reconstruction,
        segmentation=scenario.segmentation,
    )
    if view is None:
        return est
    cloud = view[3]
    d = model.info.diameter_m
    refined = select_and_polish(
        [T for T, _ in est.candidates],
        np.asarray(cloud.points),
        np.asarray(cloud.normals),
        model,
        coarse_m=(0.1 * d, 0.03 * d),
        fine_m=0.02 * d,
    )
    return Estimate(
        [(T, s) for (T, _, _), (_, s) in zip(refined, est.candidates, strict=False)], est.time_s, None
    )


# ---------------------------------------------------------------------------------------------
# Experiments


def run_compare(
    scenarios: list[Scenario],
    out_dir: Path,
    *,
    trials: int,
    workers: int = 2,
    executor: str = "local",
    sweep: str | None = None,
    estimators: list[str] | None = None,
    progress: bool = True,
    fusion: list[str] | None = None,
) -> tuple[list[dict], str]:
    """Repeated trials per scenario (and sweep value); writes trials/, summary.csv, table.md and
    the figures into ``out_dir``. Returns the summary rows and the markdown table."""
    from scanbot.evaluation import experiment, report

    if trials < 1:
        raise ScanbotError(f"--trials must be at least 1, got {trials}")
    if workers < 1:
        raise ScanbotError(f"--workers must be at least 1, got {workers}")
    if executor not in ("local", "ray"):
        raise ScanbotError(f"--executor must be 'local' or 'ray', got '{executor}'")
    names = list(estimators or scenarios[0].estimation.estimators)
    parse_estimator_list(",".join(names))
    parsed = experiment.parse_sweep(sweep, scenarios[0]) if sweep else None
    tasks, config = experiment.plan_tasks(scenarios, trials, parsed, names, fusion)
    out_dir = Path(out_dir)
    experiment.prepare_output(out_dir, config)
    handeyes: dict[str, dict] = {}
    for task in tasks:  # one calibration per variant, as on a real robot, cached on disk
        if task["label"] not in handeyes:
            base = scenario_from_dict({**task["scenario"], "seed": task["scenario"]["seed"] - task["trial"]})
            safe = experiment.trial_path(out_dir, task).parent.name
            handeyes[task["label"]], _ = ensure_handeye(base, out_dir / "calibration" / safe)
        task["handeye"] = handeyes[task["label"]]
    results = experiment.run_tasks(tasks, out_dir, workers=workers, executor=executor, progress=progress)
    rows = experiment.summarize(results)
    report.write_csv(rows, out_dir / "summary.csv")
    table = report.table_markdown(rows)
    failures = [r for r in results if r["failed"]]
    if failures:
        table += f"\n{len(failures)} trial(s) failed:\n" + "\n".join(
            f"- {r['label']} trial {r['trial']} (seed {r['seed']}): {r['error']}" for r in failures
        )
    (out_dir / "table.md").write_text(table + "\n")
    report.plot_histograms(rows, out_dir)
    if parsed:
        report.plot_sweep(rows, parsed.key, out_dir)
    return rows, table
