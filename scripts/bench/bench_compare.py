"""The speed of ``scanbot compare``: trials per second with a process pool, and a trial's own time;
with --sweep, the cost of a sweep beside the same experiment without it, in the same run.

    python scripts/bench/bench_compare.py [--trials 10] [--workers 2] [--scenes default pvc_elbow ...]
    python scripts/bench/bench_compare.py --trials 4 --sweep estimators.ppf.angle_bins=12,24,30,36

Runs ``scanbot compare`` on the scenes (default: the paper's four objects) into a fresh
directory, every estimator and fusion strategy, and prints the wall time over the trials (the
throughput: with --workers 2 two trials run side by side) and the median of the trials' own
``wall_s`` (scan, reconstruction, estimators and fusions of one trial, while another shares the
cores). With --sweep it then runs the same experiment with the sweep (each seed's scan,
reconstruction and unswept estimators shared by the sweep's values) and prints the ratio of the
two wall times. Targets: a trial <= 6 s with --workers 2; a 4-value sweep of an estimator
parameter <= 1.5 x the experiment without it.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from yardstick import yardstick_ms  # noqa: E402

PAPER = ["default", "pvc_elbow", "pvc_valve", "pvc_junction_box"]


def compare(scanbot: Path, scenes: list[str], args, work: Path, extra: list[str]) -> tuple[float, list[dict]]:
    """One ``scanbot compare`` into a fresh directory: its wall time and its trials."""
    out = work / f"exp{len(list(work.iterdir()))}"
    t0 = time.perf_counter()
    subprocess.run(
        [str(scanbot), "compare", *scenes, "--trials", str(args.trials), "--workers", str(args.workers),
         "--out", str(out), "--quiet", *extra],
        check=True, cwd=ROOT, env={**os.environ, "CI": "1"}, stdout=subprocess.DEVNULL,
    )  # fmt: skip
    wall = time.perf_counter() - t0
    return wall, [json.loads(p.read_text()) for p in sorted((out / "trials").glob("*/*.json"))]


def peak_rss_mb() -> float:
    """The largest process so far among this script's finished children and theirs (the compare
    process or one of its trial workers)."""
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument(
        "--scenes", nargs="+", default=PAPER, help="scenes/NAME.yaml (default: the paper's four)"
    )
    parser.add_argument("--sweep", default=None, help="KEY=V1,V2,...: also the experiment with this sweep")
    args = parser.parse_args()
    scanbot = Path(sys.executable).parent / "scanbot"
    scenes = [str(ROOT / "scenes" / f"{name}.yaml") for name in args.scenes]
    work = Path(tempfile.mkdtemp(prefix="bench_compare-"))
    try:
        yard = [yardstick_ms()]
        wall, trials = compare(scanbot, scenes, args, work, [])
        peak = peak_rss_mb()
        yard.append(yardstick_ms())
        if args.sweep:
            swept_wall, swept = compare(scanbot, scenes, args, work, ["--sweep", args.sweep])
            yard.append(yardstick_ms())
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(f"yardstick: {' -> '.join(f'{y:.1f}' for y in yard)} ms/frame (before, between and after the runs)")
    own = [t["wall_s"] for t in trials]
    failed = sum(t["failed"] for t in trials)
    print(f"scanbot compare, {len(args.scenes)} scenes x {args.trials} trials, --workers {args.workers}: "
          f"{wall:.1f} s wall, {wall / len(trials):.2f} s per trial (target <= 6 s)")  # fmt: skip
    print(f"a trial's own wall time: median {statistics.median(own):.1f} s ({min(own):.1f}-{max(own):.1f} s)"
          f"{f'; {failed} failed' if failed else ''}")  # fmt: skip
    print(f"peak RSS of its largest process (compare or a trial worker): {peak:.0f} MB")
    if args.sweep:
        values = len(swept) // len(trials)
        print(f"with --sweep {args.sweep}: {len(swept)} trials ({values} values), {swept_wall:.1f} s wall = "
              f"{swept_wall / wall:.2f} x the experiment without it (target <= 1.5 x for 4 values); "
              f"peak RSS {peak_rss_mb():.0f} MB")  # fmt: skip


if __name__ == "__main__":
    main()
