"""Reproduce the paper's Table 2 and Fig. 7: 4 objects x 3 estimators x single/multi view.

    python scripts/reproduce_table2.py [--trials 100] [--workers 2] [--out out/table2]

Runs `scanbot compare` on the four object scenarios and writes docs/results.md with the tables,
the histograms (copied to docs/results/) and the machine, date and wall time. Resumable: rerun
the same command after an interruption.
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

ROOT = Path(__file__).resolve().parent.parent
SCENES = ["pvc_elbow", "pvc_tee", "pvc_valve", "pvc_junction_box"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "table2")
    parser.add_argument("--docs", type=Path, default=ROOT / "docs")
    args = parser.parse_args()
    scenarios = [load_scenario(ROOT / "scenes" / f"{name}.yaml") for name in SCENES]
    t0 = time.perf_counter()
    rows, table = run_compare(scenarios, args.out, trials=args.trials, workers=args.workers)
    wall = time.perf_counter() - t0
    figures = args.docs / "results"
    figures.mkdir(parents=True, exist_ok=True)
    for png in sorted(args.out.glob("hist_*.png")):
        shutil.copy(png, figures / png.name)
    images = "\n".join(f"![{p.stem}](results/{p.name})" for p in sorted(figures.glob("hist_*.png")))
    page = f"""# Results: the paper's Table 2 and Fig. 7, reproduced in simulation

Command: `python scripts/reproduce_table2.py --trials {args.trials} --workers {args.workers}`
Machine: {platform.machine()}, {os.cpu_count()} cores, no GPU (Mesa llvmpipe), Python {platform.python_version()}
Date: {datetime.date.today().isoformat()}; wall time {wall / 60:.1f} min for {len(SCENES)} objects x {args.trials} trials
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


if __name__ == "__main__":
    main()
