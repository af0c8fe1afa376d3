"""One function per command: claim the output, open the recording, run the stages, write the
results atomically. The CLI parses arguments and calls these; so can a script."""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scanbot.calibration import HandEyeResult, T_tool_cam_for_pipeline, load_handeye, write_handeye
from scanbot.config import Scenario, to_yaml
from scanbot.errors import ScanbotError
from scanbot.estimators import parse_estimator_list
from scanbot.io import atomic_path, claim_dir, claim_result_dir, digest, read_json, write_json
from scanbot.lazy import import_open3d
from scanbot.models import get_model
from scanbot.perception.depth_segment import for_target
from scanbot.perception.views import ViewSource
from scanbot.rosbag.read import RECORDED, recorded_handeye
from scanbot.scan_io import ScanRecord, load_scan
from scanbot.sim.scan import keyframe_indices
from scanbot.sim.world import intrinsics_of
from scanbot.stages.calibrate import ensure_handeye, run_calibration
from scanbot.stages.estimate import Estimation, EstimationSetup, estimation_pool
from scanbot.stages.given import check_scan_models, check_scenario_models, given_scan, matching_scenario
from scanbot.stages.reconstruct import ReconstructionResult, reconstruct_scan
from scanbot.stages.results import results_payload
from scanbot.stages.scan import ScanSummary, record_scan
from scanbot.timing import Timings
from scanbot.viz.blueprint import run_blueprint, scan_blueprint
from scanbot.viz.framing import Framing
from scanbot.viz.rerun_log import RerunLog, optional_recording
from scanbot.viz.stage_log import log_recorded_scan

# the "calibration" of a BOP scene: none, its frames state their camera poses
STATED_POSES = {"T_tool_cam": np.eye(4).tolist(), "T_tool_cam_true": np.eye(4).tolist(), "fingerprint": None}
# what a run directory holds; evaluation/ is `scanbot evaluate RUN_DIR`'s, kept across re-runs
RUN_ENTRIES = (
    "calibration",
    "scan",
    "reconstruction.json",
    "reconstruction.ply",
    "results.json",
    "evaluation",
)


def config(scenario: Scenario) -> str:
    """``scanbot config``: the resolved scenario as YAML, its models checked in the catalogue
    (as every command that would run it checks them)."""
    check_scenario_models(scenario)
    return to_yaml(scenario)


def scan(
    scenario: Scenario,
    out_dir: Path,
    *,
    rerun_path: Path | None = None,
    progress: bool = True,
    rerun_all_frames: bool = False,
) -> ScanSummary:
    """``scanbot scan``: simulate the scan into ``out_dir`` (refused when it holds anything but
    the same scan)."""
    out_dir = Path(out_dir)
    claim_result_dir(out_dir, marker="scan.json", fingerprint=scenario.scan_fingerprint(), what="scan")
    check_scenario_models(scenario)
    with optional_recording(rerun_path, "scan", scenario, all_frames=rerun_all_frames) as rlog:
        summary = record_scan(scenario, out_dir, rlog=rlog, progress=progress)
        if rlog:
            rlog.rec.send_blueprint(scan_blueprint(_framing(summary.scan)))
        return summary


def calibrate(
    scenario: Scenario, out_dir: Path, *, method: str | None = None, rerun_path: Path | None = None
) -> HandEyeResult:
    """``scanbot calibrate``: simulate the board views, solve the hand-eye transform, write
    ``out_dir/handeye.json``."""
    claim_dir(out_dir, owned={"handeye.json"}, what="calibration")
    with optional_recording(rerun_path, "calibrate", scenario) as rlog:
        result = run_calibration(scenario, method=method, rlog=rlog)
    write_handeye(result.to_dict(), Path(out_dir) / "handeye.json")
    return result


@dataclass
class Reconstructed:
    scan: object
    result: ReconstructionResult
    notes: list[str] = field(default_factory=list)


def reconstruct(
    scenario: Scenario,
    out_dir: Path,
    *,
    scan_dir: Path | None = None,
    obj_id: int | None = None,
    handeye_path: Path | None = None,
    rerun_path: Path | None = None,
    progress: bool = True,
    rerun_all_frames: bool = False,
    use_scan_settings: bool = False,
) -> tuple[dict, list[str]]:
    """``scanbot reconstruct``: calibrate (cached), scan (unless given: a scanbot scan or a BOP
    scene, ``obj_id`` its target), reconstruct; writes reconstruction.ply/.json. Returns the
    report and the notes."""
    out_dir = Path(out_dir)
    claim_dir(out_dir, owned=RUN_ENTRIES, what="reconstruction")
    with optional_recording(rerun_path, "reconstruct", scenario, all_frames=rerun_all_frames) as rlog:
        done = reconstruction_in(
            scenario, out_dir, scan_dir=scan_dir, obj_id=obj_id, handeye_path=handeye_path, rlog=rlog,
            progress=progress, use_scan_settings=use_scan_settings,
        )  # fmt: skip
        if rlog:
            rlog.rec.send_blueprint(scan_blueprint(_framing(done.scan, done.result.reconstruction)))
    return done.result.report, done.notes


def run(
    scenario: Scenario,
    out_dir: Path,
    *,
    scan_dir: Path | None = None,
    obj_id: int | None = None,
    estimators: list[str] | None = None,
    fusion: list[str] | None = None,
    rerun_path: Path | None = None,
    progress: bool = True,
    rerun_all_frames: bool = False,
    worker: ProcessPoolExecutor | None = None,
    use_scan_settings: bool = False,
) -> tuple[dict, list[str]]:
    """``scanbot run``, the main job: calibration (cached) -> scan -> reconstruction -> every
    estimator, single and multi view, and every fusion strategy; writes results.json. The same
    command again into the same ``out_dir`` reuses what still matches and replaces the rest.
    With ``scan_dir`` (a scanbot scan or a BOP scene, ``obj_id`` its target) nothing is scanned;
    a scanbot scan made with other scan settings is refused unless ``use_scan_settings``, which
    runs (and reports) it under its own scenario name, seed and scan settings.
    ``worker``: the estimation's worker process, spawned beforehand
    (scanbot.stages.worker_process.spawned, which stops it should the run fail before its
    estimation starts); the estimation uses it and shuts it down.

    The stages overlap where their data allow it: each frame's estimates run while the next
    frames render (the point-cloud estimators in the estimation's worker process), and the
    fusions beside the reconstruction."""
    if estimators is not None:
        parse_estimator_list(",".join(estimators))  # unknown names fail before any work
    out_dir = Path(out_dir)
    timings = Timings()
    with timings.measure("check_s"):
        claim_dir(out_dir, owned=RUN_ENTRIES, what="run")
        given, scan_dir, bag_notes = given_scan(scenario, out_dir, scan_dir, obj_id)
        scenario = matching_scenario(scenario, given, scan_dir, use_scan_settings)
        check_scan_models(scenario, given)
    setup = EstimationSetup.of(scenario)
    recording = optional_recording(rerun_path, "run", scenario, all_frames=rerun_all_frames)
    with recording as rlog, estimation_pool(setup, worker) as pool:
        with timings.measure("calibration_s"):
            handeye, source = _handeye(scenario, out_dir, None, given)
        T_tool_cam = T_tool_cam_for_pipeline(scenario.calibration, handeye)
        if given is None:
            intrinsics, model = intrinsics_of(scenario), (scenario.target.model, None)
            keep = set(keyframe_indices(scenario.trajectory.frames, scenario.trajectory.keyframes))
        else:
            intrinsics, model = given.intrinsics, (given.target["model"], given.models_dir)
            keep = set(given.keyframes)
        views = ViewSource(
            intrinsics=intrinsics,
            T_tool_cam=T_tool_cam,
            segmentation=for_target(scenario.segmentation, get_model(*model).diameter_m),
            reconstruction=scenario.reconstruction,
            keep=keep,
        )
        estimation = Estimation(
            setup,
            model_name=model[0],
            models_dir=model[1],
            intrinsics=intrinsics,
            views=views,
            pool=pool,
            names=estimators,
            fusion=fusion,
            progress=progress,
            timings=timings,
        )

        def on_frame(frame) -> None:  # estimates on this frame while the next ones render
            views.feed(frame)
            estimation.submit_view(frame.index, is_keyframe=frame.is_keyframe, frame=frame)

        with timings.measure("scan_s"):
            scan_dir, scan, notes = _scan(
                scenario, out_dir, scan_dir, progress, on_frame=on_frame, rlog=rlog,
                shown_T_tool_cam=T_tool_cam, given=given,
            )  # fmt: skip
        views.load = scan.load_frame
        estimation.submit_scan(scan)  # what the scan did not feed (a scan given)
        estimation.submit_fusion(scan)  # each estimator's fusions, beside the reconstruction
        with timings.measure("reconstruction_s"):
            result = _reconstruct(scenario, out_dir, scan, scan_dir, handeye, source, rlog, views=views)
        with timings.measure("estimation_s"):
            results = estimation.finish(scan, result, rlog=rlog)
        payload = results_payload(scenario, scan, result, results)
        payload["timings"] = dict(timings)
        write_json(out_dir / "results.json", payload)
        notes = [*bag_notes, f"hand-eye calibration: {source}", *notes, *result.notes]
        if rlog:
            for note in notes:
                rlog.text(note, frame=0)
            image = [n for n, e in estimation.estimators.items() if e.views == "frames"]
            strategies = list(dict.fromkeys(s for e in results.values() for s in e.get("fusion", {})))
            rlog.rec.send_blueprint(
                run_blueprint(
                    Framing.of(scan, estimation.info, result.reconstruction), list(results), image, strategies
                )
            )
    return payload, notes


def _framing(scan, reconstruction=None) -> Framing:
    """What a scan's recording is framed on (its target object, cameras and robot)."""
    return Framing.of(scan, get_model(scan.target["model"], scan.models_dir), reconstruction)


def reconstruction_in(
    scenario: Scenario,
    out_dir: Path,
    *,
    scan_dir: Path | None = None,
    obj_id: int | None = None,
    handeye_path: Path | None = None,
    rlog: RerunLog | None,
    progress: bool,
    use_scan_settings: bool = False,
) -> Reconstructed:
    """The calibration, the scan and the reconstruction of a run directory, each reused when its
    fingerprint still matches; reconstruction.ply/.json written. The catalogue check runs
    first (on the models of the scan given, or of the scenario)."""
    given, scan_dir, bag_notes = given_scan(scenario, out_dir, scan_dir, obj_id)
    scenario = matching_scenario(scenario, given, scan_dir, use_scan_settings)
    check_scan_models(scenario, given)
    handeye, source = _handeye(scenario, out_dir, handeye_path, given)
    T_tool_cam = T_tool_cam_for_pipeline(scenario.calibration, handeye)
    scan_dir, scan, notes = _scan(
        scenario, out_dir, scan_dir, progress, rlog=rlog, shown_T_tool_cam=T_tool_cam, given=given
    )
    result = _reconstruct(scenario, out_dir, scan, scan_dir, handeye, source, rlog)
    return Reconstructed(scan, result, [*bag_notes, f"hand-eye calibration: {source}", *notes, *result.notes])


def _reconstruct(
    scenario: Scenario,
    out_dir: Path,
    scan,
    scan_dir: Path,
    handeye: dict,
    source: str,
    rlog: RerunLog | None,
    *,
    views: ViewSource | None = None,
) -> ReconstructionResult:
    """The reconstruction of a scan with a calibration; reconstruction.ply/.json written.
    ``views``: the run's views, whose keyframe segmentations it shares."""
    result = reconstruct_scan(
        scan,
        handeye,
        calibration=scenario.calibration,
        segmentation=scenario.segmentation,
        reconstruction=scenario.reconstruction,
        handeye_source=source,
        rlog=rlog,
        views=views,
    )
    if (
        scan.has_robot
        and RECORDED not in scan.meta
        and scan.meta.get("fingerprint") != scenario.scan_fingerprint()
    ):
        result.notes.insert(
            0, f"the scan in {scan_dir} was made with other scan settings than {scenario.name}"
        )
    result.report = {
        "fingerprint": _reconstruction_fingerprint(scenario, scan.meta["fingerprint"], handeye),
        "scan_dir": os.path.relpath(scan_dir, out_dir),
        "scenario": scenario.name,
        "seed": scenario.seed,
        **result.report,
    }
    _write_ply(out_dir / "reconstruction.ply", result)
    write_json(out_dir / "reconstruction.json", result.report)
    return result


def _handeye(scenario: Scenario, out_dir: Path, handeye_path: Path | None, scan=None) -> tuple[dict, str]:
    if scan is not None and RECORDED in scan.meta and handeye_path is None:
        return recorded_handeye(scan.meta), "the bag's /tf_static (the cell's calibration)"
    if scan is not None and not scan.has_robot:
        if handeye_path is not None:
            raise ScanbotError("--handeye does not apply to a BOP scene: it states its camera poses")
        return STATED_POSES, "none: the BOP scene states its camera poses (cam_R_w2c, cam_t_w2c)"
    if handeye_path is not None:
        handeye = load_handeye(handeye_path)
        if handeye is None:
            raise ScanbotError(
                f"--handeye {handeye_path} is not a handeye.json written by 'scanbot calibrate'"
            )
        return handeye, os.path.relpath(handeye_path, out_dir)
    return ensure_handeye(scenario, out_dir / "calibration" / "handeye.json", relative_to=out_dir)


def _scan(
    scenario: Scenario,
    out_dir: Path,
    scan_dir: Path | None,
    progress: bool,
    *,
    on_frame=None,
    rlog: RerunLog | None = None,
    shown_T_tool_cam=None,
    given=None,
) -> tuple[Path, ScanRecord, list[str]]:
    """The scan to use: the given one (``given``: already opened), or OUT/scan (reused when it
    matches, else made). The recording gets the scan either way, its camera hung at
    ``shown_T_tool_cam``."""
    notes: list[str] = []
    if given is not None:
        if rlog:
            log_recorded_scan(rlog, given, scenario, shown_T_tool_cam)
        return Path(scan_dir), given, notes
    if scan_dir is None:
        scan_dir = out_dir / "scan"
        existing = read_json(scan_dir / "scan.json")
        if existing is None or existing.get("fingerprint") != scenario.scan_fingerprint():
            if existing is not None:
                notes.append(f"the scan in {scan_dir} was made with other settings: scanned again")
            summary = record_scan(
                scenario,
                scan_dir,
                progress=progress,
                on_frame=on_frame,
                rlog=rlog,
                shown_T_tool_cam=shown_T_tool_cam,
            )
            return scan_dir, summary.scan, notes
        notes.append(f"reusing the scan in {scan_dir}")
    scan = load_scan(scan_dir)
    if rlog:
        log_recorded_scan(rlog, scan, scenario, shown_T_tool_cam)
    return Path(scan_dir), scan, notes


def _reconstruction_fingerprint(scenario: Scenario, scan_fp: str, handeye: dict) -> str:
    d = scenario.to_dict()
    return digest(
        {
            "scan": scan_fp,
            "handeye": handeye.get("fingerprint"),
            "T_tool_cam": handeye["T_tool_cam"],
            "segmentation": d["segmentation"],
            "reconstruction": d["reconstruction"],
            "use_truth": scenario.calibration.use_truth,
            "inject_error": d["calibration"]["inject_error"],
        }
    )


def _write_ply(path: Path, result: ReconstructionResult) -> None:
    o3d = import_open3d()
    with atomic_path(path, suffix=".ply") as tmp:
        if not o3d.io.write_point_cloud(str(tmp), result.reconstruction.to_point_cloud(), write_ascii=False):
            raise ScanbotError(f"could not write {path}: check the disk and the folder's permissions")
