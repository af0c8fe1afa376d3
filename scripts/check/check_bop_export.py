"""Read an export with the BOP toolkit's own loaders and check it against the scan it came from.

    python scripts/check/check_bop_export.py RUN_DIR BOP_DIR --bop-toolkit PATH

PATH is a checkout of https://github.com/thodan/bop_toolkit (the folder holding
``bop_toolkit_lib``; it needs ``pip install imageio pypng``; scanbot does not ship it). Checks:
``inout.load_json``/``load_cam_params`` read camera.json and models_info.json, ``load_scene_camera``,
``load_scene_gt`` and ``load_json(keys_to_int=True)`` read the scene, ``load_ply`` reads every
model, ``load_depth`` x depth_scale equals the scan's depth in mm, the GT poses equal
inv(T_base_cam_gt) T_base_obj_gt in mm, and ``check_bop_results`` accepts every result CSV.
Exit 1 on the first failure.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("bop_dir", type=Path)
    ap.add_argument("--bop-toolkit", type=Path, required=True)
    args = ap.parse_args()
    sys.path.insert(0, str(args.bop_toolkit))
    from bop_toolkit_lib import inout  # noqa: PLC0415 - the user's checkout

    scan_dir = args.run_dir / "scan" if (args.run_dir / "scan").is_dir() else args.run_dir
    scan = json.loads((scan_dir / "scan.json").read_text())
    bop = args.bop_dir
    cam = inout.load_cam_params(bop / "camera.json")
    assert cam["im_size"] == (scan["intrinsics"]["width"], scan["intrinsics"]["height"])
    assert np.allclose(cam["K"], scan["intrinsics"]["K"])
    models_info = inout.load_json(bop / "models" / "models_info.json", keys_to_int=True)
    for obj_id, info in models_info.items():
        model = inout.load_ply(bop / "models" / f"obj_{obj_id:06d}.ply")
        extent = model["pts"].max(0) - model["pts"].min(0)
        assert np.allclose(extent, [info["size_x"], info["size_y"], info["size_z"]], atol=0.5), (extent, info)
    scene = bop / "test" / "000000"
    scene_camera = inout.load_scene_camera(scene / "scene_camera.json")
    scene_gt = inout.load_scene_gt(scene / "scene_gt.json")
    scene_gt_info = inout.load_json(scene / "scene_gt_info.json", keys_to_int=True)
    worst_t_mm, worst_R, worst_depth_mm = 0.0, 0.0, 0.0
    for f in scan["frames"]:
        im_id = f["index"]
        T_cam_base = np.linalg.inv(np.asarray(f["T_base_cam_gt"]))
        for gt, T_base_obj in zip(scene_gt[im_id], f["T_base_obj_gt"], strict=True):
            T = T_cam_base @ np.asarray(T_base_obj)
            worst_R = max(worst_R, float(np.abs(gt["cam_R_m2c"] - T[:3, :3]).max()))
            worst_t_mm = max(worst_t_mm, float(np.abs(gt["cam_t_m2c"].ravel() - T[:3, 3] * 1000).max()))
        assert len(scene_gt_info[im_id]) == len(scene_gt[im_id])
        depth_mm = inout.load_depth(scene / "depth" / f"{im_id:06d}.png") * scene_camera[im_id]["depth_scale"]
        ours = cv2.imread(str(scan_dir / f["depth"]), cv2.IMREAD_UNCHANGED) * scan["depth_scale_m"] * 1000
        worst_depth_mm = max(worst_depth_mm, float(np.abs(depth_mm - ours).max()))
        assert scene_camera[im_id]["cam_R_w2c"].shape == (3, 3) and scene_camera[im_id][
            "cam_t_w2c"
        ].shape == (3, 1)
    print(f"{len(scan['frames'])} frames read by the toolkit; GT |dR| <= {worst_R:.1e}, "
          f"|dt| <= {worst_t_mm:.1e} mm; depth |d| <= {worst_depth_mm:.1e} mm")  # fmt: skip
    # the PNGs hold the same uint16 values; load_depth's float32 rounds them (< 1e-3 mm at 4 m)
    assert worst_R < 1e-9 and worst_t_mm < 1e-6 and worst_depth_mm < 1e-3
    targets = inout.load_json(bop / "test_targets_bop19.json")
    assert targets and all(set(t) == {"im_id", "inst_count", "obj_id", "scene_id"} for t in targets)
    csvs = sorted((bop / "results").glob("*.csv")) if (bop / "results").is_dir() else []
    for csv in csvs:
        ok, message = inout.check_bop_results(csv)
        if not ok:
            print(f"check_bop_results refuses {csv.name}: {message}")
            return 1
        _, method, dataset, split, _, ext = inout.parse_result_filename(csv.name)
        assert (split, ext) == ("test", "csv") and method.count("-") == 1, csv.name
    print(f"check_bop_results accepts all {len(csvs)} CSVs; {len(targets)} targets")
    return 0


if __name__ == "__main__":
    sys.exit(main())
