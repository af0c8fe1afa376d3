"""``scanbot evaluate``: an external method's BOP19 results scored against a scan's ground truth
with the metric code of ``scanbot run`` (scanbot.evaluation.metrics), per image and as medians."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from scanbot.bop.export import SCENE_ID, BopError, locate_run
from scanbot.bop.results_csv import BopEstimate, BopResultsError, read_bop_results
from scanbot.evaluation.metrics import ar_mspd, ar_mssd, pose_errors
from scanbot.geometry.se3 import inv_T
from scanbot.io import write_json
from scanbot.models import get_model, load_mesh
from scanbot.scan_io import load_scan

EVALUATION_FORMAT = "scanbot-evaluation/1"
METRE_SUSPECT = 0.05  # |t| below 5 % of the object's true distance: t was written in metres


def evaluate_bop_results(run_dir: Path, csv_path: Path, out_dir: Path | None = None) -> dict:
    """Score ``csv_path`` against the scan of ``run_dir`` and write ``evaluation.json`` into
    ``out_dir`` (default RUN_DIR/evaluation/<csv name>). Per image, the estimate of the target
    object with the highest score is judged (BOP's top-1 for one instance); other rows are
    counted as ignored."""
    scan_dir, _ = locate_run(run_dir)
    scan = load_scan(scan_dir)
    estimates = read_bop_results(csv_path)
    target = scan.target
    info = get_model(target["model"])
    obj_ids = {get_model(o["model"]).obj_id: o["model"] for o in scan.meta["objects"]}
    cameras = {int(f["index"]): np.asarray(f["T_base_cam_gt"]) for f in scan.frames}
    target_index = scan.meta["objects"].index(target)
    T_base_obj_gt = {int(f["index"]): np.asarray(f["T_base_obj_gt"][target_index]) for f in scan.frames}
    for e in estimates:
        _check(e, Path(csv_path).name, cameras, obj_ids, T_base_obj_gt)
    best: dict[int, BopEstimate] = {}
    for e in estimates:
        if e.obj_id == info.obj_id and (e.im_id not in best or e.score > best[e.im_id].score):
            best[e.im_id] = e
    vertices = np.asarray(load_mesh(info).vertices)
    symmetries = info.symmetries()
    K = scan.intrinsics.K
    images = []
    for im_id in sorted(best):
        e = best[im_id]
        T_base_obj = cameras[im_id] @ e.T_cam_obj  # the frame's true camera, as export-bop writes
        errors = pose_errors(
            T_base_obj,
            T_base_obj_gt[im_id],
            points_obj=vertices,
            symmetries=symmetries,
            diameter_m=info.diameter_m,
            K=K,
            T_cam_base=inv_T(cameras[im_id]),
        )
        images.append(
            {
                "im_id": im_id,
                "score": e.score,
                "time_s": e.time_s,
                "T_base_obj": T_base_obj.tolist(),
                **errors.to_dict(),
            }
        )
    payload = {
        "format": EVALUATION_FORMAT,
        "bop_results": Path(csv_path).name,
        "object": target["model"],
        "obj_id": info.obj_id,
        "images": len(images),
        "images_without_estimate": len(cameras) - len(images),
        "ignored_rows": len(estimates) - len(images),
        "median": {k: _median(images, k) for k in ("rot_err_deg", "trans_err_mm", "add_s_mm", "mssd_mm", "mspd_px", "time_s")},
        "success_rate": float(np.mean([im["success"] for im in images])) if images else 0.0,
        # recalls over every frame of the scan: a frame without an estimate counts as wrong
        "ar_mssd": ar_mssd([im["mssd_mm"] for im in images] + [None] * (len(cameras) - len(images)), info.diameter_m * 1000),
        "ar_mspd": ar_mspd([im["mspd_px"] for im in images] + [None] * (len(cameras) - len(images)), scan.intrinsics.width),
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


def _check(e: BopEstimate, name: str, cameras: dict, obj_ids: dict, T_base_obj_gt: dict) -> None:
    where = f"{name}:{e.line}"
    if e.scene_id != SCENE_ID:
        raise BopResultsError(f"{where}: scene_id {e.scene_id}: a scanbot scan is scene {SCENE_ID}")
    if e.im_id not in cameras:
        raise BopResultsError(f"{where}: im_id {e.im_id} is not a frame of the scan (0 to {max(cameras)})")
    if e.obj_id not in obj_ids:
        known = ", ".join(f"{i} = {m}" for i, m in sorted(obj_ids.items()))
        raise BopResultsError(f"{where}: obj_id {e.obj_id} is not an object of the scan (known: {known})")
    # the target's true distance from this camera: every object of a scan is about as far
    distance_mm = float(np.linalg.norm((inv_T(cameras[e.im_id]) @ T_base_obj_gt[e.im_id])[:3, 3])) * 1000
    if float(np.linalg.norm(e.t_mm)) < METRE_SUSPECT * distance_mm:
        raise BopResultsError(
            f"{where}: t = {np.array2string(e.t_mm, precision=4)} is {np.linalg.norm(e.t_mm):.3g} from the "
            f"camera while the object is {distance_mm:.0f} mm away: BOP wants t in mm, not metres"
        )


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
