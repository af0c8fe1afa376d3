"""The accuracy check of a change made for speed or accuracy: two results pages of
scripts/docs/reproduce_table2.py (before and after) side by side, or two experiments'
summary.csv (`scanbot compare`; e.g. of the estimator a change touches, on the same scenes).

    python scripts/check/compare_suites.py BEFORE.md AFTER.md [--tolerance 0.05]
    python scripts/check/compare_suites.py BEFORE/summary.csv AFTER/summary.csv

Per object, estimator and mode (single, multi, each fusion): success rate and median rotation and
translation errors (against the truth), before and after. A row is flagged when its success rate
fell, or a median rose by more than ``--tolerance`` (5 %, the project's rule). Prints the
markdown table (for the commit message and docs/performance.md) and exits 1 when a row is flagged.
"""

from __future__ import annotations

import argparse
import csv
import io
import re
import sys
from pathlib import Path

Row = dict[str, float]  # success, rot_deg, trans_mm


def parse(page: str) -> dict[tuple[str, str], Row]:
    """(object, 'ESTIMATOR mode') -> its success rate and medians, from a results page."""
    out: dict[tuple[str, str], Row] = {}
    obj = None
    table: str | None = None  # "truth" or "fusion" while inside one
    for line in page.splitlines():
        head = re.match(r"### (\S+) \(\d+ trials\)", line)
        if head:
            obj, table = head.group(1), None
            continue
        if obj is None:
            continue
        if line.startswith("Ground truth, multiple / single"):
            table = "truth"
        elif line.startswith("Fusion strategies over"):
            table = "fusion"
        elif not line.startswith("|"):
            if line.strip():
                table = None
            continue
        cells = [c.strip() for c in line.strip("|").split("|")]
        if table == "truth" and cells[0] in TRUTH_ROWS:
            names = ("PCA", "PPF", "LINE2D")
            for name, cell in zip(names, cells[1:4], strict=True):
                multi, single = (float(v) for v in cell.split(" / "))
                out.setdefault((obj, f"{name} multi"), {})[TRUTH_ROWS[cells[0]]] = multi
                out.setdefault((obj, f"{name} single"), {})[TRUTH_ROWS[cells[0]]] = single
        elif table == "fusion" and re.fullmatch(r"(PCA|PPF|LINE2D) \+ \w+", cells[0]):
            out[(obj, cells[0])] = {"rot_deg": float(cells[1]), "trans_mm": float(cells[2]),
                                    "success": float(cells[3])}  # fmt: skip
    return out


def parse_summary(text: str) -> dict[tuple[str, str], Row]:
    """The same rows from an experiment's summary.csv (keyed by its variant: the scenario's name,
    with the sweep value where it sweeps)."""
    out: dict[tuple[str, str], Row] = {}
    for row in csv.DictReader(io.StringIO(text)):
        name, mode = row["estimator"].upper(), row["mode"]
        label = f"{name} + {mode.split(':', 1)[1]}" if mode.startswith("fusion:") else f"{name} {mode}"
        values = (row["success_rate"], row["rot_err_deg_median"], row["trans_err_mm_median"])
        if all(values):
            out[(row["variant"], label)] = dict(
                zip(("success", "rot_deg", "trans_mm"), map(float, values), strict=True)
            )
    return out


def read(path: Path) -> dict[tuple[str, str], Row]:
    return parse_summary(path.read_text()) if path.suffix == ".csv" else parse(path.read_text())


TRUTH_ROWS = {
    "rotation error median (deg)": "rot_deg",
    "translation error median (mm)": "trans_mm",
    "success rate (MSSD < 0.1 d)": "success",
}


def flags(before: Row, after: Row, tolerance: float) -> list[str]:
    found = []
    if after["success"] < before["success"]:
        found.append("success lower")
    for key, label in (("rot_deg", "rotation"), ("trans_mm", "translation")):
        if after[key] > before[key] * (1 + tolerance) + 1e-9:
            found.append(f"{label} median +{(after[key] / max(before[key], 1e-12) - 1) * 100:.0f} %")
    return found


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument("--tolerance", type=float, default=0.05, help="allowed relative rise of a median")
    parser.add_argument("--all", action="store_true", help="print every row, not only those that changed")
    args = parser.parse_args()
    before, after = read(args.before), read(args.after)
    missing = sorted(set(before) ^ set(after))
    if missing:
        print(f"rows in only one page: {missing[:6]}{' ...' if len(missing) > 6 else ''}", file=sys.stderr)
    print("| object | estimate | success before → after | rot median deg | trans median mm | check |")
    print("|---|---|---|---|---|---|")
    flagged = changed = 0
    for key in sorted(set(before) & set(after)):
        b, a = before[key], after[key]
        found = flags(b, a, args.tolerance)
        flagged += bool(found)
        same = b == a
        changed += not same
        if same and not args.all:
            continue
        print(
            f"| {key[0]} | {key[1]} | {b['success']:.2f} → {a['success']:.2f} "
            f"| {b['rot_deg']:.2f} → {a['rot_deg']:.2f} | {b['trans_mm']:.2f} → {a['trans_mm']:.2f} "
            f"| {'; '.join(found) or 'ok'} |"
        )
    total = len(set(before) & set(after))
    print(f"\n{changed} of {total} rows changed; {flagged} flagged (success lower or a median "
          f"more than {args.tolerance:.0%} higher).")  # fmt: skip
    return 1 if flagged else 0


if __name__ == "__main__":
    raise SystemExit(main())
