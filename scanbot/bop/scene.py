"""A BOP scene directory read as a scan (``scanbot run --scan``, ``scanbot reconstruct --scan``).

Layout and fields as bop_toolkit_lib reads them (inout.load_scene_camera, load_scene_gt;
dataset_params.py)::

    DATASET/models/models_info.json, obj_NNNNNN.ply     the catalogue (scanbot.models reads it)
    DATASET/test_targets_bop19.json                     which object to estimate (optional)
    DATASET/SPLIT/SCENE/scene_camera.json               cam_K, depth_scale, cam_R_w2c, cam_t_w2c
    DATASET/SPLIT/SCENE/scene_gt.json                   cam_R_m2c, cam_t_m2c (mm), obj_id
    DATASET/SPLIT/SCENE/{rgb,depth,mask_visib}/         images (rgb .png or .jpg)

What scanbot takes from it (docs/bop.md):
- the *believed* camera pose of each image is cam_R_w2c/cam_t_w2c with world = the robot base; a
  scene without them is refused (scanbot's multi-view estimators need camera poses);
- the *true* camera pose is scanbot's own ``scanbot_true_cam_R_w2c``/``_t_w2c`` where the scene
  has them (scanbot's export: the robot's belief and the truth differ), else cam_*_w2c itself (a
  dataset's camera poses are its ground truth);
- the true object poses are cam_*_m2c seen from the true camera; the scene is static, so every
  image lists the same objects, and the object's pose in the base frame is the first image's;
- the instance mask of an image is rebuilt from mask_visib (instance gt_id + 1, 0 = background);
- images carry no time stamps: image k of the scene (in im_id order) is at k seconds.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from scanbot.bop.export import TRUE_CAMERA_KEYS, BopError
from scanbot.geometry.camera import Intrinsics
from scanbot.geometry.se3 import inv_T
from scanbot.models import bop_model_name
from scanbot.scan_io import ScanMeta, stored_frame
from scanbot.sim.scan import Frame, keyframe_indices

BOP_SCAN_FORMAT = "bop-scene"
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif")


def is_bop_scene(path: Path) -> bool:
    return (Path(path) / "scene_camera.json").is_file() and not (Path(path) / "scan.json").is_file()


@dataclass
class BopScan(ScanMeta):
    """A BOP scene with ScanRecord's interface; images are read per frame on demand."""

    path: Path
    meta: dict
    intrinsics: Intrinsics

    @property
    def models_dir(self) -> Path:
        return Path(self.meta["models_dir"])

    def load_frame(self, index: int) -> Frame:
        f = self.frames[index]
        bgr = cv2.imread(str(self.path / f["rgb"]), cv2.IMREAD_COLOR)
        depth = cv2.imread(str(self.path / f["depth"]), cv2.IMREAD_UNCHANGED)
        if bgr is None or depth is None:
            raise BopError(f"image {f['bop_im_id']} of {self.path}: {f['rgb']} or {f['depth']} is unreadable")
        if depth.dtype != np.uint16 or depth.ndim != 2:
            raise BopError(f"{self.path / f['depth']} must be a one-channel 16-bit PNG (BOP depth)")
        instances = np.zeros(depth.shape, np.uint16)
        for gt_id, name in enumerate(f["mask_visib"]):
            visib = cv2.imread(str(self.path / name), cv2.IMREAD_UNCHANGED)
            if visib is None or visib.shape != depth.shape:
                raise BopError(
                    f"{self.path / name} is missing, unreadable or not {depth.shape[1]}x{depth.shape[0]}"
                )
            instances[visib > 0] = gt_id + 1
        return stored_frame(
            f, bgr[..., ::-1].copy(), depth, instances, f["depth_scale_m"], self.meta["target_instance_id"]
        )


def _read(path: Path) -> dict:
    if not path.is_file():
        raise BopError(f"{path} is missing: a BOP scene directory holds scene_camera.json and scene_gt.json")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise BopError(f"{path} is not valid JSON ({exc})") from None
    if not isinstance(data, dict) or not all(str(k).isdigit() for k in data):
        raise BopError(f"{path} must map im_id (a number as a string) to its entry, as BOP writes it")
    return data


def _pose(entry: dict, R_key: str, t_key: str, where: str) -> np.ndarray:
    """T_cam_x from BOP's R (row-major 3x3) and t (mm), in metres."""
    for key, size in ((R_key, 9), (t_key, 3)):
        if key not in entry:
            raise BopError(
                f"{where} has no '{key}': scanbot needs the camera pose of every image in the robot "
                "base frame (cam_R_w2c, cam_t_w2c); this dataset does not give them"
            )
        value = np.asarray(entry[key], dtype=float)
        if value.size != size or not np.isfinite(value).all():
            raise BopError(f"{where}: '{key}' must be {size} finite numbers, got {entry[key]!r}")
    R = np.asarray(entry[R_key], float).reshape(3, 3)
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
        raise BopError(f"{where}: '{R_key}' is not a rotation matrix (row-major 3x3)")
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, np.asarray(entry[t_key], float) * 1e-3
    return T


def _image(directory: Path, im_id: int) -> str:
    for suffix in IMAGE_SUFFIXES:
        if (directory / f"{im_id:06d}{suffix}").is_file():
            return f"{directory.name}/{im_id:06d}{suffix}"
    raise BopError(f"{directory}/{im_id:06d}.png is missing (image {im_id} of scene_camera.json)")


def _target(dataset: Path, scene_id: int, obj_ids: list[int], obj_id: int | None) -> int:
    """The object to estimate: ``obj_id``, else the scene's one target in test_targets_bop19.json,
    else the scene's one object."""
    if obj_id is None:
        targets_path = dataset / "test_targets_bop19.json"
        targets = json.loads(targets_path.read_text()) if targets_path.is_file() else []
        named = sorted({int(t["obj_id"]) for t in targets if int(t.get("scene_id", -1)) == scene_id})
        candidates = named or sorted(set(obj_ids))
        if len(candidates) != 1:
            raise BopError(
                f"the scene shows objects {', '.join(map(str, sorted(set(obj_ids))))}: choose the target "
                "with --obj-id"
            )
        obj_id = candidates[0]
    if obj_ids.count(obj_id) != 1:
        raise BopError(
            f"obj_id {obj_id} appears {obj_ids.count(obj_id)} times in the scene (objects: "
            f"{', '.join(map(str, obj_ids))}): scanbot estimates one instance of one object"
        )
    return obj_id


def load_bop_scene(path: Path, *, keyframes: int, obj_id: int | None = None) -> BopScan:
    """A BOP scene as a scan with ``keyframes`` keyframes spread evenly over its images (as a
    scanbot scan spreads them over its frames)."""
    path = Path(path)
    dataset = path.parent.parent
    scene_id = int(path.name) if path.name.isdigit() else -1
    camera_path, gt_path = path / "scene_camera.json", path / "scene_gt.json"
    cameras, gts = _read(camera_path), _read(gt_path)
    im_ids = sorted(int(k) for k in cameras)
    if not im_ids:
        raise BopError(f"{camera_path} lists no images")
    missing = [i for i in im_ids if str(i) not in gts]
    if missing:
        raise BopError(f"{gt_path} has no entry for image {missing[0]} of scene_camera.json")
    first = cameras[str(im_ids[0])]
    if "cam_K" not in first:
        raise BopError(f"{camera_path} image {im_ids[0]} has no 'cam_K'")
    K = np.asarray(first["cam_K"], float).reshape(3, 3)
    obj_ids = [int(g["obj_id"]) for g in gts[str(im_ids[0])]]
    target = _target(dataset, scene_id, obj_ids, obj_id)
    keys = set(keyframe_indices(len(im_ids), keyframes))
    frames = []
    for k, im_id in enumerate(im_ids):
        cam, where = cameras[str(im_id)], f"{camera_path} image {im_id}"
        if not np.array_equal(np.asarray(cam.get("cam_K"), float).reshape(3, 3), K):
            raise BopError(
                f"{where}: cam_K differs from image {im_ids[0]}'s: scanbot takes one camera per scene"
            )
        T_base_cam = inv_T(_pose(cam, "cam_R_w2c", "cam_t_w2c", where))
        T_base_cam_gt = T_base_cam
        if all(key in cam for key in TRUE_CAMERA_KEYS):
            T_base_cam_gt = inv_T(_pose(cam, *TRUE_CAMERA_KEYS, where))
        instances = gts[str(im_id)]
        if [int(g["obj_id"]) for g in instances] != obj_ids:
            raise BopError(
                f"{gt_path} image {im_id} lists other objects than image {im_ids[0]}: scanbot reads static "
                "scenes, every image showing the same objects"
            )
        gt_where = f"{gt_path} image {im_id}"
        T_base_obj = [T_base_cam_gt @ _pose(g, "cam_R_m2c", "cam_t_m2c", gt_where) for g in instances]
        rgb_dir = path / ("rgb" if (path / "rgb").is_dir() else "gray")
        masks = [f"mask_visib/{im_id:06d}_{gt_id:06d}.png" for gt_id in range(len(instances))]
        for mask in masks:  # checked now, so that a run is refused before it writes anything
            if not (path / mask).is_file():
                raise BopError(
                    f"{path / mask} is missing: scanbot needs the visible masks of every object "
                    "(the BOP toolkit's scripts/calc_gt_masks.py writes them)"
                )
        frames.append(
            {
                "index": k,
                "bop_im_id": im_id,
                "time_s": float(k),
                "keyframe": k in keys,
                "joints_rad": None,
                "joints_true_rad": None,
                "T_base_cam_stated": T_base_cam.tolist(),
                "T_base_cam_gt": T_base_cam_gt.tolist(),
                "T_base_obj_gt": [T.tolist() for T in T_base_obj],
                "depth_scale_m": float(cam.get("depth_scale", 1.0)) * 1e-3,
                "rgb": _image(rgb_dir, im_id),
                "depth": _image(path / "depth", im_id),
                "mask_visib": masks,
            }
        )
    probe = cv2.imread(str(path / frames[0]["depth"]), cv2.IMREAD_UNCHANGED)
    if probe is None:
        raise BopError(f"{path / frames[0]['depth']} is unreadable")
    height, width = probe.shape[:2]
    meta = {
        "format": BOP_SCAN_FORMAT,
        "fingerprint": hashlib.sha256(camera_path.read_bytes() + gt_path.read_bytes()).hexdigest(),
        "scenario": f"BOP scene {path}",
        "intrinsics": {
            "width": width,
            "height": height,
            "fx": K[0, 0],
            "fy": K[1, 1],
            "cx": K[0, 2],
            "cy": K[1, 2],
        },
        "depth_scale_m": frames[0]["depth_scale_m"],
        "models_dir": str(dataset / "models"),
        "objects": [
            {"instance_id": i + 1, "model": bop_model_name(o), "T_base_obj_gt": frames[0]["T_base_obj_gt"][i]}
            for i, o in enumerate(obj_ids)
        ],
        "target_instance_id": obj_ids.index(target) + 1,
        "keyframes": sorted(keys),
        "frames": frames,
    }
    intr = Intrinsics(width, height, K[0, 0], K[1, 1], K[0, 2], K[1, 2])
    return BopScan(path=path, meta=meta, intrinsics=intr)
