"""``scanbot evaluate``: an external method's BOP19 results scored against a scan's ground truth
with the metric code of ``scanbot run`` (scanbot.evaluation.metrics), per image and as medians."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from scanbot.bop.export import SCENE_ID, BopError, locate_run
from scanbot.errors import ScanbotError
from scanbot.bop.results_csv import BopEstimate, BopResultsError, read_bop_results
from scanbot.evaluation.metrics import ar_mspd, ar_mssd, pose_errors
from scanbot.geometry.se3 import inv_T
from scanbot.io import write_json
from scanbot.models import ModelInfo, get_model, load_mesh
from scanbot.scan_io import load_scan

EVALUATION_FORMAT = "scanbot-evaluation/1"
METRE_SUSPECT = 0.05  # |t| below 5 % of the object's true distance: t was written in metres


@dataclass
class SceneTruth:
    """What BOP estimates of one scene are judged against: the target model, and per im_id the
    true camera pose and the target's true pose in the base frame."""

    info: ModelInfo
    obj_ids: dict[int, str]  # obj_id -> model name, of every object of the scene
    cameras: dict[int, np.ndarray]  # im_id -> T_base_cam_gt
    T_base_obj_gt: dict[int, np.ndarray]  # im_id -> the target's
    K: np.ndarray
    width: int

    @classmethod
    def of(cls, scan) -> SceneTruth:
        """Of a scan (scanbot's, on disk or in memory) or a BOP scene read as one."""
        target = scan.target
        index = scan.meta["objects"].index(target)
        im_ids = [int(f.get("bop_im_id", f["index"])) for f in scan.frames]
        return cls(
            info=get_model(target["model"], scan.models_dir),
            obj_ids={get_model(o["model"], scan.models_dir).obj_id: o["model"] for o in scan.meta["objects"]},
            cameras={i: np.asarray(f["T_base_cam_gt"]) for i, f in zip(im_ids, scan.frames, strict=True)},
            T_base_obj_gt={
                i: np.asarray(f["T_base_obj_gt"][index]) for i, f in zip(im_ids, scan.frames, strict=True)
            },
            K=scan.intrinsics.K,
            width=scan.intrinsics.width,
        )

    def check(self, e: BopEstimate, where: str) -> None:
        """Refuse a row naming an image or object the scene lacks, or t in metres."""
        if e.im_id not in self.cameras:
            raise BopResultsError(
                f"{where}: im_id {e.im_id} is not a frame of the scan (0 to {max(self.cameras)})"
            )
        if e.obj_id not in self.obj_ids:
            known = ", ".join(f"{i} = {m}" for i, m in sorted(self.obj_ids.items()))
            raise BopResultsError(f"{where}: obj_id {e.obj_id} is not an object of the scan (known: {known})")
        # the target's true distance from this camera: every object of a scan is about as far
        T_cam_obj = inv_T(self.cameras[e.im_id]) @ self.T_base_obj_gt[e.im_id]
        distance_mm = float(np.linalg.norm(T_cam_obj[:3, 3])) * 1000
        if float(np.linalg.norm(e.t_mm)) < METRE_SUSPECT * distance_mm:
            raise BopResultsError(
                f"{where}: t = {np.array2string(e.t_mm, precision=4)} is {np.linalg.norm(e.t_mm):.3g} from the "
                f"camera while the object is {distance_mm:.0f} mm away: BOP wants t in mm, not metres"
            )

    def best(self, estimates: list[BopEstimate]) -> dict[int, BopEstimate]:
        """Per image, the target's estimate with the highest score (BOP's top-1 for one instance)."""
        best: dict[int, BopEstimate] = {}
        for e in estimates:
            if e.obj_id == self.info.obj_id and (e.im_id not in best or e.score > best[e.im_id].score):
                best[e.im_id] = e
        return best

    def judge(self, e: BopEstimate) -> dict:
        """One estimate in the base frame (through its image's true camera, as export-bop writes)
        with the errors of ``scanbot run``."""
        T_base_obj = self.cameras[e.im_id] @ e.T_cam_obj
        errors = pose_errors(
            T_base_obj,
            self.T_base_obj_gt[e.im_id],
            points_obj=self._vertices,
            symmetries=self._symmetries,
            diameter_m=self.info.diameter_m,
            K=self.K,
            T_cam_base=inv_T(self.cameras[e.im_id]),
        )
        return {
            "im_id": e.im_id,
            "score": e.score,
            "time_s": e.time_s,
            "T_base_obj": T_base_obj.tolist(),
            **errors.to_dict(),
        }

    @cached_property
    def _vertices(self) -> np.ndarray:
        return np.asarray(load_mesh(self.info).vertices)

    @cached_property
    def _symmetries(self) -> list[np.ndarray]:
        return self.info.symmetries()


def evaluate_bop_results(run_dir: Path, csv_path: Path, out_dir: Path | None = None) -> dict:
    """Score ``csv_path`` against the scan of ``run_dir`` and write ``evaluation.json`` into
    ``out_dir`` (default RUN_DIR/evaluation/<csv name>). Per image, the estimate of the target
    object with the highest score is judged (BOP's top-1 for one instance); other rows are
    counted as ignored."""
    scan_dir, _ = locate_run(run_dir)
    scan = load_scan(scan_dir)
    if not scan.has_truth:
        raise ScanbotError(f"{scan_dir} was read from a recording without ground truth: there is nothing to score against")
    estimates = read_bop_results(csv_path)
    truth = SceneTruth.of(scan)
    for e in estimates:
        where = f"{Path(csv_path).name}:{e.line}"
        if e.scene_id != SCENE_ID:
            raise BopResultsError(f"{where}: scene_id {e.scene_id}: a scanbot scan is scene {SCENE_ID}")
        truth.check(e, where)
    best = truth.best(estimates)
    images = [truth.judge(best[im_id]) for im_id in sorted(best)]
    n_frames = len(truth.cameras)
    info = truth.info
    payload = {
        "format": EVALUATION_FORMAT,
        "bop_results": Path(csv_path).name,
        "object": scan.target["model"],
        "obj_id": info.obj_id,
        "images": len(images),
        "images_without_estimate": n_frames - len(images),
        "ignored_rows": len(estimates) - len(images),
        "median": {k: _median(images, k) for k in ("rot_err_deg", "trans_err_mm", "add_s_mm", "mssd_mm", "mspd_px", "time_s")},
        "success_rate": float(np.mean([im["success"] for im in images])) if images else 0.0,
        # recalls over every frame of the scan: a frame without an estimate counts as wrong
        "ar_mssd": ar_mssd([im["mssd_mm"] for im in images] + [None] * (n_frames - len(images)), info.diameter_m * 1000),
        "ar_mspd": ar_mspd([im["mspd_px"] for im in images] + [None] * (n_frames - len(images)), truth.width),
        "per_image": images,
    }  # fmt: skip
    out_dir = Path(out_dir) if out_dir is not None else Path(run_dir) / "evaluation" / Path(csv_path).stem
    if out_dir.exists() and not out_dir.is_dir():
        raise BopError(f"--out {out_dir} is a file, not a directory: choose another path")
    write_json(out_dir / "evaluation.json", payload)
    payload["path"] = str(out_dir / "evaluation.json")
    return payload


def _median(images: list[dict], key: str) -> float | None:
    values = [im[key] for im in images if im.get(key) is not None]
    return float(np.median(values)) if values else None


def evaluation_table(payload: dict) -> str:
    """The run table's columns for one external method: medians over its images, and how many
    images succeeded (MSSD < 0.1 diameter)."""
    head = (
        f"{'method':<22}{'images':>7}{'rot err deg':>12}{'trans err mm':>14}{'ADD-S mm':>10}"
        f"{'success':>9}{'time ms':>9}"
    )
    m = payload["median"]
    name = Path(payload["bop_results"]).stem.split("_")[0]
    if not payload["images"]:
        return "\n".join(
            [head, "-" * len(head), f"{name:<22}  no estimate of {payload['object']} in any image"]
        )
    n = payload["images"]
    ok = round(payload["success_rate"] * n)
    row = (
        f"{name:<22}{payload['images']:>7}{m['rot_err_deg']:>12.3f}{m['trans_err_mm']:>14.3f}{m['add_s_mm']:>10.3f}"
        f"{f'{ok}/{n}':>9}{m['time_s'] * 1000:>9.1f}"
    )
    return "\n".join([head, "-" * len(head), row])
