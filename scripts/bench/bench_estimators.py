"""Accuracy and speed of the 3D estimators, single view vs multi view, over seeds and objects.

    python scripts/bench/bench_estimators.py [--scenes scenes/default.yaml ...] [--seeds 4] [--work out/bench]

Each (scene, seed) is calibrated, scanned and reconstructed once into --work (reused on later
runs); then every estimator runs on the middle keyframe (single) and on the reconstruction
(multi). Printed per estimator and mode: median and worst rotation / translation error
(symmetry-aware), success rate (MSSD < 0.1 diameter) and median time (line2d multi: per frame
matched and fused); PPF training and LINE-2D template building apart. LINE-2D runs on all 140
frames (single = the middle frame, multi = its RANSAC fusion over the scan).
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

from scanbot.commands import reconstruction_in
from scanbot.config import PPFSpec, load_scenario
from scanbot.estimators import model_cloud
from scanbot.estimators.ppf import train
from scanbot.models import get_model
from scanbot.stages.estimate import EstimationSetup, estimate_all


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
        t0 = time.perf_counter()
        train(model_cloud(info), PPFSpec())
        print(f"{base.name}: PPF training {time.perf_counter() - t0:.2f} s ({info.name})")
        for seed in range(args.seeds):
            scenario = base.replace(seed=seed)
            done = reconstruction_in(scenario, args.work / f"{base.name}-{seed}", rlog=None, progress=False)
            results = estimate_all(
                done.scan, done.result, EstimationSetup.of(scenario), names=names, fusion=[]
            )
            n_frames = len(done.scan.frames)
            for name, entries in results.items():
                for mode in ("single", "multi"):
                    entry = entries[mode]
                    key = (base.name, name, mode)
                    if entry["T_base_obj"] is None:
                        rows.setdefault(key, []).append(None)
                        continue
                    t = (
                        entry["time_s"] / n_frames
                        if (name == "line2d" and mode == "multi")
                        else entry["time_s"]
                    )
                    rows.setdefault(key, []).append(
                        (entry["rot_err_deg"], entry["trans_err_mm"], entry["success"], t)
                    )
            if seed == 0 and "line2d" in results:
                single = results["line2d"]["single"]
                print(
                    f"{base.name}: LINE-2D {single['templates']} templates, library built in "
                    f"{single['template_build_s']:.1f} s (cached after)"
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
