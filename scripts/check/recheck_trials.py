"""Run stored trials of a `scanbot compare` again with the current code and compare their results
bit for bit, timings aside (after a change that must not move results).

    python scripts/check/recheck_trials.py out/table2_realistic [--per-variant 1]

Takes the first ``--per-variant`` trials of every variant, with the experiment's own hand-eye
calibration, and exits 1 when any estimate differs. Scenario keys added since the experiment ran
take their defaults.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

sys.path.insert(0, str(Path(__file__).resolve().parent))
from diff_results import differences  # noqa: E402

from scanbot.config import scenario_from_dict  # noqa: E402
from scanbot.experiments.plan import safe_label  # noqa: E402
from scanbot.experiments.runner import run_trial  # noqa: E402
from scanbot.io import read_json  # noqa: E402

IGNORED = ("wall_s",)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("experiment", type=Path)
    ap.add_argument("--per-variant", type=int, default=1)
    args = ap.parse_args()
    config = read_json(args.experiment / "experiment.json")
    if config is None:
        print(f"{args.experiment} holds no experiment.json: pass a `scanbot compare` --out folder")
        return 2
    if config.get("sweep"):
        print("this script re-runs experiments without --sweep only")
        return 2
    changed = 0
    for variant_dir in sorted((args.experiment / "trials").iterdir()):
        handeye = read_json(args.experiment / "calibration" / variant_dir.name / "handeye.json")
        for path in sorted(variant_dir.glob("trial_*.json"))[: args.per_variant]:
            stored = json.loads(path.read_text())
            scenario = next(s for s in config["scenarios"] if safe_label(s["name"]) == variant_dir.name)
            task = {
                "scenario": scenario_from_dict({**scenario, "seed": stored["seed"]}).to_dict(),
                "scenario_name": stored["scenario_name"],
                "label": stored["label"],
                "sweep_value": stored["sweep_value"],
                "trial": stored["trial"],
                "seed": stored["seed"],
                "estimators": config["estimators"],
                "fusion": config["fusion"],
                "handeye": handeye,
            }
            again = run_trial(task)
            diffs = [d for d in differences(stored, again) if not d.startswith(IGNORED)]
            changed += bool(diffs)
            print(
                f"{path.relative_to(args.experiment)}: {'identical' if not diffs else f'{len(diffs)} differences'}"
            )
            for d in diffs[:10]:
                print("   ", d)
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main())
