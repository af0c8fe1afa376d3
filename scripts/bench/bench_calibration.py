"""Hand-eye calibration accuracy per method over several seeds (default noise, 15 poses).

    python scripts/bench/bench_calibration.py [--scenario scenes/default.yaml] [--seeds 5]

Target (issue 3): default noise -> <= 1 mm and <= 0.2 deg.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from scanbot.calibration import calibrate
from scanbot.config import load_scenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=Path("scenes/default.yaml"))
    parser.add_argument("--seeds", type=int, default=5)
    args = parser.parse_args()
    base = load_scenario(args.scenario)
    errors: dict[str, list[tuple[float, float]]] = {}
    times = []
    for seed in range(args.seeds):
        t0 = time.perf_counter()
        result = calibrate(base.replace(seed=seed))
        times.append(time.perf_counter() - t0)
        for name, m in result.per_method.items():
            errors.setdefault(name, []).append((m["error_translation_mm"], m["error_rotation_deg"]))
    print(
        f"{args.scenario}: {base.calibration.poses} poses, {args.seeds} seeds, {np.mean(times):.2f} s per calibration"
    )
    print(f"{'method':<12}{'mean mm':>9}{'max mm':>9}{'mean deg':>10}{'max deg':>9}")
    for name, e in errors.items():
        e = np.asarray(e)
        print(
            f"{name:<12}{e[:, 0].mean():>9.3f}{e[:, 0].max():>9.3f}{e[:, 1].mean():>10.4f}{e[:, 1].max():>9.4f}"
        )


if __name__ == "__main__":
    main()
