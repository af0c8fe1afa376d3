"""LINE-2D per-frame matching with and without the occlusion check, on the same frames, in turn.

    python scripts/bench/bench_line2d_occlusion.py [--scenes scenes/default.yaml scenes/clutter_pvc_junction_box.yaml]
        [--seed 1] [--frames 28] [--max-occluded 0.3] [--work out/bench-l2d]

Each scene is scanned once into --work (reused on later runs). --frames frames spread over the
scan are matched by match_frame with the scenario's LINE-2D settings and
max_occluded_fraction = --max-occluded (the check on, the matcher at a lower floor), and with
max_occluded_fraction 0 (OpenCV's score of all features at the threshold), alternately, in
--rounds rounds. Printed per scene: the median time per frame of each and their ratio, the
frames with a match in each, and the hidden share of the best matches that have one.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from scanbot.commands import reconstruction_in
from scanbot.config import load_scenario
from scanbot.estimators.line2d import match_frame
from scanbot.estimators.line2d_library import load_or_build_library
from scanbot.models import get_model


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--scenes",
        nargs="+",
        type=Path,
        default=[Path("scenes/default.yaml"), Path("scenes/clutter_pvc_junction_box.yaml")],
    )
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--frames", type=int, default=28, help="how many frames, spread over the scan")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--max-occluded", type=float, default=0.3)
    parser.add_argument("--work", type=Path, default=Path("out/bench-l2d"))
    args = parser.parse_args()
    for scene in args.scenes:
        scenario = load_scenario(scene).replace(seed=args.seed)
        done = reconstruction_in(
            scenario, args.work / f"{scenario.name}-{args.seed}", rlog=None, progress=False
        )
        scan = done.scan
        spec = dataclasses.replace(scenario.estimators["line2d"], max_occluded_fraction=args.max_occluded)
        strict = dataclasses.replace(spec, max_occluded_fraction=0.0)
        distances = tuple(spec.distances_m or (scenario.trajectory.standoff_m,))
        lib = load_or_build_library(
            get_model(scan.target["model"], scan.models_dir), scan.intrinsics, spec, distances, progress=False
        )
        picks = np.linspace(0, len(scan.frames) - 1, args.frames).round().astype(int)
        frames = [scan.load_frame(int(i)) for i in picks]
        times: dict[str, list[float]] = {"check": [], "opencv": []}
        found: dict[str, list] = {}
        for _ in range(args.rounds):
            for label, s in (("check", spec), ("opencv", strict)):
                t0 = time.perf_counter()
                found[label] = [match_frame(lib, f.rgb, f.depth_m, scan.intrinsics, s) for f in frames]
                times[label].append((time.perf_counter() - t0) / len(frames))
        check, opencv = (float(np.median(times[k])) * 1e3 for k in ("check", "opencv"))
        hidden = [m[0].hidden_fraction for m in found["check"] if m]
        partly = [h for h in hidden if h > 0]
        print(
            f"{scenario.name} (seed {args.seed}, {len(frames)} frames, {len(lib)} templates): "
            f"{check:.1f} ms/frame with the check, {opencv:.1f} without = {check / opencv:.2f} x; "
            f"frames with a match {sum(map(bool, found['check']))} / {sum(map(bool, found['opencv']))}; "
            f"best match partly hidden in {len(partly)}"
            + (f" (median {np.median(partly):.0%} of its features)" if partly else "")
        )


if __name__ == "__main__":
    main()
