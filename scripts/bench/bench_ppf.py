"""scanbot's PPF beside OpenCV's cv2.ppf_match_3d_PPF3DDetector on the same inputs.

    python scripts/bench/bench_ppf.py [--model pvc_tee] [--model-points 4000] [--scan-dir out/bench/default-0]

Model: the mesh sampled to --model-points points with normals. Scene: the default scan's middle
keyframe as the pipeline segments it (about 2000 points), and the 15-keyframe reconstruction.
Both detectors use (0.05, 0.05) relative sampling and distance steps; OpenCV's result is refined
by its own ICP (cv2.ppf_match_3d_ICP), ours by scanbot's. Printed: training time, matching time
and the symmetry-aware error of the best pose. OpenCV's training at 4000 points takes minutes.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np
import trimesh

from scanbot.commands import reconstruction_in
from scanbot.config import PPFSpec, load_scenario
from scanbot.estimators import EstimatorContext, ModelCloud, get_estimator_class, model_cloud
from scanbot.estimators.ppf import orient_from_mean, train
from scanbot.evaluation.metrics import pose_errors
from scanbot.models import get_model, load_mesh
from scanbot.perception.views import ObjectCloud, ViewSource


def opencv_ppf(model_pc: np.ndarray, scene_pc: np.ndarray) -> tuple[float, float, np.ndarray | None]:
    detector = cv2.ppf_match_3d_PPF3DDetector(0.05, 0.05)
    t0 = time.perf_counter()
    detector.trainModel(model_pc)
    train_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    results = detector.match(scene_pc, 1.0 / 5.0, 0.05)
    if results:
        icp = cv2.ppf_match_3d_ICP(100, 0.005, 2.5, 8)
        _, results = icp.registerModelToScene(model_pc, scene_pc, results[:5])
    match_s = time.perf_counter() - t0
    return train_s, match_s, (np.asarray(results[0].pose, dtype=float) if results else None)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=Path("scenes/default.yaml"))
    parser.add_argument("--model-points", type=int, default=4000)
    parser.add_argument("--work", type=Path, default=Path("out/bench/default-0"))
    parser.add_argument("--skip-opencv", action="store_true")
    args = parser.parse_args()
    scenario = load_scenario(args.scenario).replace(seed=0)
    info = get_model(scenario.target.model)
    mesh = load_mesh(info)
    pts, face = trimesh.sample.sample_surface_even(mesh, args.model_points, seed=0)
    normals = orient_from_mean(np.asarray(pts), mesh.face_normals[face])
    model_pc = np.hstack([pts, normals]).astype(np.float32)
    ours_model = ModelCloud(info, np.asarray(pts), normals, np.asarray(mesh.vertices), float(mesh.area))
    done = reconstruction_in(scenario, args.work, rlog=None, progress=False)
    scan = done.scan
    T_gt = scan.T_base_obj_gt
    views = ViewSource.of_scan(
        scan,
        T_tool_cam=done.result.T_tool_cam,
        segmentation=scenario.segmentation,
        reconstruction=scenario.reconstruction,
    )
    obs = {"single": views.view(scan.keyframes[len(scan.keyframes) // 2]).cloud, "multi": done.result.cloud}
    full_model = model_cloud(info)
    ppf = get_estimator_class("ppf")(
        PPFSpec(), model=full_model, context=EstimatorContext(scan.intrinsics, scenario.trajectory.standoff_m)
    )

    def errors(T):
        return pose_errors(
            T, T_gt, points_obj=full_model.vertices, symmetries=info.symmetries(), diameter_m=info.diameter_m
        )

    t0 = time.perf_counter()
    train(ours_model, PPFSpec())
    ours_train_s = time.perf_counter() - t0
    print(
        f"model {info.name}: {args.model_points} points; scenes: single {len(obs['single'].points_base)} points, "
        f"multi {len(obs['multi'].points_base)} points"
    )
    print(f"{'detector':<10}{'scene':<8}{'train s':>9}{'match s':>9}{'rot err deg':>13}{'trans err mm':>14}")
    for mode in ("single", "multi"):
        o: ObjectCloud = obs[mode]
        est = ppf.estimate_cloud(o)
        err = errors(est.best)
        print(
            f"{'scanbot':<10}{mode:<8}{ours_train_s:>9.2f}{est.time_s:>9.3f}{err.rot_err_deg:>13.3f}{err.trans_err_mm:>14.3f}"
        )
        if args.skip_opencv:
            continue
        scene_pc = np.hstack([o.points_base, orient_from_mean(o.points_base, o.normals_base)]).astype(
            np.float32
        )
        train_s, match_s, T = opencv_ppf(model_pc, scene_pc)
        if T is None:
            print(f"{'opencv':<10}{mode:<8}{train_s:>9.2f}{match_s:>9.3f}  no pose")
            continue
        err = errors(T)
        print(
            f"{'opencv':<10}{mode:<8}{train_s:>9.2f}{match_s:>9.3f}{err.rot_err_deg:>13.3f}{err.trans_err_mm:>14.3f}"
        )


if __name__ == "__main__":
    main()
