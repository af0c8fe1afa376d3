"""Experiments: repeated trials of the whole pipeline, the paper's statistics and ground truth.

A trial is scan -> reconstruction -> every estimator (single and multi view) with its own seed
(sensor noise, encoder noise and latency, vibration); the hand-eye calibration is done once per
scenario variant and shared, as on a real robot. Each trial's result is written as soon as it
finishes, so an interrupted experiment resumes where it stopped. Trials run in a local process
pool or as Ray tasks; both run the same function on the same seeds.
"""

from __future__ import annotations

import copy
import hashlib
import json
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from tqdm import tqdm

from scanbot.config import Scenario, scenario_from_dict
from scanbot.errors import ConfigError, OutputError, ScanbotError
from scanbot.scan_io import write_json_atomic

EXPERIMENT_FORMAT = "scanbot-experiment/1"
ENTRY_KEYS = (
    "T_base_obj",
    "rot_err_deg",
    "trans_err_mm",
    "add_s_mm",
    "mssd_mm",
    "success",
    "time_s",
    "no_estimate_reason",
)


# ---------------------------------------------------------------------------------------------
# Sweeps


def leaf_keys(data: dict, prefix: str = "") -> list[str]:
    """Dotted paths of every setting (lists of objects are indexed: objects.0.model)."""
    keys = []
    for k, v in data.items():
        path = f"{prefix}{k}"
        if isinstance(v, dict):
            keys.extend(leaf_keys(v, path + "."))
        elif isinstance(v, (list, tuple)) and v and isinstance(v[0], dict):
            for i, item in enumerate(v):
                keys.extend(leaf_keys(item, f"{path}.{i}."))
        else:
            keys.append(path)
    return keys


@dataclass(frozen=True)
class Sweep:
    key: str
    values: tuple[Any, ...]


def parse_sweep(text: str, scenario: Scenario) -> Sweep:
    """``KEY=V1,V2,...``: KEY a dotted setting path, values YAML scalars (or [..] lists)."""
    if "=" not in text:
        raise ConfigError(f"--sweep '{text}' must look like KEY=V1,V2 (e.g. encoders.latency_s=0,0.01,0.02)")
    key, _, raw = text.partition("=")
    valid = leaf_keys(scenario.to_dict())
    if key not in valid:
        raise ConfigError(f"--sweep: unknown key '{key}'; valid keys are: {', '.join(valid)}")
    values, depth, token = [], 0, ""
    for ch in raw + ",":  # split on commas outside brackets
        if ch == "," and depth == 0:
            if token.strip():
                values.append(yaml.safe_load(token))
            token = ""
            continue
        depth += ch == "["
        depth -= ch == "]"
        token += ch
    if not values:
        raise ConfigError(f"--sweep '{text}' gives no values")
    return Sweep(key, tuple(values))


def with_setting(scenario: Scenario, key: str, value: Any) -> Scenario:
    """The scenario with one dotted setting replaced, validated like a file."""
    data = copy.deepcopy(scenario.to_dict())
    node = data
    parts = key.split(".")
    for p in parts[:-1]:
        node = node[int(p)] if isinstance(node, list) else node[p]
    node[parts[-1]] = value
    return scenario_from_dict(data, source=f"--sweep {key}={value}")


# ---------------------------------------------------------------------------------------------
# One trial (runs in a worker process)


def run_trial(task: dict) -> dict:
    """Run one trial; never raises: a crash is returned as a failure with its error and seed."""
    t0 = time.perf_counter()
    try:
        from scanbot.pipeline import estimate_all, reconstruct_scan, scan_header
        from scanbot.scan_io import MemoryScan
        from scanbot.sim.scan import Scanner

        scenario = scenario_from_dict(task["scenario"], source=task["label"])
        scanner = Scanner(scenario)
        frames = list(scanner.frames())
        scan = MemoryScan.capture(scan_header(scenario, scanner), frames, scanner.world.intrinsics)
        stage = reconstruct_scan(scenario, scan, task["handeye"], handeye_source="experiment")
        payload = estimate_all(stage, scenario, list(task["estimators"]), fusion=task.get("fusion"))
        estimators = {}
        for name, modes in payload["estimators"].items():
            flat = {}
            for mode, entry in modes.items():
                if mode == "fusion":  # one row per strategy, beside single and multi
                    for strategy, e in entry.items():
                        flat[f"fusion:{strategy}"] = {
                            **{k: e.get(k) for k in ENTRY_KEYS},
                            "converged_after_frames": (e.get("details") or {}).get("converged_after_frames"),
                        }
                else:
                    flat[mode] = {k: entry.get(k) for k in ENTRY_KEYS}
            estimators[name] = flat
        return {
            **_task_id(task),
            "failed": False,
            "wall_s": time.perf_counter() - t0,
            "estimators": estimators,
            "model": payload["object"],
            "reconstruction": payload["reconstruction"],
            "T_base_obj_gt": stage.scan.meta["objects"][0]["T_base_obj_gt"],
        }
    except Exception as exc:  # noqa: BLE001 - recorded, the experiment goes on
        return {
            **_task_id(task),
            "failed": True,
            "wall_s": time.perf_counter() - t0,
            "error": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc(limit=8),
        }


def _task_id(task: dict) -> dict:
    return {k: task[k] for k in ("scenario_name", "label", "sweep_value", "trial", "seed")}


# ---------------------------------------------------------------------------------------------
# The experiment


def _fingerprint(config: dict) -> str:
    return hashlib.sha256(json.dumps(config, sort_keys=True, default=str).encode()).hexdigest()[:16]


def plan_tasks(
    scenarios: list[Scenario],
    trials: int,
    sweep: Sweep | None,
    estimators: list[str],
    fusion: list[str] | None = None,
) -> tuple[list[dict], dict]:
    """The trials to run and the experiment's configuration (its fingerprint guards resumes)."""
    variants = []
    for base in scenarios:
        if sweep is None:
            variants.append((base, base.name, None))
        else:
            for value in sweep.values:
                variants.append(
                    (with_setting(base, sweep.key, value), f"{base.name}@{sweep.key}={value}", value)
                )
    tasks = []
    for scenario, label, value in variants:
        for k in range(trials):
            seed = scenario.seed + k  # independent noise, encoder and vibration streams per trial
            tasks.append(
                {
                    "scenario": scenario.replace(seed=seed).to_dict(),
                    "scenario_name": scenario.name,
                    "label": label,
                    "sweep_value": value,
                    "trial": k,
                    "seed": seed,
                    "estimators": list(estimators),
                    "fusion": None if fusion is None else list(fusion),
                }
            )
    config = {
        "format": EXPERIMENT_FORMAT,
        "trials": trials,
        "estimators": list(estimators),
        "fusion": None if fusion is None else list(fusion),
        "sweep": None if sweep is None else {"key": sweep.key, "values": list(sweep.values)},
        "scenarios": [s.to_dict() for s in scenarios],
    }
    config["fingerprint"] = _fingerprint(config)
    return tasks, config


def trial_path(out_dir: Path, task: dict) -> Path:
    safe = "".join(c if c.isalnum() or c in "-_.=@" else "_" for c in task["label"])
    return out_dir / "trials" / safe / f"trial_{task['trial']:04d}.json"


def prepare_output(out_dir: Path, config: dict) -> None:
    """Refuse a directory holding a different experiment; resume one with the same config."""
    meta = out_dir / "experiment.json"
    if meta.is_file():
        try:
            existing = json.loads(meta.read_text()).get("fingerprint")
        except json.JSONDecodeError:
            existing = None
        if existing != config["fingerprint"]:
            raise OutputError(
                f"--out {out_dir} holds a different experiment (fingerprint {existing}, this one is "
                f"{config['fingerprint']}): choose another --out, or rerun with the same scenarios, trials, "
                "sweep and estimators to resume it"
            )
        return
    if out_dir.exists() and any(out_dir.iterdir()):
        raise OutputError(
            f"--out {out_dir} is not empty and holds no experiment.json: choose a new directory"
        )
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json_atomic(meta, config)


def run_tasks(
    tasks: list[dict], out_dir: Path, *, workers: int, executor: str, progress: bool = True
) -> list[dict]:
    """Run the tasks whose result file is missing; write each result when it arrives."""
    todo = [t for t in tasks if not trial_path(out_dir, t).is_file()]
    bar = tqdm(
        total=len(tasks), initial=len(tasks) - len(todo), desc="trials", unit="trial", disable=not progress
    )

    def store(result: dict, task: dict) -> None:
        path = trial_path(out_dir, task)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomic(path, result)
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


# ---------------------------------------------------------------------------------------------
# Statistics


def summarize(results: list[dict]) -> list[dict]:
    """One row per (variant, estimator, mode): the paper's deviation from the median and the
    ground-truth statistics."""
    from scanbot.evaluation.metrics import deviation_from_median, symmetry_transforms
    from scanbot.models import get_model

    groups: dict[tuple, list] = {}
    symmetries: dict[str, list] = {}
    failures: dict[str, int] = {}
    for r in results:
        if r["failed"]:
            failures[r["label"]] = failures.get(r["label"], 0) + 1
            continue
        if r["label"] not in symmetries:  # equivalent poses of a symmetric object are one result
            symmetries[r["label"]] = symmetry_transforms(get_model(r["model"])) if r.get("model") else None
        for name, modes in r["estimators"].items():
            for mode, e in modes.items():
                groups.setdefault((r["label"], r["scenario_name"], r["sweep_value"], name, mode), []).append(
                    e
                )
    rows = []
    for (label, scenario, value, name, mode), entries in groups.items():
        ok = [e for e in entries if e["T_base_obj"] is not None]
        row = {
            "variant": label,
            "scenario": scenario,
            "sweep_value": value,
            "estimator": name,
            "mode": mode,
            "trials": len(entries),
            "estimates": len(ok),
            "failed_trials": failures.get(label, 0),
        }
        if ok:
            dev = deviation_from_median([np.asarray(e["T_base_obj"]) for e in ok], symmetries.get(label))
            rot = np.array([e["rot_err_deg"] for e in ok])
            tr = np.array([e["trans_err_mm"] for e in ok])
            row.update(
                deviation_position_m=dev["position_m"],
                deviation_rotation=dev["rotation"],
                rot_err_deg_median=float(np.median(rot)),
                rot_err_deg_p95=float(np.percentile(rot, 95)),
                trans_err_mm_median=float(np.median(tr)),
                trans_err_mm_p95=float(np.percentile(tr, 95)),
                add_s_mm_median=float(np.median([e["add_s_mm"] for e in ok])),
                success_rate=float(np.mean([bool(e["success"]) for e in entries])),
                time_s_median=float(np.median([e["time_s"] for e in ok])),
                converged_after_frames_median=_median_or_none([e.get("converged_after_frames") for e in ok]),
                _position_deviations=dev["position_deviations_m"],
                _rotation_deviations=dev["rotation_deviations"],
            )
        rows.append(row)
    return rows


def _median_or_none(values: list) -> float | None:
    got = [v for v in values if v is not None]
    return float(np.median(got)) if got else None
