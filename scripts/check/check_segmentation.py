"""Mean IoU of the automatic colour segmentation with the true instance mask, over the keyframes
of each scenario's scan, for several ``segmentation.grow_fraction`` values (docs/reconstruction.md).

    python scripts/check/check_segmentation.py [scenes/pvc_tee.yaml ...] [--grow 0,0.1,0.2,0.3]
        [--set preset=realistic ...]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from scanbot.config import load_scenario  # noqa: E402
from scanbot.perception.segment import mask_iou, segment_object  # noqa: E402
from scanbot.stages.scan import capture_scan  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
DEFAULT = [f"scenes/{n}.yaml" for n in ("pvc_tee", "carton", "can", "profile", "freeform")]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", default=DEFAULT)
    ap.add_argument("--grow", default="0,0.1,0.2,0.3", help="comma-separated grow_fraction values")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="as scanbot run takes it")
    args = ap.parse_args()
    grows = [float(g) for g in args.grow.split(",")]
    print("| scenario | " + " | ".join(f"grow {g:g}" for g in grows) + " |")
    print("|---|" + "---|" * len(grows))
    for path in args.scenarios:
        scenario = load_scenario(
            REPO / path if not Path(path).is_absolute() else Path(path), settings=args.set
        )
        scan = capture_scan(scenario)
        target = scan.target["instance_id"]
        frames = [scan.load_frame(i) for i in scan.keyframes]
        cells = []
        for g in grows:
            spec = dataclasses.replace(scenario.segmentation, grow_fraction=g)
            ious = [mask_iou(segment_object(f.rgb, f.depth_m, spec), f.mask == target) for f in frames]
            cells.append(f"{np.mean(ious):.3f} (min {np.min(ious):.3f})")
        print(f"| {scenario.name} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
