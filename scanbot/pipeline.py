"""Stage wiring for the CLI: each function runs one pipeline stage end to end and writes its
outputs atomically."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from scanbot import __version__
from scanbot.config import Scenario
from scanbot.kinematics import ur5
from scanbot.models import load_mesh
from scanbot.robot_description import JOINT_NAMES
from scanbot.scan_io import DEPTH_SCALE_M, SCAN_FORMAT, ScanWriter, check_output_dir
from scanbot.sim.scan import Frame, Scanner
from scanbot.sim.world import TABLE_THICKNESS_M, World
from scanbot.viz.rerun_log import RerunLog


def scan_header(scenario: Scenario, scanner: Scanner) -> dict:
    world = scanner.world
    return {
        "format": SCAN_FORMAT,
        "scanbot_version": __version__,
        "fingerprint": scenario.fingerprint(),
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
    check_output_dir(out_dir, marker="scan.json", fingerprint=scenario.fingerprint(), what="scan")
    start = time.perf_counter()
    scanner = Scanner(scenario)
    world = scanner.world
    rlog = (
        RerunLog(rerun_path, recording_name=f"scan-{scenario.name}-{scenario.seed}") if rerun_path else None
    )
    seen = 0
    try:
        with ScanWriter(out_dir, header=scan_header(scenario, scanner)) as writer:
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
    except BaseException:
        if rlog:
            rlog.close(keep=False)
        raise
    if rlog:
        rlog.close()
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
