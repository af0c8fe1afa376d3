"""A scan (``scanbot scan``) or a run (``scanbot run``) as a BOP dataset, with the run's estimates
as BOP19 result CSVs. The layout and the fields follow bop_toolkit_lib (inout.py, dataset_params.py,
scripts/calc_gt_info.py); docs/bop.md lists the conventions.

Units: BOP wants millimetres for translations and depth (depth PNG x depth_scale = mm); scanbot
works in metres. Frames: BOP's world is the robot base; ``cam_R_w2c``/``cam_t_w2c`` are what the
robot believes (FK of the encoder readings composed with the hand-eye transform), ``cam_*_m2c``
in scene_gt.json and in the result CSVs use the true camera pose.
"""

from __future__ import annotations

import json
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from scanbot.bop.results_csv import HEADER, format_row
from scanbot.calibration import T_tool_cam_for_pipeline, load_handeye
from scanbot.config import scenario_from_dict
from scanbot.errors import ScanbotError
from scanbot.evaluation.surface import ray_cast_hits
from scanbot.geometry.camera import Intrinsics
from scanbot.geometry.se3 import inv_T
from scanbot.io import atomic_path, claim_dir, write_json
from scanbot.kinematics import ur5
from scanbot.models import ModelInfo, get_model, load_mesh, models_dir
from scanbot.scan_io import ScanRecord, load_scan

EXPORT_FORMAT = "scanbot-bop-export/1"
SCENE_ID = 0
MIN_VISIB_FRACT = 0.1  # BOP19's targets: instances with at least 10 % of their surface visible
# scanbot's own fields in scene_camera.json: the true camera pose (world = base, t in mm), so that
# a scene read back as a scan (scanbot.bop.scene) judges estimates against the scan's own truth
TRUE_CAMERA_KEYS = ("scanbot_true_cam_R_w2c", "scanbot_true_cam_t_w2c")
ENTRIES = ("models", "camera.json", "test", "test_targets_bop19.json", "results", "export.json")


class BopError(ScanbotError):
    """Something that keeps a directory from being exported or read as BOP."""


@dataclass
class ExportSummary:
    out_dir: Path
    dataset: str
    frames: int
    objects: list[str]
    csvs: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def locate_run(run_dir: Path) -> tuple[Path, Path | None]:
    """(the scan directory, results.json or None) of a scan's or a run's --out."""
    run_dir = Path(run_dir)
    if (run_dir / "scan.json").is_file():
        return run_dir, None
    if (run_dir / "scan" / "scan.json").is_file():
        results = run_dir / "results.json"
        return run_dir / "scan", results if results.is_file() else None
    raise BopError(
        f"{run_dir} holds neither scan.json nor scan/scan.json: pass the --out directory of "
        "`scanbot scan` or `scanbot run`"
    )


def export_bop(run_dir: Path, out_dir: Path, *, dataset: str | None = None) -> ExportSummary:
    """``scanbot export-bop``: write ``out_dir`` as one BOP dataset (scene 000000 of split test)."""
    scan_dir, results_path = locate_run(run_dir)
    out_dir = Path(out_dir)
    dataset = dataset_name(dataset)
    scan = load_scan(scan_dir)
    if not scan.has_truth:
        raise ScanbotError(
            f"{scan_dir} was read from a recording without ground truth: a BOP dataset needs the "
            "objects' true poses (scene_gt.json); export the bag itself instead (docs/rosbag.md)"
        )
    claim_dir(out_dir, owned=ENTRIES, what="BOP export")
    models = {o["model"]: get_model(o["model"]) for o in scan.meta["objects"]}
    summary = ExportSummary(out_dir, dataset, len(scan.frames), sorted(models))
    T_tool_cam = believed_hand_eye(scan, run_dir, summary.notes)
    with atomic_path(out_dir) as tmp:
        write_models(tmp / "models", models.values())
        write_json(tmp / "camera.json", camera_json(scan))
        scene = tmp / "test" / f"{SCENE_ID:06d}"
        targets = write_scene(scene, scan, models, T_tool_cam)
        write_json(tmp / "test_targets_bop19.json", targets)
        if results_path is not None:
            summary.csvs = write_results(
                tmp / "results", scan, models, json.loads(results_path.read_text()), dataset
            )
        else:
            summary.notes.append("a scan directory has no estimates: no result CSVs written")
        write_json(tmp / "export.json", {"format": EXPORT_FORMAT, "dataset": dataset,
                                         "source": str(Path(run_dir).resolve().name)})  # fmt: skip
    return summary


def dataset_name(dataset: str | None) -> str:
    """--dataset, checked (default: scanbot)."""
    dataset = "scanbot" if dataset is None else dataset
    if not re.fullmatch(r"[A-Za-z0-9]+", dataset):
        # BOP reads result names {method}_{dataset}-{split}.csv by splitting on '_' and '-'
        raise BopError(
            f"--dataset '{dataset}' must be letters and digits only: BOP splits file names on '_' and '-'"
        )
    return dataset


def believed_hand_eye(scan: ScanRecord, run_dir: Path, notes: list[str]) -> np.ndarray:
    """The hand-eye transform the run used (its calibration, or what the scenario asks), else the
    simulator's true one (a bare scan has no calibration)."""
    handeye = load_handeye(Path(run_dir) / "calibration" / "handeye.json")
    if handeye is None:
        notes.append(
            "no calibration/handeye.json: cam_R_w2c/cam_t_w2c use the true hand-eye transform "
            "(export a `scanbot run` directory for the calibrated one)"
        )
        return np.asarray(scan.meta["T_tool_cam_true"])
    scenario = scenario_from_dict(scan.meta["config"], source=f"{scan.path}/scan.json")
    return T_tool_cam_for_pipeline(scenario.calibration, handeye)


def camera_json(scan: ScanRecord) -> dict:
    intr: Intrinsics = scan.intrinsics
    return {
        "cx": intr.cx,
        "cy": intr.cy,
        "depth_scale": depth_scale_mm(scan),
        "fx": intr.fx,
        "fy": intr.fy,
        "height": intr.height,
        "width": intr.width,
    }


def depth_scale_mm(scan: ScanRecord) -> float:
    """BOP's depth_scale: depth PNG value x depth_scale = mm (the scan stores units of depth_scale_m)."""
    return float(scan.meta["depth_scale_m"]) * 1000.0


def write_models(models_out: Path, infos) -> None:
    """obj_NNNNNN.ply (the catalogue's meshes are in mm already) and models_info.json keyed by obj_id."""
    models_out.mkdir(parents=True)
    catalogue = json.loads((models_dir() / "models_info.json").read_text())
    info_out = {}
    for info in sorted(infos, key=lambda i: i.obj_id):
        shutil.copyfile(info.mesh_path, models_out / f"obj_{info.obj_id:06d}.ply")
        entry = {k: v for k, v in catalogue[info.name].items() if k not in ("obj_id", "file")}
        info_out[str(info.obj_id)] = entry
    write_json(models_out / "models_info.json", info_out)


def flat(M: np.ndarray) -> list[float]:
    return [float(x) for x in np.asarray(M).ravel()]


def Rt_mm(T_cam_obj: np.ndarray) -> tuple[list[float], list[float]]:
    """BOP's (R, t) of an object in a camera, t in mm."""
    return flat(T_cam_obj[:3, :3]), flat(T_cam_obj[:3, 3] * 1000.0)


def scene_images(scan, index: int, scene: Path) -> tuple[np.ndarray, np.ndarray]:
    """Frame ``index``'s rgb/ and depth/ PNGs written into ``scene``; returns its depth (PNG units)
    and instance mask. A scan on disk gives its own files (the same bytes); a scan in memory (an
    experiment's trial) is encoded as a scan on disk would be."""
    f = scan.frames[index]
    name = f"{int(f['index']):06d}.png"
    if scan.path is not None:
        shutil.copyfile(scan.path / f["rgb"], scene / "rgb" / name)
        shutil.copyfile(scan.path / f["depth"], scene / "depth" / name)  # the same uint16 values
        depth = cv2.imread(str(scan.path / f["depth"]), cv2.IMREAD_UNCHANGED)
        return depth, cv2.imread(str(scan.path / f["mask"]), cv2.IMREAD_UNCHANGED)
    frame = scan.load_frame(index)
    depth = np.rint(frame.depth_m / scan.meta["depth_scale_m"]).clip(0, 65535).astype(np.uint16)
    cv2.imwrite(str(scene / "rgb" / name), frame.rgb[..., ::-1])
    cv2.imwrite(str(scene / "depth" / name), depth)
    return depth, frame.mask


def write_scene(
    scene: Path,
    scan: ScanRecord,
    models: dict[str, ModelInfo],
    T_tool_cam: np.ndarray,
    scene_id: int = SCENE_ID,
) -> list[dict]:
    """rgb/, depth/, mask/, mask_visib/ and the scene's three JSON files; returns the targets."""
    for sub in ("rgb", "depth", "mask", "mask_visib"):
        (scene / sub).mkdir(parents=True)
    intr = scan.intrinsics
    K = flat(intr.K)
    scale = depth_scale_mm(scan)
    robot = ur5()
    meshes = {name: load_mesh(info) for name, info in models.items()}
    scene_camera, scene_gt, scene_gt_info, targets = {}, {}, {}, []
    for index, f in enumerate(scan.frames):
        im_id = int(f["index"])
        depth, instances = scene_images(scan, index, scene)
        T_cam_base_believed = inv_T(robot.fk(np.asarray(f["joints_rad"])) @ T_tool_cam)
        T_base_cam = np.asarray(f["T_base_cam_gt"])
        T_cam_base = inv_T(T_base_cam)
        scene_camera[str(im_id)] = {
            "cam_K": K,
            "cam_R_w2c": flat(T_cam_base_believed[:3, :3]),
            "cam_t_w2c": flat(T_cam_base_believed[:3, 3] * 1000.0),
            "depth_scale": scale,
            TRUE_CAMERA_KEYS[0]: flat(T_cam_base[:3, :3]),
            TRUE_CAMERA_KEYS[1]: flat(T_cam_base[:3, 3] * 1000.0),
        }
        gts, infos = [], []
        for gt_id, (obj, T_base_obj) in enumerate(zip(scan.meta["objects"], f["T_base_obj_gt"], strict=True)):
            info = models[obj["model"]]
            T_cam_obj = T_cam_base @ np.asarray(T_base_obj)
            R, t = Rt_mm(T_cam_obj)
            gts.append({"cam_R_m2c": R, "cam_t_m2c": t, "obj_id": info.obj_id})
            amodal_in_image, px_count_all, bbox_obj = silhouette(meshes[obj["model"]], T_cam_obj, intr)
            visib = instances == obj["instance_id"]
            cv2.imwrite(
                str(scene / "mask" / f"{im_id:06d}_{gt_id:06d}.png"), amodal_in_image.astype(np.uint8) * 255
            )
            cv2.imwrite(
                str(scene / "mask_visib" / f"{im_id:06d}_{gt_id:06d}.png"), visib.astype(np.uint8) * 255
            )
            px_visib = int(visib.sum())
            entry = {
                "bbox_obj": bbox_obj if px_visib > 0 else [-1, -1, -1, -1],
                "bbox_visib": bbox_of(visib) if px_visib > 0 else [-1, -1, -1, -1],
                "px_count_all": px_count_all,
                "px_count_valid": int((depth[amodal_in_image] > 0).sum()),
                "px_count_visib": px_visib,
                "visib_fract": px_visib / px_count_all if px_count_all > 0 else 0.0,
            }
            infos.append(entry)
            if (
                obj["instance_id"] == scan.meta["target_instance_id"]
                and entry["visib_fract"] >= MIN_VISIB_FRACT
            ):
                targets.append({"im_id": im_id, "inst_count": 1, "obj_id": info.obj_id, "scene_id": scene_id})
        scene_gt[str(im_id)] = gts
        scene_gt_info[str(im_id)] = infos
    write_json(scene / "scene_camera.json", scene_camera)
    write_json(scene / "scene_gt.json", scene_gt)
    write_json(scene / "scene_gt_info.json", scene_gt_info)
    return targets


def bbox_of(mask: np.ndarray, offset: tuple[int, int] = (0, 0)) -> list[int]:
    """BOP's calc_2d_bbox of a mask's pixels: [x, y, w, h] with w = x_max - x_min (not + 1)."""
    ys, xs = np.nonzero(mask)
    x0, y0 = int(xs.min()) - offset[0], int(ys.min()) - offset[1]
    return [x0, y0, int(xs.max()) - offset[0] - x0, int(ys.max()) - offset[1] - y0]


def silhouette(mesh, T_cam_obj: np.ndarray, intr: Intrinsics) -> tuple[np.ndarray, int, list[int]]:
    """The object alone, ray cast in the true pose: its mask inside the image, its pixel count and
    bounding box including the part outside the image (as BOP renders a larger image for them)."""
    v_cam = np.asarray(mesh.vertices) @ T_cam_obj[:3, :3].T + T_cam_obj[:3, 3]
    in_front = v_cam[:, 2] > 1e-6
    if not in_front.any():
        return np.zeros((intr.height, intr.width), bool), 0, [-1, -1, -1, -1]
    uv = v_cam[in_front, :2] / v_cam[in_front, 2:3] * [intr.fx, intr.fy] + [intr.cx, intr.cy]
    # the pixels the projected vertices span (one pixel of margin), clamped to a frame three
    # images wide and high around the image
    lo = np.maximum(np.floor(uv.min(0)).astype(int) - 1, [-intr.width, -intr.height])
    hi = np.minimum(np.ceil(uv.max(0)).astype(int) + 1, [2 * intr.width, 2 * intr.height])
    us, vs = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1))
    rays_cam = np.stack([(us - intr.cx) / intr.fx, (vs - intr.cy) / intr.fy, np.ones(us.shape)], -1)
    # rays in the object frame: from the camera centre, along R_obj_cam @ ray
    T_obj_cam = inv_T(T_cam_obj)
    dirs = rays_cam.reshape(-1, 3) @ T_obj_cam[:3, :3].T
    hit = ray_cast_hits(mesh, np.broadcast_to(T_obj_cam[:3, 3], dirs.shape), dirs).reshape(us.shape)
    mask = np.zeros((intr.height, intr.width), bool)
    inside = (us >= 0) & (us < intr.width) & (vs >= 0) & (vs < intr.height)
    mask[vs[hit & inside], us[hit & inside]] = True
    count = int(hit.sum())
    if count == 0:
        return mask, 0, [-1, -1, -1, -1]
    return mask, count, bbox_of(hit, offset=(-int(lo[0]), -int(lo[1])))


def csv_rows(entry: dict | None, scan: ScanRecord, obj_id: int, frames: list[int]) -> list[str]:
    """BOP19 rows ``scene_id,im_id,obj_id,score,R,t,time`` of one estimate, on each of ``frames``,
    each in that frame's true camera frame (so BOP's errors are scanbot's own)."""
    if not entry or entry.get("T_base_obj") is None:
        return []
    rows = []
    for im_id in frames:
        T_base_cam = np.asarray(scan.frames[im_id]["T_base_cam_gt"])
        R, t = Rt_mm(inv_T(T_base_cam) @ np.asarray(entry["T_base_obj"]))
        score = entry.get("score")
        rows.append(
            format_row(
                SCENE_ID, im_id, obj_id, 1.0 if score is None else score, R, t, entry.get("time_s", -1)
            )
        )
    return rows


def write_results(
    out: Path, scan: ScanRecord, models: dict[str, ModelInfo], results: dict, dataset: str
) -> list[str]:
    """results/{estimator}-{mode}_{dataset}-test.csv for every estimate of the run; single view on
    its own frame, multi view and the fusion strategies on every frame."""
    out.mkdir(parents=True)
    obj_id = models[results["object"]].obj_id
    every = [int(f["index"]) for f in scan.frames]
    written = []
    for estimator, modes in results["estimators"].items():
        files = {
            "single": csv_rows(modes.get("single"), scan, obj_id, [int(results["single_frame"])]),
            "multi": csv_rows(modes.get("multi"), scan, obj_id, every),
        }
        for strategy, entry in (modes.get("fusion") or {}).items():
            files[strategy] = csv_rows(entry, scan, obj_id, every)
        for mode, rows in files.items():
            if not rows:  # BOP's checker refuses an empty file: no estimate, no file
                continue
            name = f"{estimator}-{mode}_{dataset}-test.csv"
            (out / name).write_text(HEADER + "\n" + "\n".join(rows) + "\n")
            written.append(name)
    return written
