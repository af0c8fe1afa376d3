"""Reproduce the paper's Table 2 and Fig. 7: 4 objects x 3 estimators x single/multi view.

    python scripts/docs/reproduce_table2.py [--trials 100] [--workers 2] [--out out/table2]
    python scripts/docs/reproduce_table2.py --preset realistic --trials 20

Runs `scanbot compare` on the object scenarios (the paper's four, and for the ideal preset the
four shapes of docs/models.md too; ``--scenes`` to choose) and writes docs/results.md with the tables,
the histograms (copied to docs/results/) and the machine, date and wall time; with
``--preset realistic``, docs/results_realistic.md (figures in docs/results_realistic/), which sets
the paper's Table 2 beside the simulator's, per object and pooled, with the ratio per cell.
Resumable: rerun the same command after an interruption.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import shutil
import time
from pathlib import Path

from scanbot.config import load_scenario
from scanbot.experiments.compare import run_compare
from scanbot.experiments.paper import ESTIMATORS, multi_below_single, paper_comparison

ROOT = Path(__file__).resolve().parents[2]
SCENES = ["pvc_elbow", "pvc_tee", "pvc_valve", "pvc_junction_box"]  # the paper's four objects
SHAPES = ["carton", "can", "profile", "freeform"]  # docs/models.md: hard for other reasons


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "table2")
    parser.add_argument("--docs", type=Path, default=ROOT / "docs")
    parser.add_argument(
        "--preset", default="ideal", help="the scenarios' preset: ideal (default) or realistic"
    )
    parser.add_argument(
        "--scenes",
        nargs="+",
        help="scenes/NAME.yaml to run (default: the paper's four objects; for ideal, the four shapes too)",
    )
    args = parser.parse_args()
    settings = [f"preset={args.preset}"]
    args.scenes = args.scenes or (SCENES + SHAPES if args.preset == "ideal" else SCENES)
    scenarios = [load_scenario(ROOT / "scenes" / f"{name}.yaml", settings=settings) for name in args.scenes]
    out = args.out if args.preset == "ideal" else args.out.with_name(f"{args.out.name}_{args.preset}")
    t0 = time.perf_counter()
    rows, table = run_compare(scenarios, out, trials=args.trials, workers=args.workers)
    wall = time.perf_counter() - t0
    stem = "results" if args.preset == "ideal" else f"results_{args.preset}"
    figures = args.docs / stem
    figures.mkdir(parents=True, exist_ok=True)
    for png in sorted(out.glob("hist_*.png")):
        shutil.copy(png, figures / png.name)
    images = "\n".join(f"![{p.stem}]({stem}/{p.name})" for p in sorted(figures.glob("hist_*.png")))
    if args.preset != "ideal":
        write_preset_page(args, rows, table, images, wall, stem)
        return
    page = f"""# Results: the paper's Table 2 and Fig. 7, reproduced in simulation

Command: `python scripts/docs/reproduce_table2.py --trials {args.trials} --workers {args.workers}`
Machine: {platform.machine()}, {os.cpu_count()} cores, no GPU (Mesa llvmpipe), Python {platform.python_version()}
Date: {datetime.date.today().isoformat()}; wall time {wall / 60:.1f} min for {len(scenarios)} objects x {args.trials} trials
(a trial: scan, reconstruction, PCA, PPF, LINE-2D, each single and multi view and fused by
the five strategies of docs/fusion.md; hand-eye
calibration once per object).

The paper reports the mean absolute deviation from the median of 100 repeated estimates
(position in m by its eq. 1, rotation by eq. 3); the simulator also knows the truth, so the
second table of each object gives the errors against it. Cells are "multiple / single".

{table}

## Fig. 7: deviation from the median, single and multi view

{images}
"""
    (args.docs / "results.md").write_text(page)
    print(table)
    print(f"wall time {wall / 60:.1f} min -> {args.docs / 'results.md'}")


def write_preset_page(args, rows: list[dict], table: str, images: str, wall: float, stem: str) -> None:
    """docs/results_PRESET.md: the paper's Table 2 beside the simulator's, then the full tables."""
    below = multi_below_single(rows)
    order = ", ".join(f"{e.upper()} {'yes' if below[e] else 'no'}" for e in ESTIMATORS)
    page = f"""# Results with the `{args.preset}` preset: the paper's Table 2 beside the simulator's

Command: `python scripts/docs/reproduce_table2.py --preset {args.preset} --trials {args.trials} --workers {args.workers}`
Machine: {platform.machine()}, {os.cpu_count()} cores, no GPU (Mesa llvmpipe), Python {platform.python_version()}
Date: {datetime.date.today().isoformat()}; wall time {wall / 60:.1f} min for {len(args.scenes)} objects x {args.trials} trials.
What the preset models and where each value comes from: [realism.md](realism.md).

Each cell is "simulator / paper (x simulator / paper)": the average deviation from the result
median, as the paper's Table 2 (position by eq. 1, in mm here; rotation by eq. 3 in radians).
The paper's cells are for its four objects together, so the pooled table is the one to compare;
the per-object tables show where the pooled figure comes from. The rotation is given both
symmetry-aware (the tee's and the elbow's equivalent poses count as one) and as the paper's
plain eq. 3.

Multi view below single view in position, pooled (as in the paper for every estimator): {order}.

{paper_comparison(rows)}
## Every statistic, per object

{table}

## Deviation from the median, single and multi view

{images}
"""
    (args.docs / f"{stem}.md").write_text(page)
    print(paper_comparison(rows))
    print(f"wall time {wall / 60:.1f} min -> {args.docs / f'{stem}.md'}")


if __name__ == "__main__":
    main()
