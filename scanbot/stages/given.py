"""The scan a command is given with --scan: a scanbot scan folder, a BOP scene or a ROS 2 bag
(read into OUT/scan first), opened and checked against the scenario before any work."""

from __future__ import annotations

from pathlib import Path

from scanbot.bop.scene import is_bop_scene, load_bop_scene
from scanbot.config import Scenario
from scanbot.config.scan_match import scenario_for_scan
from scanbot.errors import ScanbotError
from scanbot.models import check_models, get_model
from scanbot.rosbag.read import RECORDED, import_rosbag, is_rosbag
from scanbot.scan_io import load_scan
from scanbot.scenario_models import check_clutter, scenario_models
from scanbot.sim.clutter import drop_poses
from scanbot.sim.world import resting_pose


def check_scenario_models(scenario: Scenario) -> None:
    """The catalogue check every command runs before any work (scanbot.models.check_models), of
    the objects and the clutter's models, and that the clutter's distractors find their spots."""
    check_clutter(scenario)
    check_models(scenario_models(scenario))
    check_clutter_drops(scenario)


def check_clutter_drops(scenario: Scenario) -> None:
    """That the clutter's distractors find their spots at the scenario's seed (the drops only,
    without physics: a few ms), and that the target fits in the bin, so that too many, or too
    small a bin, are refused before a calibration or a scan."""
    if scenario.clutter.count or scenario.clutter.bin_size_xy_m is not None:
        target = scenario.target
        drop_poses(scenario, resting_pose(get_model(target.model), target.position_xy_m, target.rpy_deg))


def given_scan(scenario: Scenario, out_dir: Path, scan_dir: Path | None, obj_id: int | None):
    """The scan given with --scan, opened, with its folder and notes: a ROS 2 bag is first read
    into OUT/scan (scanbot.rosbag.read), which then is the scan."""
    if scan_dir is None:
        return None, None, []
    notes: list[str] = []
    if is_rosbag(scan_dir):
        if obj_id is not None:
            raise ScanbotError(
                "--obj-id chooses the target of a BOP scene; a bag's target is the scenario's first object"
            )
        scan_dir, notes = import_rosbag(scan_dir, scenario, Path(out_dir) / "scan")
    scan = open_scan(scan_dir, scenario, obj_id=obj_id)
    if scenario.segmentation.method == "truth" and not scan.has_truth:
        raise ScanbotError(
            f"segmentation.method: truth takes the target's pixels from the scan's ground truth, and {scan_dir} "
            "has none (a recording): use segmentation.method: colour (a target of one colour) or depth (a target "
            "standing out of the table or a cluttered bin)"
        )
    return scan, scan_dir, notes


def open_scan(scan_dir: Path, scenario: Scenario, *, obj_id: int | None = None):
    """A scan made earlier: scanbot's (scan.json), or a BOP scene directory (its keyframes spread
    as the scenario's ``trajectory.keyframes`` say)."""
    if is_bop_scene(scan_dir):
        return load_bop_scene(scan_dir, keyframes=scenario.trajectory.keyframes, obj_id=obj_id)
    if obj_id is not None:
        raise ScanbotError("--obj-id chooses the target of a BOP scene; a scanbot scan names its own target")
    return load_scan(scan_dir)


def matching_scenario(scenario: Scenario, given, scan_dir, use_scan_settings: bool) -> Scenario:
    """The scenario to process a given scan with (scanbot.config.scan_match): a BOP scene
    states no scan settings, so any scenario goes with it."""
    if given is None or not given.has_robot or RECORDED in given.meta:  # a recording states none either
        return scenario
    return scenario_for_scan(scenario, given.meta, scan_dir, use_scan_settings=use_scan_settings)


def check_scan_models(scenario: Scenario, scan) -> None:
    """The catalogue check: of the scenario's models, or of those of the scan given."""
    if scan is None:
        check_scenario_models(scenario)
    else:
        check_models([o["model"] for o in scan.meta["objects"]], scan.models_dir)
