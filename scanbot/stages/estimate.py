"""The estimation stage: each estimator on every one of its views (its single-view estimate is one
of them), its multi-view estimate (on the reconstruction, or its fusion strategy over the views),
and each fusion strategy over its per-view estimates; every estimate judged against the truth.

Nothing here knows an estimator or a strategy by name: both come from their registries, with
their specs from the scenario's ``estimators`` and ``fusion`` sections.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from scanbot.config import EstimationSpec, ReconstructionSpec, Scenario, SegmentationSpec, SpecTable
from scanbot.estimators import Estimate, EstimatorContext, get_estimator_class, model_cloud
from scanbot.fusion import STRATEGIES, FusionResult, ViewEstimates
from scanbot.models import get_model, load_mesh
from scanbot.perception.views import ViewSource
from scanbot.stages.reconstruct import ReconstructionResult
from scanbot.stages.results import RESULTS_FORMAT, Truth, entry
from scanbot.viz.rerun_log import RerunLog
from scanbot.viz.stage_log import log_estimates, log_view_estimate


@dataclass(frozen=True)
class EstimationSetup:
    """The scenario sections the estimation stage reads."""

    estimation: EstimationSpec
    estimators: SpecTable
    fusion: SpecTable
    segmentation: SegmentationSpec
    reconstruction: ReconstructionSpec
    standoff_m: float
    seed: int

    @classmethod
    def of(cls, scenario: Scenario) -> EstimationSetup:
        return cls(
            scenario.estimation,
            scenario.estimators,
            scenario.fusion,
            scenario.segmentation,
            scenario.reconstruction,
            scenario.trajectory.standoff_m,
            scenario.seed,
        )


def estimate_all(
    scan,
    rec: ReconstructionResult,
    setup: EstimationSetup,
    *,
    names: list[str] | None = None,
    fusion: list[str] | None = None,
    rlog: RerunLog | None = None,
    progress: bool = False,
) -> dict:
    """Every estimator (``names``, default the scenario's) in single and multi view, and every
    fusion strategy (``fusion``, default the scenario's) over its per-view estimates: the
    ``estimators`` part of results.json (nothing is written)."""
    names = list(setup.estimation.estimators if names is None else names)
    fusion = list(setup.estimation.fusion if fusion is None else fusion)
    info = get_model(scan.target["model"])
    model = model_cloud(info, setup.estimation.model_spacing_m)
    truth = Truth.of(scan, model, reference_frame(scan, setup.estimation))
    views = ViewSource(
        scan,
        T_tool_cam=rec.T_tool_cam,
        segmentation=setup.segmentation,
        reconstruction=setup.reconstruction,
        loaded=rec.keyframes,
        keep=set(scan.keyframes),
    )
    context = EstimatorContext(scan.intrinsics, setup.standoff_m, progress)
    results = {}
    for name in names:
        results[name] = estimate_one(name, views, rec, setup, truth, fusion, context, rlog=rlog)
        if rlog:
            log_estimates(rlog, name, results[name], load_mesh(info))
    return results


def estimate_one(
    name: str,
    views: ViewSource,
    rec: ReconstructionResult,
    setup: EstimationSetup,
    truth: Truth,
    fusion: list[str],
    context: EstimatorContext,
    *,
    rlog: RerunLog | None = None,
) -> dict:
    """One estimator's entries: ``single``, ``multi`` and ``fusion`` (one per strategy)."""
    cls = get_estimator_class(name)
    estimator = cls(setup.estimators[name], model=truth.model, context=context)
    scan = views.scan
    indices = list(scan.keyframes) if cls.views == "keyframes" else list(range(len(scan.frames)))
    per_view: dict[int, Estimate] = {}
    view_estimates: list[ViewEstimates] = []
    top = setup.estimation.candidates_per_view
    for i in tqdm(indices, desc=name, unit="view", disable=not context.progress or len(indices) < 30):
        view = views.view(i)
        est = per_view[i] = estimator.estimate_view(view)
        candidates = [(T, float(np.clip(s, 0.0, 1.0))) for T, s in est.candidates[:top]]
        view_estimates.append(ViewEstimates(i, view.time_s, view.T_base_cam, candidates))
        if rlog:
            log_view_estimate(rlog, name, view, est)

    extras = estimator.entry_extras()
    single_index = setup.estimation.single_frame
    if single_index is None:
        single_index = indices[len(indices) // 2]
    if single_index not in per_view:
        per_view[single_index] = estimator.estimate_view(views.view(single_index))
    single_cloud = views.view(single_index).cloud if cls.views == "keyframes" else None
    single = entry(
        per_view[single_index],
        truth,
        frames=[single_index],
        points=0 if single_cloud is None else len(single_cloud.points_base),
        camera_frame=single_index,
    )

    fused: dict[str, dict] = {}
    for strategy in dict.fromkeys([*fusion, *([cls.multi_view] if cls.multi_view in STRATEGIES else [])]):
        fused[strategy] = fuse(strategy, view_estimates, setup, truth)
    if cls.multi_view == "reconstruction":
        cloud = rec.cloud
        multi = entry(
            estimator.estimate_cloud(cloud), truth, frames=cloud.frames, points=len(cloud.points_base)
        )
    else:
        multi = dict(fused[cls.multi_view])
        multi["frames"] = list(multi["details"].get("frames", []))
        multi["time_s"] = sum(e.time_s for e in per_view.values()) + fused[cls.multi_view]["time_s"]
    out = {"single": {**single, **extras}, "multi": {**multi, **extras}}
    if fusion:
        out["fusion"] = {s: fused[s] for s in fusion}
    return out


def fuse(strategy: str, views: list[ViewEstimates], setup: EstimationSetup, truth: Truth) -> dict:
    """One fusion strategy over the per-view estimates, as a results.json entry."""
    t0 = time.perf_counter()
    result: FusionResult = STRATEGIES[strategy](setup.fusion[strategy]).fuse(
        views,
        symmetries=truth.symmetries,
        diameter_m=truth.model.info.diameter_m,
        centre_obj=truth.model.info.centre_m,
        seed=setup.seed,
    )
    est = Estimate(
        [] if result.T_base_obj is None else [(result.T_base_obj, result.confidence)],
        time.perf_counter() - t0,
        result.no_estimate_reason,
        details=result.details,
    )
    out = entry(est, truth, frames=[], points=0)
    out["views"] = len(views)
    out["views_with_estimates"] = sum(1 for v in views if v.candidates)
    return out


def reference_frame(scan, estimation: EstimationSpec) -> int:
    """The single-view keyframe: ``estimation.single_frame``, else the middle keyframe."""
    keyframes = scan.keyframes
    single = estimation.single_frame
    return keyframes[len(keyframes) // 2] if single is None else single


def results_payload(scenario: Scenario, scan, rec: ReconstructionResult, estimators: dict) -> dict:
    """results.json: the run's identity, the reconstruction's figures and every estimate."""
    return {
        "format": RESULTS_FORMAT,
        "scenario": scenario.name,
        "seed": scenario.seed,
        "object": scan.target["model"],
        "image_width": scan.intrinsics.width,
        "single_frame": reference_frame(scan, scenario.estimation),
        "reconstruction": {
            k: rec.report[k]
            for k in ("points", "mean_surface_distance_mm", "p95_surface_distance_mm", "completeness_2mm")
        },
        "handeye": rec.report["handeye"],
        "estimators": estimators,
    }
