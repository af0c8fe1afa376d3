"""What the 10 ms target for PCA + ICP would cost: PCA on the reconstruction under lighter
settings, its time and its error, on shapes the defaults were built for.

    python scripts/bench/bench_pca_settings.py [--scenes default pvc_valve pvc_junction_box carton]
                                         [--repeats 5] [--work out/bench_pca]

Each scene is calibrated, scanned and reconstructed once into --work (reused on later runs);
then PCA runs on its reconstruction with each row's ``estimators.pca`` settings: the median time
of --repeats estimates and the MSSD of the best candidate against the truth. Last, PCA with the
default settings and an approximate nearest-neighbour search in ICP (``cKDTree.query(eps=...)``:
a neighbour within 1 + eps of the nearest), on the first scene. Prints a markdown table.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

LIGHT_ICP = [
    "estimators.pca.icp.quick_points=100",
    "estimators.pca.icp.fine_points=500",
    "estimators.pca.icp.quick_iterations=10",
    "estimators.pca.icp.fine_iterations=10",
]
ROWS = {
    "the defaults": [],
    "ICP on 100 / 500 points, 10 iterations, one re-fit": [*LIGHT_ICP, "estimators.pca.visible_iterations=1"],
    "the same, flips of undetermined axes only": [
        *LIGHT_ICP,
        "estimators.pca.visible_iterations=1",
        "estimators.pca.flips=undetermined",
    ],
    "the same, no flips, no re-fit (the paper's PCA)": [
        *LIGHT_ICP,
        "estimators.pca.visible_iterations=0",
        "estimators.pca.flips=none",
    ],
}
EPS = (0.5, 1.0, 3.0)


class _ApproximateTree:
    """ICP's model tree, answering within 1 + eps of the nearest neighbour."""

    def __init__(self, tree, eps: float) -> None:
        self._tree, self._eps = tree, eps

    def query(self, x, **kwargs):
        return self._tree.query(x, eps=self._eps, **kwargs)


def measure(
    scene: str, settings: list[str], reconstructed, repeats: int, eps: float = 0.0
) -> tuple[float, float]:
    """(median seconds, MSSD metres) of PCA on the reconstruction under these settings."""
    import scanbot.estimators.refine as refine
    from scanbot.config import load_scenario
    from scanbot.estimators import EstimatorContext, get_estimator_class, model_cloud
    from scanbot.evaluation.metrics import mssd
    from scanbot.models import get_model

    scenario = load_scenario(Path("scenes") / f"{scene}.yaml", settings=settings)
    info = get_model(scenario.target.model)
    model = model_cloud(info, scenario.estimation.model_spacing_m)
    context = EstimatorContext(reconstructed.scan.intrinsics, scenario.trajectory.standoff_m)
    pca = get_estimator_class("pca")(scenario.estimators["pca"], model=model, context=context)
    exact_tree = refine._tree
    if eps:
        refine._tree = lambda m: _ApproximateTree(exact_tree(m), eps)
    try:
        cloud = reconstructed.result.cloud
        estimate = pca.estimate_cloud(cloud)  # warm: the model's trees are built once
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            estimate = pca.estimate_cloud(cloud)
            times.append(time.perf_counter() - t0)
    finally:
        refine._tree = exact_tree
    if not estimate.candidates:
        return statistics.median(times), float("nan")
    T = estimate.candidates[0][0]
    return statistics.median(times), mssd(
        T, reconstructed.scan.T_base_obj_gt, model.points, info.symmetries()
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", nargs="+", default=["default", "pvc_valve", "pvc_junction_box", "carton"])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--work", type=Path, default=Path("out/bench_pca"))
    args = parser.parse_args()
    from scanbot.commands import reconstruction_in
    from scanbot.config import load_scenario

    done = {
        s: reconstruction_in(
            load_scenario(Path("scenes") / f"{s}.yaml"), args.work / s, rlog=None, progress=False
        )
        for s in args.scenes
    }
    print("| settings | " + " | ".join(args.scenes) + " |")
    print("| --- |" + " --- |" * len(args.scenes))
    for label, settings in ROWS.items():
        cells = []
        for s in args.scenes:
            t, error = measure(s, settings, done[s], args.repeats)
            cells.append(f"{t * 1000:.0f} ms, MSSD {error * 1000:.2f} mm")
        print(f"| {label} | " + " | ".join(cells) + " |")
    first = args.scenes[0]
    for eps in EPS:
        t, error = measure(first, [], done[first], args.repeats, eps=eps)
        print(
            f"| the defaults, tree search eps {eps:g} ({first} only) | {t * 1000:.0f} ms, MSSD {error * 1000:.2f} mm |"
        )
    print(f"\nMSSD against the truth (symmetry-aware); time: the median of {args.repeats} estimates alone.")


if __name__ == "__main__":
    main()
