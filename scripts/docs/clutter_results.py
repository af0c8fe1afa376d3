"""Success by occlusion on the cluttered scenes: every scenes/clutter_*.yaml, 20 trials each.

    python scripts/docs/clutter_results.py [--trials 20] [--workers 2] [--out out/clutter]

Runs `scanbot compare` on the clutter scenes (each trial drops its distractors with its own
seed, so the occlusion varies from trial to trial) and writes the results section of
docs/clutter.md (between its BEGIN and END markers): per scene, the depth segmentation's
target IoU and the target's occlusion, then every estimator's success rate single and multi view,
per scene, against the targets on the trials that hide at most 30 % of the target, and by the
target's occlusion. A trial's occlusion is 1 - visib_fract (BOP's share of the target's
silhouette nothing hides): of the single-view keyframe for the single-view rows, the mean over
the fused keyframes for the multi-view rows. Resumable: rerun the same command after an
interruption.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from scanbot.config import load_scenario
from scanbot.experiments.compare import run_compare
from scanbot.experiments.plan import safe_label

ROOT = Path(__file__).resolve().parents[2]
ESTIMATORS = ("pca", "ppf", "line2d")
MODES = ("single", "multi")
BEGIN, END = "<!-- BEGIN clutter_results.py -->", "<!-- END clutter_results.py -->"
BINS = ((0.0, 0.1), (0.1, 0.2), (0.2, 0.3), (0.3, 1.01))  # occlusion, [lo, hi)


def trial_records(out: Path, label: str) -> list[dict]:
    return [
        json.loads(p.read_text()) for p in sorted((out / "trials" / safe_label(label)).glob("trial_*.json"))
    ]


def occlusion(trial: dict, mode: str) -> float:
    """1 - visib_fract: of the single-view keyframe (single), or the mean over the fused keyframes."""
    frames = trial["segmentation"]["per_frame"]
    if mode == "single":
        frames = [f for f in frames if f["index"] == trial["single_frame"]] or frames
    return 1.0 - float(np.mean([f["visib_fract"] for f in frames]))


def success(trial: dict, estimator: str, mode: str) -> bool:
    return (not trial["failed"]) and bool(trial["estimators"][estimator][mode]["success"])


def rate(flags: list[bool]) -> str:
    return f"{100 * np.mean(flags):.0f} %" if flags else "-"


def scene_table(per_scene: dict[str, list[dict]]) -> str:
    head = "| scene | trials | target IoU median (min) | occlusion median (max) | " + " | ".join(
        f"{e.upper()} {m}" for e in ESTIMATORS for m in MODES
    )
    lines = [head + " |", "|---" * (4 + len(ESTIMATORS) * len(MODES)) + "|"]
    for name, trials in per_scene.items():
        ok = [t for t in trials if not t["failed"]]
        ious = [t["segmentation"]["target_iou_median"] for t in ok]
        worst = [t["segmentation"]["target_iou_min"] for t in ok]
        occ = [occlusion(t, "multi") for t in ok]
        cells = [rate([success(t, e, m) for t in trials]) for e in ESTIMATORS for m in MODES]
        lines.append(
            f"| {name} | {len(trials)} | {np.median(ious):.2f} ({np.min(worst):.2f}) | "
            f"{100 * np.median(occ):.0f} % ({100 * np.max(occ):.0f} %) | " + " | ".join(cells) + " |"
        )
    return "\n".join(lines)


TARGET_OCCLUSION = 0.30  # the targets hold on the trials that hide at most this much
TARGETS = {"ppf": 0.90, "line2d": 0.80}  # multi-view success rates to reach


def target_table(per_scene: dict[str, list[dict]]) -> str:
    """Per scene, the multi-view success rates on the trials whose occlusion is at most
    TARGET_OCCLUSION, against TARGETS, and the depth IoU target (median >= 0.85 over all trials)."""
    head = "| scene | trials | target IoU median (>= 0.85) | " + " | ".join(
        f"{e.upper()} multi (>= {100 * TARGETS[e]:.0f} %)" for e in TARGETS
    )
    lines = [head + " | PCA multi |", "|---" * (4 + len(TARGETS)) + "|"]
    for name, trials in per_scene.items():
        ok = [t for t in trials if not t["failed"]]
        iou = float(np.median([t["segmentation"]["target_iou_median"] for t in ok]))
        low = [t for t in ok if occlusion(t, "multi") <= TARGET_OCCLUSION]
        cells = [f"{iou:.2f} {'met' if iou >= 0.85 else 'missed'}"]
        for e, goal in TARGETS.items():
            flags = [success(t, e, "multi") for t in low]
            cells.append(f"{rate(flags)} {'met' if flags and np.mean(flags) >= goal else 'missed'}")
        cells.append(rate([success(t, "pca", "multi") for t in low]))
        lines.append(f"| {name} | {len(low)} of {len(trials)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def occlusion_table(trials: list[dict]) -> str:
    ok = [t for t in trials if not t["failed"]]
    names = [f"{100 * lo:.0f}-{min(100 * hi, 100):.0f} %" for lo, hi in BINS]
    lines = ["| estimator | mode | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(BINS)]
    for e in ESTIMATORS:
        for m in MODES:
            cells = []
            for lo, hi in BINS:
                flags = [success(t, e, m) for t in ok if lo <= occlusion(t, m) < hi]
                cells.append(f"{rate(flags)} ({len(flags)})")
            lines.append(f"| {e.upper()} | {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "clutter")
    parser.add_argument("--docs", type=Path, default=ROOT / "docs")
    args = parser.parse_args()
    paths = sorted((ROOT / "scenes").glob("clutter_*.yaml"))
    scenarios = [load_scenario(p) for p in paths]
    t0 = time.perf_counter()
    run_compare(scenarios, args.out, trials=args.trials, workers=args.workers)
    wall = time.perf_counter() - t0
    per_scene = {s.name: trial_records(args.out, s.name) for s in scenarios}
    failed = sum(t["failed"] for trials in per_scene.values() for t in trials)
    trial_s = sum(t["wall_s"] for trials in per_scene.values() for t in trials)
    pooled = [t for trials in per_scene.values() for t in trials]
    section = f"""Command: `python scripts/docs/clutter_results.py --trials {args.trials} --workers {args.workers}`
Machine: {platform.machine()}, {os.cpu_count()} cores, no GPU (Mesa llvmpipe), Python {platform.python_version()}
Date: {datetime.date.today().isoformat()}; {len(scenarios)} scenes x {args.trials} trials, {trial_s / 60:.0f} min of
trial time summed over {args.workers} workers ({wall / 60:.1f} min of wall time in this call, which
reuses the trials already in its --out); {failed} trials failed to run.

Every scene segments by depth (`segmentation.method: depth`). Each trial drops the distractors
with its own seed, so the pile, and the share of the target it hides, differ from trial to
trial. Target IoU: the depth segmentation's mask against the target's visible pixels, the median
over a trial's fused keyframes, then the median over the trials (the lowest keyframe of any
trial in brackets). Occlusion: 1 - visib_fract, the mean over a trial's keyframes, median over
the trials (the largest in brackets). Success: MSSD below 0.1 x the object's diameter (BOP's
rule), as in [results.md](results.md).

#### Per scene

{scene_table(per_scene)}

#### The targets, on the trials that hide at most {100 * TARGET_OCCLUSION:.0f} % of the target

{target_table(per_scene)}

#### By the target's occlusion, all scenes pooled

Success rate (trials in the bin). Single view: the occlusion of its keyframe; multi view: the
mean over the fused keyframes.

{occlusion_table(pooled)}
"""
    page = args.docs / "clutter.md"
    text = page.read_text()
    if BEGIN not in text or END not in text:
        raise SystemExit(f"{page} lacks the markers {BEGIN} and {END} around its results section")
    head, rest = text.split(BEGIN, 1)
    page.write_text(head + BEGIN + "\n" + section + rest[rest.index(END) :])
    print(section)


if __name__ == "__main__":
    main()
