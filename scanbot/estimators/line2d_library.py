"""LINE-2D template library (Hinterstoisser et al., PAMI 2012; cv2.linemod.getDefaultLINE, colour
gradients): the model rendered alone (MuJoCo offscreen, the scan's camera model) from viewpoints
spread evenly over the upper view sphere (icosphere vertices, as Hinterstoisser samples), at the
configured distances; each view is turned in the image plane in steps (turning the image about the
principal point is exactly a turn of the camera about its optical axis). Every template stores
its object rotation, distance, the pixel of the model's bounding-box centre (where the camera
aims) relative to the template's box, the depth offset from the visible surface to that centre,
its mask, and its features and 32 surface pixels with their depths (line2d_occlusion.py's
tables, to tell a feature something hides from one the image lacks).

The library is cached on disk, keyed by the model file's hash, the camera and the sampling
parameters; a stale or corrupt cache is rebuilt, never used.
"""

from __future__ import annotations

import os
import shutil
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import mujoco
import numpy as np
import trimesh
from tqdm import tqdm

from scanbot.config import Line2DSpec
from scanbot.estimators.line2d_occlusion import OcclusionTables, template_row
from scanbot.geometry.camera import Intrinsics, convert_camera_axes
from scanbot.geometry.se3 import inv_T, look_at, quat_wxyz_from_R, rpy_to_R
from scanbot.io import atomic_path, cache_dir, digest
from scanbot.models import ModelInfo, load_mesh
from scanbot.progress import shown_path, status
from scanbot.sim.camera import RGBDRenderer
from scanbot.sim.world import World

CLASS_ID = "object"
# 2: templates aim at the bounding-box centre, not the model origin; 3: features and surface
# samples for the occlusion check
LIBRARY_FORMAT = "line2d/3"


def view_directions(subdivisions: int, min_elevation_deg: float) -> np.ndarray:
    """Unit vectors (V, 3) from the object toward the camera: icosphere vertices at least
    ``min_elevation_deg`` above the horizontal."""
    v = trimesh.creation.icosphere(subdivisions=subdivisions).vertices
    v = v / np.linalg.norm(v, axis=1, keepdims=True)
    return v[np.degrees(np.arcsin(np.clip(v[:, 2], -1, 1))) >= min_elevation_deg - 1e-9]


def _template_world(info: ModelInfo, intr: Intrinsics) -> World:
    """The model alone at the origin, lit by the camera's headlight, seen by a mocap camera."""
    spec = mujoco.MjSpec()
    spec.visual.global_.offwidth = max(intr.width, 640)
    spec.visual.global_.offheight = max(intr.height, 480)
    spec.visual.headlight.ambient = [0.3, 0.3, 0.3]
    spec.visual.headlight.diffuse = [0.6, 0.6, 0.6]
    mesh = load_mesh(info)
    m = spec.add_mesh(name="model")
    m.uservert = np.asarray(mesh.vertices).flatten().tolist()
    m.userface = np.asarray(mesh.faces, dtype=np.int32).flatten().tolist()
    spec.worldbody.add_geom(
        name="model", type=mujoco.mjtGeom.mjGEOM_MESH, meshname="model", rgba=[0.88, 0.88, 0.85, 1]
    )
    rig = spec.worldbody.add_body(name="rig", mocap=True)
    rig.add_camera(name="cam", fovy=intr.fovy_deg)
    model = spec.compile()
    model.vis.map.znear = 0.02 / model.stat.extent
    model.vis.map.zfar = 10.0 / model.stat.extent
    geom_instance = np.ones(model.ngeom, dtype=np.uint16)
    return World(model, intr, np.eye(4), [], np.zeros(0, int), np.zeros(0, int), 0, -1, geom_instance)


@dataclass
class TemplateLibrary:
    detector: cv2.linemod.Detector
    R_cam_obj: np.ndarray  # (N, 3, 3) object rotation in the template camera
    distance_m: np.ndarray  # (N,)
    anchor_px: np.ndarray  # (N, 2) pixel of the model's bounding-box centre relative to the template box
    anchor_depth_offset_m: (
        np.ndarray
    )  # (N,) that centre's depth minus the median depth of the visible surface
    boxes: np.ndarray  # (N, 4) x, y, w, h of the template in its source image
    masks: list[np.ndarray]  # (h, w) bool per template
    occlusion: OcclusionTables  # features and surface samples with their depths
    anchor_obj: np.ndarray = field(default_factory=lambda: np.zeros(3))  # the centre in the model frame
    build_s: float = 0.0
    from_cache: bool = False

    def __len__(self) -> int:
        return len(self.distance_m)


def _params_digest(info: ModelInfo, intr: Intrinsics, spec: Line2DSpec, distances: tuple[float, ...]) -> str:
    # the mesh's content and the point the camera aims at, not the model's name: the same mesh
    # under another name (a BOP export's obj_000002) reuses the library
    return digest(
        {
            "model": info.file_hash(),
            "aim_obj_nm": [round(float(c) * 1e9) for c in info.centre_m],
            "camera": intr.to_dict(),
            "views": [spec.subdivisions, spec.min_elevation_deg, spec.inplane_step_deg, list(distances)],
            "format": LIBRARY_FORMAT,
            "opencv": cv2.__version__,
        }
    )


def build_library(
    info: ModelInfo,
    intr: Intrinsics,
    spec: Line2DSpec,
    distances: tuple[float, ...],
    *,
    progress: bool = True,
) -> TemplateLibrary:
    t0 = time.perf_counter()
    world = _template_world(info, intr)
    data = mujoco.MjData(world.model)
    renderer = RGBDRenderer(world)
    detector = cv2.linemod.getDefaultLINE()
    R_list, d_list, anchor_list, off_list, boxes, masks = [], [], [], [], [], []
    rows = []  # for the occlusion tables
    angles = np.arange(0.0, 360.0, spec.inplane_step_deg)
    views = [(v, d) for d in distances for v in view_directions(spec.subdivisions, spec.min_elevation_deg)]
    centre = (intr.cx, intr.cy)
    anchor = info.centre_m  # the camera aims at the bounding-box centre, whatever the origin
    try:
        for v, d in tqdm(views, desc=f"templates {info.name}", unit="view", disable=not progress):
            up = (1.0, 0.0, 0.0) if abs(v[2]) > 0.999 else (0.0, 0.0, 1.0)
            T_obj_cam = look_at(anchor + d * v, anchor, up=up)
            T_mj = convert_camera_axes(T_obj_cam)
            data.mocap_pos[0] = T_mj[:3, 3]
            data.mocap_quat[0] = quat_wxyz_from_R(T_mj[:3, :3])
            mujoco.mj_forward(world.model, data)
            rgb, depth, mask = renderer.render(data)
            R0 = inv_T(T_obj_cam)[:3, :3]
            for a in angles:
                M = cv2.getRotationMatrix2D(centre, float(a), 1.0)
                size = (intr.width, intr.height)
                rgb_a = cv2.warpAffine(rgb, M, size, flags=cv2.INTER_LINEAR)
                mask_a = cv2.warpAffine((mask > 0).astype(np.uint8) * 255, M, size, flags=cv2.INTER_NEAREST)
                depth_a = cv2.warpAffine(depth, M, size, flags=cv2.INTER_NEAREST)
                tid, box = detector.addTemplate([rgb_a[..., ::-1].copy()], CLASS_ID, mask_a)
                if tid < 0:
                    continue
                x, y, w, h = (int(b) for b in box)
                surface = depth_a[(mask_a > 0) & (depth_a > 0)]
                features = detector.getTemplates(CLASS_ID, tid)[0].features
                F = np.array([(f.x, f.y, f.label) for f in features], int).reshape(-1, 3)
                rows.append(template_row(F, depth_a, mask_a > 0, (x, y, w, h)))
                # image turned by a (counter-clockwise) = camera turned by -a about its optical axis
                R_list.append(rpy_to_R(np.array([0.0, 0.0, -np.radians(a)])) @ R0)
                d_list.append(d)
                anchor_list.append((centre[0] - x, centre[1] - y))  # the aim point projects there
                off_list.append(d - float(np.median(surface)))
                boxes.append((x, y, w, h))
                masks.append(mask_a[y : y + h, x : x + w] > 0)
    finally:
        renderer.close()
    return TemplateLibrary(
        detector,
        np.array(R_list),
        np.array(d_list),
        np.array(anchor_list, dtype=float),
        np.array(off_list),
        np.array(boxes, dtype=int),
        masks,
        OcclusionTables.stack(rows),
        anchor_obj=np.asarray(anchor, float),
        build_s=time.perf_counter() - t0,
    )


@contextmanager
def _working_directory(folder: Path):
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        yield
    finally:
        os.chdir(cwd)


def _save(lib: TemplateLibrary, folder: Path, key: str) -> None:
    with atomic_path(folder) as tmp:
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        _write(lib, tmp, key)


def _write(lib: TemplateLibrary, tmp: Path, key: str) -> None:
    with _working_directory(tmp):  # linemod reads and writes class files relative to it
        lib.detector.writeClasses("templates_%s.yml.gz")
    packed = [np.packbits(m.ravel()) for m in lib.masks]
    np.savez_compressed(
        tmp / "meta.npz",
        digest=key,
        R_cam_obj=lib.R_cam_obj,
        distance_m=lib.distance_m,
        anchor_px=lib.anchor_px,
        anchor_depth_offset_m=lib.anchor_depth_offset_m,
        anchor_obj=lib.anchor_obj,
        boxes=lib.boxes,
        mask_bits=np.concatenate(packed) if packed else np.zeros(0, np.uint8),
        mask_lengths=np.array([len(p) for p in packed]),
        **lib.occlusion.arrays(),
        build_s=lib.build_s,
    )


def _load(folder: Path, key: str) -> TemplateLibrary | None:
    try:
        with np.load(folder / "meta.npz") as z:
            if str(z["digest"]) != key:
                return None
            boxes = z["boxes"]
            bits, lengths = z["mask_bits"], z["mask_lengths"]
            starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
            masks = [
                np.unpackbits(bits[s : s + n])[: w * h].reshape(h, w).astype(bool)
                for s, n, (_, _, w, h) in zip(starts, lengths, boxes, strict=True)
            ]
            lib = TemplateLibrary(
                cv2.linemod.getDefaultLINE(),
                z["R_cam_obj"],
                z["distance_m"],
                z["anchor_px"],
                z["anchor_depth_offset_m"],
                boxes,
                masks,
                OcclusionTables.from_arrays(z),
                anchor_obj=z["anchor_obj"],
                build_s=float(z["build_s"]),
                from_cache=True,
            )
        with _working_directory(folder):
            lib.detector.readClasses([CLASS_ID], "templates_%s.yml.gz")
        if lib.detector.numTemplates() != len(lib) or len(lib.occlusion) != len(lib):
            return None
        return lib
    except (OSError, ValueError, KeyError, cv2.error):
        return None


def load_or_build_library(
    info: ModelInfo,
    intr: Intrinsics,
    spec: Line2DSpec,
    distances: tuple[float, ...],
    *,
    progress: bool = True,
) -> TemplateLibrary:
    """The cached library for this mesh (its content, whatever its name), camera and sampling,
    else built (with a progress bar) and stored; a stale or corrupt cache is rebuilt. A status
    line says which, and where the library is."""
    key = _params_digest(info, intr, spec, distances)
    folder = cache_dir() / "line2d" / key
    if folder.is_dir():
        lib = _load(folder, key)
        if lib is not None:
            status(
                f"LINE-2D templates of {info.name}: {len(lib)} reused from {shown_path(folder)}", once=True
            )
            return lib
    count = len(distances) * len(view_directions(spec.subdivisions, spec.min_elevation_deg))
    count *= len(np.arange(0.0, 360.0, spec.inplane_step_deg))
    status(
        f"LINE-2D templates of {info.name}: rendering {count} (first use of this mesh, camera and "
        "template sampling; cached afterwards)"
    )
    lib = build_library(info, intr, spec, distances, progress=progress)
    _save(lib, folder, key)
    status(
        f"LINE-2D templates of {info.name}: {len(lib)} built in {lib.build_s:.0f} s -> {shown_path(folder)}"
    )
    return lib
