"""Export a run as BOP, run again on the exported scene (``scanbot run --scan``), and compare the
two results.json: the largest difference of every error and pose, per estimator entry.

    python scripts/check/check_bop_roundtrip.py scenes/default.yaml --work /tmp/roundtrip

The camera poses go through BOP's millimetres and two inversions on the way, so poses and errors
agree to about 1e-12, not bit for bit (docs/bop.md).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from scanbot.cli import main as scanbot  # noqa: E402

ERRORS = ("rot_err_deg", "trans_err_mm", "add_mm", "add_s_mm", "mssd_mm", "mspd_px")


def entries(results: dict) -> dict[str, dict]:
    out = {}
    for name, modes in results["estimators"].items():
        for mode, entry in modes.items():
            for key, e in entry.items() if mode == "fusion" else [(mode, entry)]:
                out[f"{name} {key}"] = e
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", type=Path)
    ap.add_argument("--work", type=Path, required=True, help="an empty folder for the three outputs")
    args = ap.parse_args()
    run, bop, again = args.work / "run", args.work / "bop", args.work / "again"
    for argv in (
        ["run", str(args.scenario), "--out", str(run), "--quiet"],
        ["export-bop", str(run), "--out", str(bop)],
        ["run", str(args.scenario), "--scan", str(bop / "test" / "000000"), "--out", str(again), "--quiet"],
    ):
        if scanbot(argv) != 0:
            return 1
    before = entries(json.loads((run / "results.json").read_text()))
    after = entries(json.loads((again / "results.json").read_text()))
    worst_pose, worst_error, changed = 0.0, 0.0, []
    for key, e in before.items():
        f = after[key]
        if (e["T_base_obj"] is None) != (f["T_base_obj"] is None) or e["success"] != f["success"]:
            changed.append(key)
            continue
        if e["T_base_obj"] is None:
            continue
        worst_pose = max(worst_pose, float(np.abs(np.subtract(e["T_base_obj"], f["T_base_obj"])).max()))
        worst_error = max(worst_error, max(abs(e[k] - f[k]) for k in ERRORS))
    print(f"{len(before)} entries; largest difference: pose {worst_pose:.2e} (R, t in m), "
          f"errors {worst_error:.2e} (deg, mm, px)")  # fmt: skip
    if changed:
        print("estimate or success changed: " + ", ".join(changed))
    return 1 if changed or worst_error > 1e-6 else 0


if __name__ == "__main__":
    sys.exit(main())
