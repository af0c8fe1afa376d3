"""Scan directories on disk.

Layout (documented in docs/scan_format.md)::

    DIR/scan.json            metadata: intrinsics, frames (time, encoders, GT poses, file names)
    DIR/rgb/000000.png       8-bit RGB
    DIR/depth/000000.png     16-bit z-depth in units of depth_scale_m (0.1 mm), 0 = no measurement
    DIR/mask/000000.png      16-bit instance ids, 0 = background, i = objects[i - 1]

A scan is written into a sibling folder and renamed into place only when complete, so a crash
never leaves a directory that looks finished.
"""

from __future__ import annotations

import json
import shutil
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from scanbot.errors import ScanError
from scanbot.geometry.camera import Intrinsics
from scanbot.io import replace_path, temporary_path, write_json
from scanbot.sim.scan import Frame

SCAN_FORMAT = "scanbot-scan/1"
DEPTH_SCALE_M = 1e-4  # one depth-PNG unit = 0.1 mm: 6.5 m range, 0.05 mm rounding error
# Noisy sensor images barely compress: the SUB filter with Huffman-only coding writes them in
# half the default's time at about the same size (scripts/bench/bench_scan.py); masks compress by RLE.
PNG_FAST = [
    cv2.IMWRITE_PNG_COMPRESSION, 1,
    cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY,
    cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_SUB,
]  # fmt: skip
# runs of one id: run-length coded after the UP filter (1.1 ms a frame; the default adaptive
# filter took 3.4 ms for 1.5 kB instead of 2.2)
PNG_MASK = [
    cv2.IMWRITE_PNG_COMPRESSION, 1,
    cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_RLE,
    cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_UP,
]  # fmt: skip


def _matrix(T: np.ndarray) -> list[list[float]]:
    return np.asarray(T, dtype=float).tolist()


def frame_meta(frame: Frame, file_name: str, target_instance_id: int) -> dict:
    """A frame's entry in scan.json."""
    return {
        "index": frame.index,
        "time_s": frame.time_s,
        "keyframe": frame.is_keyframe,
        "joints_rad": frame.joints_rad.tolist(),
        "joints_true_rad": None if frame.joints_true_rad is None else frame.joints_true_rad.tolist(),
        "T_base_cam_gt": None if frame.T_base_cam_gt is None else _matrix(frame.T_base_cam_gt),
        "T_base_obj_gt": [_matrix(T) for T in frame.T_base_obj_gt],
        "target_pixels": int((frame.mask == target_instance_id).sum()),
        # BOP's visib_fract: the share of the target's silhouette that nothing hides
        **(
            {}
            if frame.target_silhouette_px is None
            else {
                "target_silhouette_pixels": frame.target_silhouette_px,
                "visib_fract": float(
                    (frame.mask == target_instance_id).sum() / max(frame.target_silhouette_px, 1)
                ),
            }
        ),
        "rgb": f"rgb/{file_name}",
        "depth": f"depth/{file_name}",
        "mask": f"mask/{file_name}",
        **({} if frame.joint_stream is None else {"joint_stream": np.asarray(frame.joint_stream).tolist()}),
    }


def _joints(values) -> np.ndarray | None:
    return None if values is None else np.asarray(values)


def stored_frame(
    meta: dict,
    rgb: np.ndarray,
    depth_units: np.ndarray,
    mask: np.ndarray,
    depth_scale_m: float,
    target_instance_id: int = 1,
) -> Frame:
    """A frame as a scan holds it: its scan.json entry and its images (depth in PNG units)."""
    stated = meta.get("T_base_cam_stated")
    return Frame(
        index=meta["index"],
        time_s=meta["time_s"],
        rgb=rgb,
        depth_m=depth_units.astype(np.float32) * np.float32(depth_scale_m),
        mask=mask,
        joints_rad=_joints(meta["joints_rad"]),
        joints_true_rad=_joints(meta["joints_true_rad"]),
        T_base_cam_gt=None if meta["T_base_cam_gt"] is None else np.asarray(meta["T_base_cam_gt"]),
        T_base_obj_gt=[np.asarray(T) for T in meta["T_base_obj_gt"]],
        is_keyframe=meta["keyframe"],
        T_base_cam_stated=None if stated is None else np.asarray(stated),
        joint_stream=None if "joint_stream" not in meta else np.asarray(meta["joint_stream"]).reshape(-1, 7),
        target_instance_id=target_instance_id,
        target_silhouette_px=meta.get("target_silhouette_pixels"),
    )


class ScanWriter:
    """Writes frames as they arrive (PNG encoding on worker threads) and publishes the scan on
    ``commit``; ``abort`` (or leaving the with-block by an exception) leaves nothing behind. It
    keeps the images as written, so that the scan it returns reads them without decoding the
    PNGs again (bit for bit what reading them back gives)."""

    def __init__(self, out_dir: Path, *, header: dict, require_target: bool = True) -> None:
        """``require_target``: refuse a scan whose masks never show the target (a recording
        without ground truth has no masks to check)."""
        self.out_dir = Path(out_dir)
        self.require_target = require_target
        self.out_dir.parent.mkdir(parents=True, exist_ok=True)
        self.staging = temporary_path(self.out_dir, ".partial")
        shutil.rmtree(self.staging, ignore_errors=True)
        for sub in ("rgb", "depth", "mask"):
            (self.staging / sub).mkdir(parents=True)
        self.header = header
        self.frames: list[dict] = []
        self._kept: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._pool = ThreadPoolExecutor(max_workers=2, thread_name_prefix="png-writer")
        self._jobs: list[Future] = []

    def __enter__(self) -> ScanWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.abort()

    def _write(self, rel: str, image: np.ndarray, flags: list[int]) -> None:
        if not cv2.imwrite(str(self.staging / rel), image, flags):
            raise OSError(f"could not write {self.staging / rel}")

    def add(self, frame: Frame) -> Frame:
        """Queue the frame's images for writing; returns the frame as the scan will read it back
        (depth quantized to the PNG's units)."""
        name = f"{frame.index:06d}.png"
        depth_units = np.rint(frame.depth_m / DEPTH_SCALE_M).clip(0, 65535).astype(np.uint16)
        self._jobs.append(self._pool.submit(self._write, f"rgb/{name}", frame.rgb[..., ::-1], PNG_FAST))
        self._jobs.append(self._pool.submit(self._write, f"depth/{name}", depth_units, PNG_FAST))
        self._jobs.append(self._pool.submit(self._write, f"mask/{name}", frame.mask, PNG_MASK))
        self.frames.append(frame_meta(frame, name, self.header["target_instance_id"]))
        self._kept[frame.index] = (frame.rgb, depth_units, frame.mask)
        return stored_frame(
            self.frames[-1],
            frame.rgb,
            depth_units,
            frame.mask,
            DEPTH_SCALE_M,
            self.header["target_instance_id"],
        )

    def commit(self) -> ScanRecord:
        """Finish the writes, check the scan saw its object, and move it into place."""
        try:
            for job in self._jobs:
                job.result()
            if self.require_target and not any(f["target_pixels"] for f in self.frames):
                raise ScanError(
                    "the camera saw the target object in no frame: check 'objects[0].position_xy_m', "
                    "'trajectory' (standoff, elevation, azimuths) and 'camera.T_tool_cam'"
                )
            write_json(self.staging / "scan.json", {**self.header, "frames": self.frames})
            replace_path(self.staging, self.out_dir)
        except BaseException:
            self.abort()
            raise
        finally:
            self._pool.shutdown(wait=True)
        record = load_scan(self.out_dir)
        record.kept = self._kept
        return record

    def abort(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
        shutil.rmtree(self.staging, ignore_errors=True)


class ScanMeta:
    """What scan.json says, shared by scans on disk and in memory."""

    meta: dict

    @property
    def frames(self) -> list[dict]:
        return self.meta["frames"]

    @property
    def keyframes(self) -> list[int]:
        return self.meta["keyframes"]

    @property
    def target(self) -> dict:
        """The target object's entry (model, instance_id, T_base_obj_gt)."""
        target_id = self.meta["target_instance_id"]
        return next(o for o in self.meta["objects"] if o["instance_id"] == target_id)

    @property
    def T_base_obj_gt(self) -> np.ndarray | None:
        """The target's true pose; None for a recording without ground truth (a real cell's bag)."""
        T = self.target["T_base_obj_gt"]
        return None if T is None else np.asarray(T)

    @property
    def has_truth(self) -> bool:
        return self.target["T_base_obj_gt"] is not None

    @property
    def models_dir(self) -> Path | None:
        """The catalogue of the scan's models: None for scanbot's own (scanbot.models.models_dir())."""
        return None

    @property
    def has_robot(self) -> bool:
        """Whether the frames carry encoder readings (a scanbot scan), or state their camera
        poses (a BOP scene)."""
        return self.frames[0].get("joints_rad") is not None


@dataclass
class ScanRecord(ScanMeta):
    """A scan read back from disk; images are loaded per frame on demand."""

    path: Path
    meta: dict
    intrinsics: Intrinsics
    kept: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=dict, repr=False)

    def load_frame(self, index: int) -> Frame:
        """Frame ``index``: its images from the PNGs, or as the writer kept them (rgb, depth in
        depth-scale units, mask), which is the same."""
        f = self.frames[index]
        if index in self.kept:
            rgb, depth, mask = self.kept[index]
        else:
            bgr = cv2.imread(str(self.path / f["rgb"]), cv2.IMREAD_COLOR)
            depth = cv2.imread(str(self.path / f["depth"]), cv2.IMREAD_UNCHANGED)
            mask = cv2.imread(str(self.path / f["mask"]), cv2.IMREAD_UNCHANGED)
            if bgr is None or depth is None or mask is None:
                raise ScanError(f"frame {index} of {self.path} has missing or unreadable images")
            rgb = bgr[..., ::-1].copy()
        return stored_frame(f, rgb, depth, mask, self.meta["depth_scale_m"], self.meta["target_instance_id"])


def load_scan(path: Path) -> ScanRecord:
    path = Path(path)
    meta_path = path / "scan.json"
    if not meta_path.is_file():
        raise ScanError(f"{path} holds no scan.json: pass a directory written by 'scanbot scan'")
    try:
        meta = json.loads(meta_path.read_text())
    except json.JSONDecodeError as exc:
        raise ScanError(f"{meta_path} is corrupt ({exc}): run 'scanbot scan' again") from None
    if meta.get("format") != SCAN_FORMAT:
        raise ScanError(f"{meta_path} has format {meta.get('format')!r}, expected {SCAN_FORMAT!r}")
    i = meta["intrinsics"]
    intr = Intrinsics(i["width"], i["height"], i["fx"], i["fy"], i["cx"], i["cy"])
    return ScanRecord(path=path, meta=meta, intrinsics=intr)


@dataclass
class MemoryScan(ScanMeta):
    """A scan held in memory (experiments: no PNG round trip), with ScanRecord's interface."""

    meta: dict
    intrinsics: Intrinsics
    _frames: list[Frame]
    path: Path | None = None

    @classmethod
    def capture(cls, header: dict, frames: list[Frame], intrinsics: Intrinsics) -> MemoryScan:
        target = header["target_instance_id"]
        meta = {**header, "frames": [frame_meta(f, f"{f.index:06d}.png", target) for f in frames]}
        return cls(meta, intrinsics, frames)

    def load_frame(self, index: int) -> Frame:
        return self._frames[index]
