"""Running trials: one trial is scan -> reconstruction -> every estimator and fusion strategy,
with its own seed (sensor noise, encoder noise and latency, vibration); the hand-eye calibration
is done once per scenario variant and shared, as on a real robot. Each result is written as soon
as it arrives, so an interrupted experiment resumes where it stopped. Trials run in a local
process pool or as Ray tasks; both run the same function on the same seeds."""

from __future__ import annotations

import json
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

from tqdm import tqdm

from scanbot.config import scenario_from_dict, with_setting
from scanbot.errors import ScanbotError
from scanbot.experiments.plan import trial_path
from scanbot.io import write_json
from scanbot.stages.estimate import EstimationSetup, estimate_all
from scanbot.stages.reconstruct import reconstruct_scan
from scanbot.stages.scan import capture_scan

ENTRY_KEYS = (
    "T_base_obj",
    "rot_err_deg",
    "trans_err_mm",
    "add_s_mm",
    "mssd_mm",
    "mspd_px",
    "success",
    "time_s",
    "no_estimate_reason",
    "coarse",
)


def run_trial(task: dict) -> dict:
    """Run one trial; never raises: a crash is returned as a failure with its error and seed."""
    t0 = time.perf_counter()
    try:
        scenario = scenario_from_dict(task["scenario"], source=task["label"])
        if "estimation_processes" in task:
            scenario = with_setting(scenario, "estimation.processes", task["estimation_processes"])
        scan = capture_scan(scenario)
        rec = reconstruct_scan(
            scan,
            task["handeye"],
            calibration=scenario.calibration,
            segmentation=scenario.segmentation,
            reconstruction=scenario.reconstruction,
            handeye_source="experiment",
        )
        results = estimate_all(
            scan, rec, EstimationSetup.of(scenario), names=list(task["estimators"]), fusion=task.get("fusion")
        )
        return {
            **_task_id(task),
            "failed": False,
            "wall_s": time.perf_counter() - t0,
            "estimators": {name: flatten(modes) for name, modes in results.items()},
            "model": scan.target["model"],
            "image_width": scan.intrinsics.width,
            "reconstruction": {
                k: rec.report[k]
                for k in ("points", "mean_surface_distance_mm", "p95_surface_distance_mm", "completeness_2mm")
            },
            "T_base_obj_gt": scan.target["T_base_obj_gt"],
        }
    except Exception as exc:  # noqa: BLE001 - recorded, the experiment goes on
        return {
            **_task_id(task),
            "failed": True,
            "wall_s": time.perf_counter() - t0,
            "error": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc(limit=8),
        }


def flatten(modes: dict) -> dict:
    """An estimator's entries as trial rows: single, multi and one ``fusion:<strategy>`` each."""
    flat = {}
    for mode, entry in modes.items():
        if mode == "fusion":
            for strategy, e in entry.items():
                flat[f"fusion:{strategy}"] = {
                    **{k: e.get(k) for k in ENTRY_KEYS},
                    "converged_after_frames": (e.get("details") or {}).get("converged_after_frames"),
                }
        else:
            flat[mode] = {k: entry.get(k) for k in ENTRY_KEYS}
    return flat


def _task_id(task: dict) -> dict:
    return {k: task[k] for k in ("scenario_name", "label", "sweep_value", "trial", "seed")}


def run_tasks(
    tasks: list[dict], out_dir: Path, *, workers: int, executor: str, progress: bool = True
) -> list[dict]:
    """Run the tasks whose result file is missing; write each result when it arrives. Trials
    that run side by side (in processes of their own) start no estimation worker process: the
    cores are busy already, and each would pay its start-up."""
    todo = [t for t in tasks if not trial_path(out_dir, t).is_file()]
    if executor == "ray" or workers > 1:
        todo = [{**t, "estimation_processes": 0} for t in todo]
    bar = tqdm(
        total=len(tasks), initial=len(tasks) - len(todo), desc="trials", unit="trial", disable=not progress
    )

    def store(result: dict, task: dict) -> None:
        write_json(trial_path(out_dir, task), result)
        bar.update(1)

    if executor == "ray":
        try:
            import ray
        except ImportError:
            raise ScanbotError(
                "--executor ray needs Ray: pip install 'scanbot[ray]' (or use --executor local)"
            ) from None

        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False, ignore_reinit_error=True)
        try:
            remote = ray.remote(run_trial)
            pending = {remote.remote(t): t for t in todo}
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    store(ray.get(ref), pending.pop(ref))
        finally:
            ray.shutdown()
    elif workers <= 1:
        for t in todo:
            store(run_trial(t), t)
    else:
        # spawn: EGL contexts do not survive fork
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
            futures = {pool.submit(run_trial, t): t for t in todo}
            for future in as_completed(futures):
                store(future.result(), futures[future])
    bar.close()
    return [json.loads(trial_path(out_dir, t).read_text()) for t in tasks]
