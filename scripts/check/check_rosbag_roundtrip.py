"""The ROS 2 bag round trip on full scenes: ``run`` -> ``export-rosbag`` (MCAP and SQLite) ->
``run --scan BAG``, and the largest difference of any estimate's pose between the original and
the run from the bag (docs/rosbag.md).

    .venv/bin/python scripts/check/check_rosbag_roundtrip.py scenes/default.yaml scenes/pvc_elbow.yaml \\
        --out out/rosbag-roundtrip
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from scanbot.stages.results import estimate_poses


def scanbot(*args: str) -> float:
    t0 = time.perf_counter()
    subprocess.run([str(Path(sys.executable).parent / "scanbot"), *args, "--quiet"] if args[0] == "run" else
                   [str(Path(sys.executable).parent / "scanbot"), *args], check=True, stdout=subprocess.DEVNULL)  # fmt: skip
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, default=Path("out/rosbag-roundtrip"))
    args = ap.parse_args()
    shutil.rmtree(args.out, ignore_errors=True)
    rows = []
    for scenario in args.scenarios:
        base = args.out / scenario.stem
        scanbot("run", str(scenario), "--out", str(base / "run"))
        original = estimate_poses(json.loads((base / "run" / "results.json").read_text()))
        for fmt in ("mcap", "sqlite3"):
            bag = base / f"bag-{fmt}"
            export_s = scanbot("export-rosbag", str(base / "run"), "--out", str(bag), "--format", fmt)
            size_mb = sum(f.stat().st_size for f in bag.iterdir()) / 1e6
            run_s = scanbot("run", str(scenario), "--scan", str(bag), "--out", str(base / f"again-{fmt}"))
            again = estimate_poses(json.loads((base / f"again-{fmt}" / "results.json").read_text()))
            assert original.keys() == again.keys()
            worst = max(float(np.abs(original[k] - again[k]).max()) for k in original)
            rows.append((scenario.stem, fmt, len(original), worst, size_mb, export_s, run_s))
            shutil.rmtree(bag)  # a few hundred MB each
    print("| scene | storage | estimates | largest pose difference | bag MB | export s | run from bag s |")
    print("|---|---|---|---|---|---|---|")
    for name, fmt, n, worst, size, export_s, run_s in rows:
        print(f"| {name} | {fmt} | {n} | {worst:.1e} | {size:.0f} | {export_s:.1f} | {run_s:.1f} |")
    return 0 if all(r[3] < 1e-9 for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
