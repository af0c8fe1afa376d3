"""Accuracy and speed of the 3D estimators, single view vs multi view, over seeds and objects.

    python scripts/bench_estimators.py [--scenes scenes/default.yaml ...] [--seeds 4] [--work out/bench]

Each (scene, seed) is calibrated, scanned and reconstructed once into --work (reused on later
runs); then every estimator runs on the middle keyframe (single) and on the reconstruction
(multi). Printed per estimator and mode: median and worst rotation / translation error
(symmetry-aware), success rate (MSSD < 0.1 diameter) and median time (line2d multi: per frame
matched); PPF training and LINE-2D template building apart. LINE-2D runs on all 140 frames
(single = the middle frame, multi = RANSAC over the scan).
Targets (issue 4): PPF training <= 2 s, PPF+ICP on the reconstruction <= 150 ms, PCA+ICP <= 10 ms,
multi-view PPF <= 0.5 mm and <= 0.3 deg on the default scenario, multi better than single;
(issue 5) LINE-2D match + pose <= 20 ms per frame with >= 2000 templates, multi-view <= 3 mm and
<= 3 deg and at least 2x lower rotation error than single view.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from scanbot.config import load_scenario
from scanbot.estimators import get_estimator, model_cloud
from scanbot.estimators.ppf import PPFParams, train
from scanbot.evaluation.metrics import pose_errors
from scanbot.models import get_model
from scanbot.pipeline import observations, reconstruction_stage, run_line2d


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", nargs="+", type=Path, default=[Path("scenes/default.yaml")])
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--estimators", default="pca,ppf,line2d")
    parser.add_argument("--work", type=Path, default=Path("out/bench"))
    args = parser.parse_args()
    names = args.estimators.split(",")
    rows: dict[tuple[str, str, str], list] = {}
    for scene in args.scenes:
        base = load_scenario(scene)
        info = get_model(base.target.model)
        model = model_cloud(info)
        t0 = time.perf_counter()
        train(model, PPFParams())
        print(f"{base.name}: PPF training {time.perf_counter() - t0:.2f} s ({info.name})")
        for seed in range(args.seeds):
            scenario = base.replace(seed=seed)
            stage = reconstruction_stage(scenario, args.work / f"{base.name}-{seed}", progress=False)
            target = stage.scan.meta["objects"][stage.scan.meta["target_instance_id"] - 1]
            T_gt = np.asarray(target["T_base_obj_gt"])
            obs, _ = observations(stage, scenario)
            if "line2d" in names:
                entries = run_line2d(stage, scenario, info, model, None, False)[:2]
                for mode, entry in zip(("single", "multi"), entries, strict=True):
                    key = (base.name, "line2d", mode)
                    if entry["T_base_obj"] is None:
                        rows.setdefault(key, []).append(None)
                    else:
                        t = entry["match_time_per_frame_s"] if mode == "multi" else entry["time_s"]
                        rows.setdefault(key, []).append(
                            (entry["rot_err_deg"], entry["trans_err_mm"], entry["success"], t)
                        )
                if seed == 0:
                    print(
                        f"{base.name}: LINE-2D {entries[1]['templates']} templates, library built in "
                        f"{entries[0]['template_build_s']:.1f} s (cached after)"
                    )
            for name in (n for n in names if n != "line2d"):
                estimator = get_estimator(name)
                for mode in ("single", "multi"):
                    est = estimator.estimate(obs[mode], model) if obs[mode] is not None else None
                    key = (base.name, name, mode)
                    if est is None or est.best is None:
                        rows.setdefault(key, []).append(None)
                        continue
                    err = pose_errors(est.best, T_gt, info, model.vertices)
                    rows.setdefault(key, []).append(
                        (err.rot_err_deg, err.trans_err_mm, err.success, est.time_s)
                    )
    print(
        f"{'scene':<18}{'estimator':<10}{'mode':<8}{'rot med':>9}{'rot max':>9}{'mm med':>9}{'mm max':>9}{'success':>9}{'ms med':>8}"
    )
    for (scene, name, mode), results in rows.items():
        got = [r for r in results if r is not None]
        if not got:
            print(f"{scene:<18}{name:<10}{mode:<8}  no estimate in {len(results)} trials")
            continue
        a = np.array(got, dtype=float)
        success = sum(r[2] for r in got) / len(results)
        print(
            f"{scene:<18}{name:<10}{mode:<8}{np.median(a[:, 0]):>9.3f}{a[:, 0].max():>9.3f}{np.median(a[:, 1]):>9.3f}"
            f"{a[:, 1].max():>9.3f}{success:>9.2f}{np.median(a[:, 3]) * 1000:>8.1f}"
        )


if __name__ == "__main__":
    main()
