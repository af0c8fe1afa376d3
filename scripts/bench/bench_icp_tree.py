"""ICP's model tree: the options of scipy's cKDTree against the queries a run makes of it.

    python scripts/bench/bench_icp_tree.py [--scenario scenes/default.yaml] [--keyframes 5] [--repeats 3]

Scans the scenario in memory, reconstructs it, and records every nearest-neighbour query that
PCA's and PPF's ICP (scanbot/estimators/refine.py) make on the first --keyframes keyframes and on
the reconstruction. Then answers the same queries with the model's 6D tree built with each set
of options: the time (best of --repeats) and whether every answer (the neighbour, and whether it
lies within the bound) is the one the tree of ``refine.TREE_OPTIONS`` gives. Options that give
other neighbours would change results; the exact search gives the same ones whatever the tree's
shape, up to exact ties.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parents[2]
OPTIONS = [
    {"leafsize": 16},  # scipy's defaults (median splits, compact nodes)
    {"leafsize": 32},
    {"leafsize": 64},
    {"leafsize": 16, "balanced_tree": False, "compact_nodes": False},
    {"leafsize": 32, "balanced_tree": False, "compact_nodes": False},
    {"leafsize": 64, "balanced_tree": False, "compact_nodes": False},
    {"leafsize": 96, "balanced_tree": False, "compact_nodes": False},
]


def recorded_queries(
    scenario_path: Path, keyframes: int
) -> tuple[np.ndarray, list[tuple[np.ndarray, float]]]:
    """The model tree's data and the (query, bound) pairs of the estimators' ICP."""
    import scanbot.estimators.refine as refine
    from scanbot.config import load_scenario
    from scanbot.estimators import EstimatorContext, get_estimator_class, model_cloud
    from scanbot.models import get_model
    from scanbot.perception.views import ViewSource
    from scanbot.stages.estimate import EstimationSetup
    from scanbot.stages.reconstruct import reconstruct_scan
    from scanbot.stages.scan import capture_scan

    sc = load_scenario(scenario_path)
    scan = capture_scan(sc)
    T = scan.meta["T_tool_cam_true"]
    rec = reconstruct_scan(scan, {"T_tool_cam": T, "T_tool_cam_true": T}, calibration=sc.calibration,
                           segmentation=sc.segmentation, reconstruction=sc.reconstruction)  # fmt: skip
    setup = EstimationSetup.of(sc)
    model = model_cloud(get_model(scan.target["model"]), setup.estimation.model_spacing_m)
    context = EstimatorContext(scan.intrinsics, setup.standoff_m)
    views = ViewSource.of_scan(scan, T_tool_cam=rec.T_tool_cam, segmentation=sc.segmentation,
                               reconstruction=sc.reconstruction, loaded=rec.keyframes)  # fmt: skip
    tree = refine._tree(model)
    queries: list[tuple[np.ndarray, float]] = []

    class Recording:
        def query(self, q, distance_upper_bound):
            queries.append((q.copy(), distance_upper_bound))
            return tree.query(q, distance_upper_bound=distance_upper_bound)

    real = refine._tree
    refine._tree = lambda m: Recording()
    try:
        for name in ("pca", "ppf"):
            est = get_estimator_class(name)(setup.estimators[name], model=model, context=context)
            for i in scan.keyframes[:keyframes]:
                est.estimate_view(views.view(i))
            est.estimate_cloud(rec.cloud)
    finally:
        refine._tree = real
    return tree.data, queries


def main() -> None:
    from scipy.spatial import cKDTree

    from scanbot.estimators.refine import TREE_OPTIONS

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=ROOT / "scenes" / "default.yaml")
    parser.add_argument("--keyframes", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    data, queries = recorded_queries(args.scenario, args.keyframes)
    print(
        f"{len(queries)} queries of {sum(len(q) for q, _ in queries)} points on a tree of {len(data)} points (6D)"
    )
    reference = cKDTree(data, **TREE_OPTIONS)
    expected = [reference.query(q, distance_upper_bound=b) for q, b in queries]
    for options in OPTIONS:
        tree = cKDTree(data, **options)
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            answers = [tree.query(q, distance_upper_bound=b) for q, b in queries]
            times.append(time.perf_counter() - t0)
        same = all(
            np.array_equal(a[1], e[1]) and np.array_equal(np.isfinite(a[0]), np.isfinite(e[0]))
            for a, e in zip(answers, expected, strict=True)
        )
        mark = "  <- refine.TREE_OPTIONS" if options == TREE_OPTIONS else ""
        label = ", ".join(f"{k}={v}" for k, v in options.items())
        print(f"  {label:<58}{min(times) * 1000:8.1f} ms  same neighbours: {'yes' if same else 'NO'}{mark}")


if __name__ == "__main__":
    main()
