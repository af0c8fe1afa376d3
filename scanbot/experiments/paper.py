"""The paper's Table 2 beside the simulator's: per object and pooled over the four objects, the
symmetry-aware deviation and the paper's plain eq. 3, and the ratio simulator / paper per cell
(scripts/docs/reproduce_table2.py --preset realistic writes it to docs/results_realistic.md)."""

from __future__ import annotations

import numpy as np

# Table 2 of the paper (001_58fbe5baf8339190.txt): average deviation from the result median over
# 100 runs per object, the four objects together; position by eq. 1 in metres, rotation by eq. 3
# (radians of the rotation between the two, not symmetry-aware).
PAPER_TABLE2 = {
    ("pca", "multi"): (0.0042, 0.42),
    ("pca", "single"): (0.0100, 2.54),
    ("ppf", "multi"): (0.0044, 0.33),
    ("ppf", "single"): (0.0069, 0.31),
    ("line2d", "multi"): (0.0017, 0.17),
    ("line2d", "single"): (0.0024, 0.19),
}
ESTIMATORS = ("pca", "ppf", "line2d")
MODES = ("multi", "single")
# (what, summary key, per-trial key, paper column: 0 position, 1 rotation)
QUANTITIES = (
    ("position, eq. 1 (mm)", "deviation_position_m", "_position_deviations", 0),
    ("rotation, eq. 3, symmetry-aware (rad)", "deviation_rotation", "_rotation_deviations", 1),
    ("rotation, eq. 3 as the paper (rad)", "deviation_rotation_plain", "_rotation_deviations_plain", 1),
)


def pooled(rows: list[dict], estimator: str, mode: str, per_trial_key: str) -> float | None:
    """The mean over every trial of every variant of its deviation from its own object's median
    (the paper's cells are its four objects together)."""
    values = [
        v for r in rows if r["estimator"] == estimator and r["mode"] == mode for v in r.get(per_trial_key, [])
    ]
    return float(np.mean(values)) if values else None


def _cell(sim: float | None, paper: float, position: bool) -> str:
    if sim is None:
        return "no estimate"
    scale = 1000.0 if position else 1.0
    fmt = ".2f" if position else ".3f"
    return f"{sim * scale:{fmt}} / {paper * scale:{fmt}} (x{sim / paper:.2f})"


def _table(get) -> list[str]:
    """Rows: quantity x mode; columns: estimators; cells 'sim / paper (xratio)'."""
    lines = [
        "| quantity | mode | "
        + " | ".join(e.upper() if e != "line2d" else "LINE-2D" for e in ESTIMATORS)
        + " |",
        "|---|---|" + "---|" * len(ESTIMATORS),
    ]
    for what, key, per_trial, column in QUANTITIES:
        for mode in MODES:
            cells = [
                _cell(get(e, mode, key, per_trial), PAPER_TABLE2[(e, mode)][column], column == 0)
                for e in ESTIMATORS
            ]
            lines.append(f"| {what} | {mode} | " + " | ".join(cells) + " |")
    return lines


def paper_comparison(rows: list[dict]) -> str:
    """Markdown: the pooled table, then one per variant; cells 'simulator / paper (x ratio)'."""
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    by = {(r["variant"], r["estimator"], r["mode"]): r for r in rows}
    out = ["### Pooled over " + ", ".join(variants), ""]
    out += _table(lambda e, m, key, per_trial: pooled(rows, e, m, per_trial))
    for v in variants:

        def get(e, m, key, per_trial, v=v):
            row = by.get((v, e, m))
            return None if row is None else row.get(key)

        out += ["", f"### {v}", ""]
        out += _table(get)
    return "\n".join(out) + "\n"


def multi_below_single(rows: list[dict]) -> dict[str, bool]:
    """Per estimator: is the pooled position deviation lower in multi view than single view?"""
    got = {}
    for e in ESTIMATORS:
        m, s = (pooled(rows, e, mode, "_position_deviations") for mode in MODES)
        got[e] = m is not None and s is not None and m < s
    return got
