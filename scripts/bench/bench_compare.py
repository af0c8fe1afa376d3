"""The speed of ``scanbot compare``: trials per second with a process pool, and a trial's own time.

    python scripts/bench/bench_compare.py [--trials 10] [--workers 2] [--scenes default pvc_elbow ...]

Runs ``scanbot compare`` on the scenes (default: the paper's four objects) into a fresh
directory, every estimator and fusion strategy, and prints the wall time over the trials (the
throughput: with --workers 2 two trials run side by side) and the median of the trials' own
``wall_s`` (scan, reconstruction, estimators and fusions of one trial, while another shares the
cores). Target (issue 12): a trial <= 10 s with --workers 2.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PAPER = ["default", "pvc_elbow", "pvc_valve", "pvc_junction_box"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument(
        "--scenes", nargs="+", default=PAPER, help="scenes/NAME.yaml (default: the paper's four)"
    )
    args = parser.parse_args()
    scanbot = Path(sys.executable).parent / "scanbot"
    scenes = [str(ROOT / "scenes" / f"{name}.yaml") for name in args.scenes]
    work = Path(tempfile.mkdtemp(prefix="bench_compare-"))
    try:
        t0 = time.perf_counter()
        subprocess.run(
            [str(scanbot), "compare", *scenes, "--trials", str(args.trials), "--workers", str(args.workers),
             "--out", str(work / "exp"), "--quiet"],
            check=True, cwd=ROOT, env={**os.environ, "CI": "1"}, stdout=subprocess.DEVNULL,
        )  # fmt: skip
        wall = time.perf_counter() - t0
        trials = [json.loads(p.read_text()) for p in sorted((work / "exp" / "trials").glob("*/*.json"))]
    finally:
        shutil.rmtree(work, ignore_errors=True)
    own = [t["wall_s"] for t in trials]
    failed = sum(t["failed"] for t in trials)
    print(f"scanbot compare, {len(args.scenes)} scenes x {args.trials} trials, --workers {args.workers}: "
          f"{wall:.1f} s wall, {wall / len(trials):.2f} s per trial (target <= 10 s)")  # fmt: skip
    print(f"a trial's own wall time: median {statistics.median(own):.1f} s ({min(own):.1f}-{max(own):.1f} s)"
          f"{f'; {failed} failed' if failed else ''}")  # fmt: skip


if __name__ == "__main__":
    main()
