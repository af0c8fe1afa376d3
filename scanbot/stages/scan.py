"""The scan stage: simulate the pre-scan of a scenario's world, to a scan directory (frames
written as they arrive) or into memory (experiments)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from scanbot import __version__
from scanbot.config import Scenario
from scanbot.robot_description import JOINT_NAMES
from scanbot.scan_io import DEPTH_SCALE_M, SCAN_FORMAT, MemoryScan, ScanRecord, ScanWriter
from scanbot.sim.scan import Frame, Scanner
from scanbot.viz.rerun_log import RerunLog
from scanbot.viz.stage_log import log_scene, scene_colours


def scan_header(scenario: Scenario, scanner: Scanner) -> dict:
    """scan.json without its frames: what the scan was made of, and the ground truth."""
    world = scanner.world
    return {
        "format": SCAN_FORMAT,
        "scanbot_version": __version__,
        "fingerprint": scenario.scan_fingerprint(),
        "scenario": scenario.name,
        "seed": scenario.seed,
        "config": scenario.to_dict(),
        "intrinsics": scanner.device.believed.to_dict(),  # what the pipeline works with
        "intrinsics_true": world.intrinsics.to_dict(),  # what the camera rendered with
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
    warnings: list[str] = field(default_factory=list)
    scan: ScanRecord | None = None  # the scan written, its images still in memory


def record_scan(
    scenario: Scenario,
    out_dir: Path,
    *,
    rlog: RerunLog | None = None,
    progress: bool = True,
    on_frame: Callable[[Frame], None] | None = None,
    shown_T_tool_cam: np.ndarray | None = None,
) -> ScanSummary:
    """Simulate the scan and write it to ``out_dir`` (layout in scanbot/scan_io.py), replacing
    what is there; the caller decides whether ``out_dir`` may be used. ``on_frame`` receives
    each frame as the scan will read it back, as soon as it is captured (so that work on it can
    run while the next frames render). In the recording, the camera hangs at ``shown_T_tool_cam``
    (the calibrated hand-eye transform a run uses; default: the true one)."""
    start = time.perf_counter()
    scanner = Scanner(scenario)
    world = scanner.world
    seen = 0
    header = scan_header(scenario, scanner)
    with ScanWriter(Path(out_dir), header=header) as writer:
        if rlog:
            log_scene(
                rlog,
                intrinsics=scanner.device.believed,
                T_tool_cam=world.T_tool_cam if shown_T_tool_cam is None else shown_T_tool_cam,
                objects=header["objects"],
                table_spec=scenario.table,
                colors=scene_colours(scenario, len(header["objects"])),
                target_id=header["target_instance_id"],
                clutter=scenario.clutter,
            )
        bar = tqdm(
            scanner.frames(), total=len(scanner.times_s), desc="scan", unit="frame", disable=not progress
        )
        for frame in bar:
            stored = writer.add(frame)
            if on_frame is not None:
                on_frame(stored)
            seen += bool((frame.mask == world.target.instance_id).any())
            if rlog:
                rlog.log_scan_frame(stored, keyframe=stored.is_keyframe)
        record = writer.commit()
    n = len(scanner.times_s)
    warnings = [f"the target is out of view in {n - seen} of {n} frames"] if seen < n else []
    return ScanSummary(Path(out_dir), n, seen, time.perf_counter() - start, warnings, record)


def capture_scan(scenario: Scenario) -> MemoryScan:
    """The scan held in memory, with no PNG round trip (experiments)."""
    scanner = Scanner(scenario)
    frames = list(scanner.frames())
    return MemoryScan.capture(scan_header(scenario, scanner), frames, scanner.device.believed)
