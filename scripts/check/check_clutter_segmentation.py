"""Each segmentation method's target mask against the truth, on cluttered scans (docs/clutter.md):
per seed, the median and the lowest IoU over the keyframes, and the target's median visib_fract.

    python scripts/check/check_clutter_segmentation.py [scenes/default.yaml] [--seeds 5]
        [--set clutter.count=4 --set clutter.spread_m=0.12 --set clutter.clearance_m=-0.04]

The masks are each segmentation's own (before the views erode them by
reconstruction.mask_erosion_px), as results.json's ``segmentation`` judges them; the truth is the
target's visible pixels with depth in the simulator's instance mask. The views sit at the true
hand-eye transform (segmentation does not depend on a calibration's error here).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from scanbot.config import SegmentationSpec, load_scenario  # noqa: E402
from scanbot.perception.segment import mask_iou  # noqa: E402
from scanbot.perception.views import ViewSource  # noqa: E402
from scanbot.stages.scan import capture_scan  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
PILE = ["clutter.count=4", "clutter.spread_m=0.12", "clutter.clearance_m=-0.04"]
METHODS = ("colour", "depth", "truth")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default="scenes/default.yaml")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument(
        "--set", action="append", default=None, metavar="KEY=VALUE", help="default: the pile above"
    )
    args = ap.parse_args()
    settings = PILE if args.set is None else args.set
    path = REPO / args.scenario if not Path(args.scenario).is_absolute() else Path(args.scenario)
    print(f"{args.scenario} with {' '.join(settings)}")
    print("| seed | visib_fract median | " + " | ".join(f"{m} IoU median (min)" for m in METHODS) + " |")
    print("|---|---|" + "---|" * len(METHODS))
    medians: dict[str, list[float]] = {m: [] for m in METHODS}
    for seed in range(args.seeds):
        scenario = load_scenario(path, settings=[*settings, f"seed={seed}"])
        scan = capture_scan(scenario)
        truth = {i: scan.load_frame(i).truth_mask & (scan.load_frame(i).depth_m > 0) for i in scan.keyframes}
        visib = [scan.frames[i].get("visib_fract", 1.0) for i in scan.keyframes]
        cells = []
        for method in METHODS:
            views = ViewSource.of_scan(scan, T_tool_cam=np.asarray(scan.meta["T_tool_cam_true"]),
                                       segmentation=SegmentationSpec(method=method),
                                       reconstruction=scenario.reconstruction)  # fmt: skip
            ious = [
                0.0
                if views.view(i).segmentation() is None
                else mask_iou(views.view(i).segmentation()[4], truth[i])
                for i in scan.keyframes
            ]
            medians[method].append(float(np.median(ious)))
            cells.append(f"{np.median(ious):.2f} ({np.min(ious):.2f})")
        print(f"| {seed} | {np.median(visib):.2f} | " + " | ".join(cells) + " |", flush=True)
    print("| all seeds, median | | " + " | ".join(f"{np.median(medians[m]):.2f}" for m in METHODS) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
