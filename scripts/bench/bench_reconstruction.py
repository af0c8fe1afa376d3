"""Does ICP refinement help? Reconstruction error with and without it, per misalignment source.

    python scripts/bench/bench_reconstruction.py [--seeds 2]

For each condition the scan is simulated once per seed and reconstructed from its 15 keyframes
twice (FK only, FK + trimmed ICP) with the true hand-eye transform composed with the condition's
calibration error. Printed: mean surface distance to the GT mesh, the same after the best rigid
fit (shape error, blind to a global offset), and the camera pose error. Targets (issue 3): default
noise -> mean surface distance <= 1 mm; reconstruction <= 1 s beyond the scan.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from scanbot.calibration import pose_error
from scanbot.config import Scenario, scenario_from_dict
from scanbot.evaluation.surface import aligned_surface_distance_m, surface_distance_m
from scanbot.geometry.se3 import make_T, rpy_to_R
from scanbot.models import load_mesh
from scanbot.perception.reconstruct import reconstruct
from scanbot.sim.scan import Scanner

OFF = {"noise": False, "quantization": False, "latency": False, "vibration": False}
CALIB_ERROR = make_T(rpy_to_R(np.radians([0.4, -0.4, 0.3])), np.array([0.002, -0.002, 0.001]))
CONDITIONS = {
    "no misalignment (depth noise only)": ({"encoders": OFF}, None),
    "default (all sources, default size)": ({}, None),
    "latency 30 ms": ({"encoders": {**OFF, "latency": True, "latency_s": 0.03}}, None),
    "vibration 1 mm / 0.15 deg": (
        {
            "encoders": {
                **OFF,
                "vibration": True,
                "vibration_amplitude_m": 0.001,
                "vibration_amplitude_deg": 0.15,
            }
        },
        None,
    ),
    "calibration error 3 mm / 0.6 deg": ({"encoders": OFF}, CALIB_ERROR),
}


def evaluate(scenario: Scenario, calib_error: np.ndarray | None) -> dict[bool, dict]:
    scanner = Scanner(scenario)
    world = scanner.world
    frames = [f for f in scanner.frames() if f.is_keyframe]
    X = world.T_tool_cam if calib_error is None else world.T_tool_cam @ calib_error
    mesh = load_mesh(world.target.info)
    out = {}
    for refine in (False, True):
        t0 = time.perf_counter()
        rec = reconstruct(
            frames,
            intr=world.intrinsics,
            T_tool_cam=X,
            spec=dataclasses.replace(scenario.reconstruction, refine=refine),
            segmentation=scenario.segmentation,
        )
        elapsed = time.perf_counter() - t0
        cam = np.array(
            [
                pose_error(s.T_base_cam_refined, f.T_base_cam_gt)
                for s, f in zip(rec.steps, frames, strict=False)
            ]
        )
        out[refine] = {
            "mean_mm": surface_distance_m(mesh, world.target.T_base_obj, rec.points_base).mean() * 1000,
            "aligned_mm": aligned_surface_distance_m(mesh, world.target.T_base_obj, rec.points_base).mean()
            * 1000,
            "cam_mm": cam[:, 0].mean(),
            "cam_deg": cam[:, 1].mean(),
            "time_s": elapsed,
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=2)
    args = parser.parse_args()
    header = f"{'condition':<38}{'ICP':>5}{'surface mm':>12}{'shape mm':>10}{'camera mm':>11}{'camera deg':>12}{'time s':>8}"
    print(header)
    for name, (overrides, calib_error) in CONDITIONS.items():
        rows = [
            evaluate(scenario_from_dict({**overrides, "seed": seed}), calib_error)
            for seed in range(args.seeds)
        ]
        for refine in (False, True):
            m = {k: np.mean([r[refine][k] for r in rows]) for k in rows[0][refine]}
            print(
                f"{name if not refine else '':<38}{'on' if refine else 'off':>5}{m['mean_mm']:>12.3f}{m['aligned_mm']:>10.3f}"
                f"{m['cam_mm']:>11.3f}{m['cam_deg']:>12.3f}{m['time_s']:>8.2f}"
            )


if __name__ == "__main__":
    main()
