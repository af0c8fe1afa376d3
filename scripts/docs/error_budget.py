"""Error budget of the realistic preset: each error source on alone (the rest ideal), beside the
ideal simulator and the whole preset, as the paper's deviation from the result median.

    python scripts/docs/error_budget.py [--trials 6] [--workers 2] [--out out/budget] [--replot]

Runs `scanbot compare` on the four object scenarios for every configuration (fusion strategies
off: the paper's multi view is PCA/PPF on the reconstruction and LINE-2D with RANSAC, which a
trial runs anyway), pools each cell over the objects as the paper's Table 2 does, and writes
docs/realism/budget.md and docs/realism/budget.png. Resumable; ``--replot`` redraws from the
trials stored in --out without running any (check them first with scripts/check/recheck_trials.py when
the code has changed since).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter  # noqa: E402

from scanbot.config import load_scenario, with_setting  # noqa: E402
from scanbot.config.presets import REALISTIC_SOURCES, preset_value  # noqa: E402
from scanbot.experiments.compare import run_compare  # noqa: E402
from scanbot.experiments.paper import ESTIMATORS, MODES, PAPER_TABLE2, pooled  # noqa: E402
from scanbot.experiments.statistics import summarize  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SCENES = ["pvc_elbow", "pvc_tee", "pvc_valve", "pvc_junction_box"]
CONFIGS = ["ideal", *REALISTIC_SOURCES, "realistic (all)"]


def configured(base, config: str):
    """``base`` (an ideal scenario) with the configuration's sources on, renamed for the label."""
    if config == "realistic (all)":
        s = with_setting(base, "preset", "realistic")
    else:
        s = base
        for key in REALISTIC_SOURCES.get(config, ()):
            s = with_setting(s, key, preset_value("realistic", key))
    return s.replace(name=f"{base.name} | {config}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=6)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "budget")
    ap.add_argument("--docs", type=Path, default=ROOT / "docs" / "realism")
    ap.add_argument("--replot", action="store_true", help="redraw from the trials stored in --out")
    args = ap.parse_args()
    t0 = time.perf_counter()
    if args.replot:
        rows = summarize([json.loads(p.read_text()) for p in sorted(args.out.glob("trials/*/trial_*.json"))])
        wall = None
    else:
        bases = [load_scenario(ROOT / "scenes" / f"{n}.yaml") for n in SCENES]
        scenarios = [configured(b, c) for c in CONFIGS for b in bases]
        rows, _ = run_compare(
            scenarios,
            args.out,
            trials=args.trials,
            workers=args.workers,
            estimators=list(ESTIMATORS),
            fusion=[],
        )
        wall = time.perf_counter() - t0
    cells = {}  # (config, estimator, mode) -> (position m, rotation rad), pooled over the objects
    for c in CONFIGS:
        mine = [r for r in rows if r["variant"].endswith(f" | {c}")]
        for e in ESTIMATORS:
            for m in MODES:
                cells[(c, e, m)] = (
                    pooled(mine, e, m, "_position_deviations"),
                    pooled(mine, e, m, "_rotation_deviations"),
                )
    args.docs.mkdir(parents=True, exist_ok=True)
    write_table(args, cells, wall)
    plot(cells, args.docs / "budget.png", args.trials)
    print((args.docs / "budget.md").read_text())


def _fmt(v: float | None, scale: float, digits: int) -> str:
    return "no estimate" if v is None else f"{v * scale:.{digits}f}"


def _rows(
    cells: dict, column: int, scale: float, digits: int, paper_label: str, paper_digits: int
) -> list[str]:
    """One markdown table: a row per configuration, then the paper's row (column 0 position in
    m, 1 rotation in rad)."""
    head = " | ".join(f"{e.upper()} {m}" for e in ESTIMATORS for m in MODES)
    lines = [f"| source | {head} |", "|---|" + "---|" * (len(ESTIMATORS) * len(MODES))]
    for c in CONFIGS:
        values = (_fmt(cells[(c, e, m)][column], scale, digits) for e in ESTIMATORS for m in MODES)
        lines.append(f"| {c} | " + " | ".join(values) + " |")
    paper = (f"{PAPER_TABLE2[(e, m)][column] * scale:.{paper_digits}f}" for e in ESTIMATORS for m in MODES)
    lines.append(f"| {paper_label} | " + " | ".join(paper) + " |")
    return lines


def write_table(args, cells: dict, wall: float | None) -> None:
    lines = [
        "# Error budget of the realistic preset",
        "",
        f"Command: `python scripts/docs/error_budget.py --trials {args.trials} --workers {args.workers}`",
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
        f"{datetime.date.today().isoformat()}; "
        + ("redrawn from the stored trials." if wall is None else f"wall time {wall / 60:.1f} min."),
        "",
        f"Each source alone on the ideal simulator, {args.trials} trials on each of "
        f"{', '.join(SCENES)}, pooled as the paper's Table 2 (mean deviation from each object's "
        "result median). Paper: its Table 2.",
        "",
        "Position deviation, eq. 1 (mm):",
        "",
        *_rows(cells, 0, 1000, 3, "paper", 1),
        "",
        "Rotation deviation, eq. 3, symmetry-aware (rad):",
        "",
        *_rows(cells, 1, 1, 4, "paper (plain eq. 3)", 2),
    ]
    (args.docs / "budget.md").write_text("\n".join(lines) + "\n\n![budget](budget.png)\n")


def plot(cells: dict, path: Path, trials: int) -> None:
    fig, axes = plt.subplots(2, len(ESTIMATORS), figsize=(13, 7.5), sharey=True)
    y = list(range(len(CONFIGS)))
    colours = {"multi": "tab:blue", "single": "tab:orange"}
    for col, e in enumerate(ESTIMATORS):
        for row, (what, scale, unit) in enumerate(
            (("position, eq. 1", 1000, "mm"), ("rotation, eq. 3", 1, "rad"))
        ):
            ax = axes[row, col]
            for k, m in enumerate(MODES):
                vals = [cells[(c, e, m)][row] for c in CONFIGS]
                xs = [v * scale if v is not None and v > 0 else float("nan") for v in vals]
                ax.barh(
                    [i + (0.2 if k else -0.2) for i in y],
                    xs,
                    height=0.38,
                    color=colours[m],
                    label=f"{m} view",
                )
                ax.axvline(
                    PAPER_TABLE2[(e, m)][row] * scale, color=colours[m], ls="--", lw=1.2, label=f"paper, {m}"
                )
            ax.set_xscale("log")
            lo, hi = ax.get_xlim()
            wide = hi / lo > 300  # over 2.5 decades: one tick per decade, else 1-2-5
            ax.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0,) if wide else (1.0, 2.0, 5.0)))
            ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            ax.xaxis.set_minor_formatter(NullFormatter())
            ax.set_xlabel(f"{what} deviation from the median ({unit}, log)")
            ax.set_title(f"{'LINE-2D' if e == 'line2d' else e.upper()}: {what}")
            ax.grid(axis="x", which="both", alpha=0.3)
            ax.set_yticks(y, CONFIGS)
    axes[0, 0].invert_yaxis()  # shared: the ideal on top, the whole preset at the bottom
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=9)
    fig.suptitle(
        f"Error budget: each source of the realistic preset alone ({trials} trials x 4 objects, pooled); "
        "dashed: the paper's Table 2 (rotation: plain eq. 3)",
        fontsize=10,
    )
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
