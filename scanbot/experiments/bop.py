"""An experiment (``scanbot compare``) and BOP: every trial's scan as one scene of a BOP dataset
(``scanbot export-bop EXP_DIR``), and an external method's BOP19 results on those scenes as rows
of compare's summary (``scanbot compare --bop-results``).

Scene k of the dataset is the k-th trial in the experiment's plan (variants in order, then trials),
simulated again from its scenario and seed (a scan is deterministic in them; the object's true
pose is checked against the trial's result file), written as ``scanbot export-bop`` writes a scan. The external method is judged per trial on the
trial's single-view frame (the frame scanbot's own single-view estimates are judged on), with the
metric code of ``scanbot run``: its rows are the summary's ``single`` mode.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from tqdm import tqdm

from scanbot.bop.evaluate import SceneTruth
from scanbot.bop.export import (
    EXPORT_FORMAT,
    BopError,
    ExportSummary,
    camera_json,
    dataset_name,
    write_models,
    write_scene,
)
from scanbot.bop.results_csv import BopEstimate, BopResultsError, read_bop_results
from scanbot.bop.scene import load_bop_scene
from scanbot.calibration import T_tool_cam_for_pipeline, load_handeye
from scanbot.config import scenario_from_dict
from scanbot.experiments.plan import Sweep, plan_tasks, safe_label, trial_path
from scanbot.io import atomic_path, claim_dir, read_json, write_json
from scanbot.models import get_model
from scanbot.progress import status
from scanbot.stages.results import NO_ERRORS, reference_frame
from scanbot.stages.scan import capture_scan

ENTRIES = ("models", "camera.json", "test", "test_targets_bop19.json", "export.json")


def is_experiment(path: Path) -> bool:
    return (Path(path) / "experiment.json").is_file()


def experiment_tasks(exp_dir: Path) -> tuple[list[dict], dict]:
    """The experiment's trials, planned again from experiment.json (its fingerprint must match)."""
    config = read_json(Path(exp_dir) / "experiment.json")
    if config is None:
        raise BopError(f"{exp_dir}/experiment.json is unreadable: run `scanbot compare` into it again")
    sweep = config.get("sweep")
    tasks, planned = plan_tasks(
        [scenario_from_dict(s, source=f"{exp_dir}/experiment.json") for s in config["scenarios"]],
        config["trials"],
        None if sweep is None else Sweep(sweep["key"], tuple(sweep["values"])),
        config["estimators"],
        config.get("fusion"),
    )
    if planned["fingerprint"] != config.get("fingerprint"):
        raise BopError(
            f"{exp_dir}/experiment.json was written by another scanbot version (its plan does not match "
            "it): run the experiment again with this one"
        )
    return tasks, config


def export_experiment(
    exp_dir: Path, out_dir: Path, *, dataset: str | None = None, progress: bool = True
) -> ExportSummary:
    """``scanbot export-bop EXP_DIR``: every trial of the experiment as a scene of split test."""
    exp_dir, out_dir = Path(exp_dir), Path(out_dir)
    dataset = dataset_name(dataset)
    tasks, config = experiment_tasks(exp_dir)
    claim_dir(out_dir, owned=ENTRIES, what="BOP export")
    handeyes = {}
    for task in tasks:
        path = exp_dir / "calibration" / safe_label(task["label"]) / "handeye.json"
        handeyes[task["label"]] = load_handeye(path)
        if handeyes[task["label"]] is None:
            raise BopError(f"{path} is missing: run the `scanbot compare` of {exp_dir} first")
    names = sorted({o["model"] for t in tasks for o in t["scenario"]["objects"]})
    models = {name: get_model(name) for name in names}
    summary = ExportSummary(out_dir, dataset, 0, names)
    scenes, targets = [], []
    status(
        f"an experiment keeps no images: simulating the scans of its {len(tasks)} trials again "
        "(the same seeds give the same frames; checked against each trial's ground truth)"
    )
    with atomic_path(out_dir) as tmp:
        write_models(tmp / "models", models.values())
        for scene_id, task in enumerate(tqdm(tasks, desc="export", unit="trial", disable=not progress)):
            scenario = scenario_from_dict(task["scenario"], source=task["label"])
            scan = capture_scan(scenario)
            _check_same_scan(scan, trial_path(exp_dir, task))
            if scene_id == 0:
                write_json(tmp / "camera.json", camera_json(scan))
            T_tool_cam = T_tool_cam_for_pipeline(scenario.calibration, handeyes[task["label"]])
            targets += write_scene(tmp / "test" / f"{scene_id:06d}", scan, models, T_tool_cam, scene_id)
            summary.frames += len(scan.frames)
            scenes.append({"scene_id": scene_id, **{k: task[k] for k in ("label", "trial", "seed")}})
        write_json(tmp / "test_targets_bop19.json", targets)
        write_json(
            tmp / "export.json",
            {"format": EXPORT_FORMAT, "dataset": dataset, "source": exp_dir.resolve().name,
             "experiment_fingerprint": config["fingerprint"], "scenes": scenes},
        )  # fmt: skip
    summary.notes.append(f"{len(tasks)} trials as scenes 0 to {len(tasks) - 1} (export.json lists them)")
    return summary


def _check_same_scan(scan, trial_file: Path) -> None:
    """The object's true pose of the scan simulated again is the trial's (where the trial has
    run): a scan made by another scanbot version, or from another scene, is refused."""
    trial = read_json(trial_file)
    if trial is None or trial.get("failed") or "T_base_obj_gt" not in trial:
        return
    if not np.allclose(scan.T_base_obj_gt, np.asarray(trial["T_base_obj_gt"]), atol=1e-12):
        raise BopError(
            f"the scan simulated again for {trial_file} is not the one the trial ran on: the experiment "
            "was made with another scanbot version; run it again"
        )


def method_name(csv_path: Path) -> str:
    """BOP19 result files are named {method}_{dataset}-{split}.csv."""
    return Path(csv_path).stem.split("_")[0]


def read_external(
    csv_paths: list[Path], dataset_dir: Path, config: dict, estimators: list[str]
) -> dict[str, dict[int, list[BopEstimate]]]:
    """Each CSV's rows per scene, checked before any trial runs: the dataset must be this
    experiment's export, every row a scene, image and object of it, t in mm."""
    export = read_json(Path(dataset_dir) / "export.json") or {}
    if export.get("experiment_fingerprint") != config["fingerprint"]:
        raise BopError(
            f"--bop-dataset {dataset_dir} is not the BOP export of this experiment: run "
            "`scanbot export-bop EXP_DIR --out DIR` on it and pass that DIR"
        )
    n_scenes = len(export["scenes"])
    out: dict[str, dict[int, list[BopEstimate]]] = {}
    for path in csv_paths:
        name = method_name(path)
        if name in estimators or name in out:
            raise BopError(
                f"{Path(path).name}: method '{name}' is already a row of the summary: rename the file "
                "({method}_{dataset}-test.csv)"
            )
        per_scene: dict[int, list[BopEstimate]] = {}
        for e in read_bop_results(path):
            if not 0 <= e.scene_id < n_scenes:
                raise BopResultsError(
                    f"{Path(path).name}:{e.line}: scene_id {e.scene_id} is not a trial of the experiment "
                    f"(scenes 0 to {n_scenes - 1})"
                )
            per_scene.setdefault(e.scene_id, []).append(e)
        out[name] = per_scene
    return out


def judge_external(
    external: dict[str, dict[int, list[BopEstimate]]], dataset_dir: Path, tasks: list[dict]
) -> dict[str, list[dict]]:
    """Per method, per trial (scene), its ``single`` entry: the best-scored estimate of the target
    on the trial's single-view frame, judged like scanbot's own."""
    judged: dict[str, list[dict]] = {name: [] for name in external}
    for scene_id, task in enumerate(tasks):
        scenario = scenario_from_dict(task["scenario"], source=task["label"])
        scene = load_bop_scene(
            Path(dataset_dir) / "test" / f"{scene_id:06d}", keyframes=scenario.trajectory.keyframes
        )
        truth = SceneTruth.of(scene)
        frame = reference_frame(scene, scenario.estimation)
        im_id = int(scene.frames[frame]["bop_im_id"])
        for name, per_scene in external.items():
            rows = per_scene.get(scene_id, [])
            for e in rows:
                truth.check(e, f"{name}:{e.line}")
            best = truth.best(rows).get(im_id)
            if best is None:
                entry = {**NO_ERRORS, "time_s": None, "no_estimate_reason": f"no row for image {im_id}"}
            else:
                judged_row = truth.judge(best)
                entry = {k: judged_row.get(k) for k in (*NO_ERRORS, "time_s")}
                entry["no_estimate_reason"] = None
            judged[name].append({"scene_id": scene_id, "im_id": im_id, **entry})
    return judged


def add_external(results: list[dict], judged: dict[str, list[dict]], out_dir: Path) -> None:
    """The external methods' entries into the trial results (as estimators with a ``single``
    mode), and each method's per-trial entries to OUT/external/<method>.json."""
    for name, entries in judged.items():
        for r, entry in zip(results, entries, strict=True):
            if not r["failed"]:
                r["estimators"][name] = {
                    "single": {k: v for k, v in entry.items() if k not in ("scene_id", "im_id")}
                }
        write_json(Path(out_dir) / "external" / f"{name}.json", {"method": name, "trials": entries})
