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
from scanbot.experiments.shared import estimator_key, trial_groups
from scanbot.io import write_json
from scanbot.stages.estimate import EstimationSetup, estimate_all
from scanbot.stages.reconstruct import reconstruct_scan
from scanbot.stages.results import reference_frame, segmentation_summary
from scanbot.stages.scan import capture_scan

REPORT_KEYS = ("points", "mean_surface_distance_mm", "p95_surface_distance_mm", "completeness_2mm")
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
    return run_group([task])[0]


def run_group(tasks: list[dict]) -> list[dict]:
    """Run trials that share their scan and reconstruction (scanbot.experiments.shared: one
    upstream key): those once, then each trial's estimators, each estimator's entries computed
    once per estimator key and reused by the later trials whose key is the same. Never raises: a
    crash is returned as the failure of the trials it hit, with its error and seed. Each result
    says which of its stages were reused (``reused``)."""
    t0 = time.perf_counter()
    try:
        scenario = _scenario(tasks[0])
        scan = capture_scan(scenario)
        rec = reconstruct_scan(
            scan,
            tasks[0]["handeye"],
            calibration=scenario.calibration,
            segmentation=scenario.segmentation,
            reconstruction=scenario.reconstruction,
            handeye_source="experiment",
        )
    except Exception as exc:  # noqa: BLE001 - recorded, the experiment goes on
        return [_failure(task, exc, time.perf_counter() - t0) for task in tasks]
    shared_s = time.perf_counter() - t0
    entries: dict[str, dict] = {}  # estimator key -> that estimator's entries
    out = []
    for k, task in enumerate(tasks):
        t1 = time.perf_counter()
        try:
            scenario = _scenario(task)
            setup = EstimationSetup.of(scenario)
            keys = {name: estimator_key(task, name) for name in task["estimators"]}
            reused = [name for name, key in keys.items() if key in entries]
            missing = [name for name in task["estimators"] if name not in reused]
            if missing:  # in one estimation, as a trial alone runs them (the same entries: tested)
                fresh = estimate_all(scan, rec, setup, names=missing, fusion=task.get("fusion"))
                entries.update({keys[name]: fresh[name] for name in missing})
            results = {name: entries[keys[name]] for name in task["estimators"]}
        except Exception as exc:  # noqa: BLE001 - recorded, the experiment goes on
            out.append(_failure(task, exc, time.perf_counter() - t1 + (shared_s if k == 0 else 0.0)))
            continue
        out.append(
            {
                **_task_id(task),
                "failed": False,
                # the trial's own time: the shared stages count for the trial that computed them
                "wall_s": time.perf_counter() - t1 + (shared_s if k == 0 else 0.0),
                "reused": {"scan": k > 0, "reconstruction": k > 0, "estimators": reused},
                "estimators": {name: flatten(modes) for name, modes in results.items()},
                "model": scan.target["model"],
                "image_width": scan.intrinsics.width,
                "reconstruction": {key: rec.report[key] for key in REPORT_KEYS},
                "segmentation": segmentation_summary(scenario, rec.report),
                "single_frame": reference_frame(scan, scenario.estimation),
                "T_base_obj_gt": scan.target["T_base_obj_gt"],
            }
        )
    return out


def _scenario(task: dict):
    scenario = scenario_from_dict(task["scenario"], source=task["label"])
    if "estimation_processes" in task:
        scenario = with_setting(scenario, "estimation.processes", task["estimation_processes"])
    return scenario


def _failure(task: dict, exc: Exception, wall_s: float) -> dict:
    return {
        **_task_id(task),
        "failed": True,
        "wall_s": wall_s,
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
            # whether another pose fitted the views as well (scanbot.estimators.hypotheses.evidence_report)
            flat[mode] = {**{k: entry.get(k) for k in ENTRY_KEYS}, "ambiguous": _ambiguous(entry)}
    return flat


def _ambiguous(entry: dict) -> bool | None:
    """The entry's ambiguity flag; None where its estimator ranks no ICP hypotheses."""
    flag = (entry.get("details") or {}).get("ambiguous")
    return None if flag is None else bool(flag)


def _task_id(task: dict) -> dict:
    return {k: task[k] for k in ("scenario_name", "label", "sweep_value", "trial", "seed")}


def run_tasks(
    tasks: list[dict],
    out_dir: Path,
    *,
    workers: int,
    executor: str,
    progress: bool = True,
    share: bool = True,
) -> tuple[list[dict], dict]:
    """Run the tasks whose result file is missing, those sharing a scan as one group
    (run_group; with ``share`` off, each alone); write each result when its group is done.
    Returns every task's result, and what the trials run now computed and reused
    (reuse_summary). Groups that run side by side (in processes of their own) start no
    estimation worker process: the cores are busy already, and each would pay its start-up."""
    ran: list[dict] = []
    todo = [t for t in tasks if not trial_path(out_dir, t).is_file()]
    if executor == "ray" or workers > 1:
        todo = [{**t, "estimation_processes": 0} for t in todo]
    groups = trial_groups(todo) if share else [[t] for t in todo]
    bar = tqdm(
        total=len(tasks), initial=len(tasks) - len(todo), desc="trials", unit="trial", disable=not progress
    )

    def store(results: list[dict], group: list[dict]) -> None:
        for result, task in zip(results, group, strict=True):
            write_json(trial_path(out_dir, task), result)
        ran.extend(results)
        bar.update(len(group))

    if executor == "ray":
        try:
            import ray
        except ImportError:
            raise ScanbotError(
                "--executor ray needs Ray: pip install 'scanbot[ray]' (or use --executor local)"
            ) from None

        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False, ignore_reinit_error=True)
        try:
            remote = ray.remote(run_group)
            pending = {remote.remote(g): g for g in groups}
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    store(ray.get(ref), pending.pop(ref))
        finally:
            ray.shutdown()
    elif workers <= 1:
        for g in groups:
            store(run_group(g), g)
    else:
        # spawn: EGL contexts do not survive fork
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
            futures = {pool.submit(run_group, g): g for g in groups}
            for future in as_completed(futures):
                store(future.result(), futures[future])
    bar.close()
    return [json.loads(trial_path(out_dir, t).read_text()) for t in tasks], reuse_summary(ran)


def reuse_summary(results: list[dict]) -> dict:
    """How much of the trials' work was computed and how much reused, per stage (of the trials
    that succeeded; ``trials`` and ``failed`` count every trial run)."""
    ok = [r for r in results if not r["failed"]]
    estimator_runs = sum(len(r["estimators"]) for r in ok)
    estimator_reused = sum(len(r["reused"]["estimators"]) for r in ok)
    scans_reused = sum(r["reused"]["scan"] for r in ok)
    return {
        "trials": len(results),
        "failed": len(results) - len(ok),
        "scan_and_reconstruction": {"computed": len(ok) - scans_reused, "reused": scans_reused},
        "estimators": {"computed": estimator_runs - estimator_reused, "reused": estimator_reused},
    }


def reuse_line(reuse: dict) -> str:
    """reuse_summary in one line, as compare prints it."""
    if not reuse["trials"]:
        return "no trial ran: each had its result already"
    scans, estimators = reuse["scan_and_reconstruction"], reuse["estimators"]
    failed = f" ({reuse['failed']} failed)" if reuse["failed"] else ""
    return (
        f"{reuse['trials']} trials ran{failed}: scan and reconstruction computed {scans['computed']}, "
        f"reused {scans['reused']}; estimators computed {estimators['computed']}, reused {estimators['reused']}"
    )
