"""Does keeping the encoders' pose along the motions ICP cannot see help the reconstruction?

    python scripts/bench/bench_degenerate_icp.py [--seeds 1 2] [--objects carton,profile]

For each object's scenario (scenes/<object>.yaml) and seed: the scan and the hand-eye
calibration as `scanbot run` makes them, then the reconstruction twice, with the free ICP step
(`reconstruction.icp_degenerate_ratio = 0`) and with the scenario's ratio
(scanbot.perception.icp.constrained_step). Printed per run: how many keyframes' ICP left a
motion at the encoders' pose (their last step's), the mean surface distance to the true mesh,
and PPF's multi-view error on that reconstruction (symmetry-aware; the same estimator and free
space as the pipeline's).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from scanbot.calibration import load_handeye  # noqa: E402
from scanbot.commands import scan as scan_command  # noqa: E402
from scanbot.config import load_scenario  # noqa: E402
from scanbot.estimators import EstimatorContext, get_estimator_class, model_cloud  # noqa: E402
from scanbot.evaluation.metrics import symmetric_rt_errors  # noqa: E402
from scanbot.models import get_model  # noqa: E402
from scanbot.scan_io import load_scan  # noqa: E402
from scanbot.stages.calibrate import ensure_handeye  # noqa: E402
from scanbot.stages.reconstruct import reconstruct_scan  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
OBJECTS = ("pvc_tee", "pvc_elbow", "pvc_valve", "pvc_junction_box", "carton", "can", "profile", "freeform")


def run(name: str, seed: int, work: Path) -> list[str]:
    scenario = load_scenario(ROOT / "scenes" / f"{name}.yaml", seed=seed)
    out = work / f"{name}_{seed}"
    scan_command(scenario, out / "scan", progress=False)
    ensure_handeye(scenario, out / "calibration" / "handeye.json", relative_to=out)
    scan = load_scan(out / "scan")
    handeye = load_handeye(out / "calibration" / "handeye.json")
    info = get_model(scenario.objects[0].model)
    model = model_cloud(info, scenario.estimation.model_spacing_m)
    ppf = get_estimator_class("ppf")(
        scenario.estimators["ppf"],
        model=model,
        context=EstimatorContext(scan.intrinsics, scenario.trajectory.standoff_m, False),
    )
    rows = []
    for ratio in (0.0, scenario.reconstruction.icp_degenerate_ratio):
        spec = dataclasses.replace(scenario.reconstruction, icp_degenerate_ratio=ratio)
        result = reconstruct_scan(
            scan,
            handeye,
            calibration=scenario.calibration,
            segmentation=scenario.segmentation,
            reconstruction=spec,
        )
        rec = result.reconstruction
        estimate = ppf.estimate_cloud(result.cloud)
        if estimate.best is None:
            ppf_text = f"no estimate ({estimate.no_estimate_reason})"
        else:
            rot, trans = symmetric_rt_errors(estimate.best, scan.T_base_obj_gt, info.symmetries())
            ppf_text = f"{np.degrees(rot):7.2f} deg {trans * 1000:6.2f} mm"
        rows.append(
            f"{name:<18}{seed:>5}{ratio:>7g}{sum(s.icp_weak_motions > 0 for s in rec.steps):>7}/{len(rec.steps):<4}"
            f"{result.report['mean_surface_distance_mm']:>10.3f}   {ppf_text}"
        )
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1])
    parser.add_argument("--objects", default=",".join(OBJECTS))
    args = parser.parse_args()
    print(f"{'object':<18}{'seed':>5}{'ratio':>7}{'weak':>12}{'surface mm':>11}   PPF multi")
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.objects.split(","):
            for seed in args.seeds:
                for row in run(name, seed, Path(tmp)):
                    print(row, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
