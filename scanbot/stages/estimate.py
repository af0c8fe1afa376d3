"""The estimation stage: each estimator on every one of its views (its single-view estimate is one
of them), its multi-view estimate (on the reconstruction, or its fusion strategy over the views),
and each fusion strategy over its per-view estimates; every estimate judged against the truth.

Nothing here knows an estimator or a strategy by name: both come from their registries, with
their specs from the scenario's ``estimators`` and ``fusion`` sections.
"""

from __future__ import annotations

import time
from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from scanbot.config import EstimationSpec, ReconstructionSpec, Scenario, SegmentationSpec, SpecTable
from scanbot.estimators import Estimate, EstimatorContext, get_estimator_class, model_cloud
from scanbot.fusion import STRATEGIES, FusionResult, ViewEstimates
from scanbot.models import get_model, load_mesh
from scanbot.perception.views import ViewSource
from scanbot.sim.scan import Frame
from scanbot.stages import estimate_worker
from scanbot.stages.estimate_pool import Workers, estimation_pool, worker_died
from scanbot.stages.reconstruct import ReconstructionResult
from scanbot.stages.results import Truth, coarse_errors, entry, reference_frame
from scanbot.timing import Timings
from scanbot.viz.framing import Framing
from scanbot.viz.rerun_log import RerunLog
from scanbot.viz.run_log import log_estimation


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


class Estimation:
    """One estimation: the estimators, built once; their per-view estimates, submitted as the
    views become available (while the scan is still capturing, or all at once); each estimator's
    fusion strategies, submitted as soon as its per-view estimates are in (``submit_fusion``);
    then every estimator's single, multi and fusion entries (``finish``).

    The work is a set of independent tasks (each estimator on each of its views; each multi-view
    estimate and each fusion) run by ``pool`` (``Workers``): the image estimators on
    ``estimation.workers`` threads (OpenCV releases the GIL, so both cores work), and with
    ``estimation.processes`` the GIL-bound ones (the point-cloud estimators and the fusions) in
    a worker process. Every task is a pure function of its inputs, and the results are collected
    in a fixed order: the same as a sequential run, bit for bit.
    """

    def __init__(
        self,
        setup: EstimationSetup,
        *,
        model_name: str,
        models_dir=None,
        intrinsics,
        views: ViewSource,
        pool: Workers,
        names: list[str] | None = None,
        fusion: list[str] | None = None,
        progress: bool = False,
        timings: Timings | None = None,
    ) -> None:
        self.setup = setup
        self.names = list(setup.estimation.estimators if names is None else names)
        self.fusion = list(setup.estimation.fusion if fusion is None else fusion)
        self.info = get_model(model_name, models_dir)
        self.model = model_cloud(self.info, setup.estimation.model_spacing_m)
        self.views = views
        self.pool = pool
        self.progress = progress
        self.timings = Timings() if timings is None else timings
        context = EstimatorContext(intrinsics, setup.standoff_m, progress)
        with self.timings.measure("estimator_setup_s"):
            self.estimators = {
                n: get_estimator_class(n)(setup.estimators[n], model=self.model, context=context)
                for n in self.names
            }
        strategies = [*self.fusion, *(e.multi_view for e in self.estimators.values())]
        pool.start_process(
            {n: type(e) for n, e in self.estimators.items() if e.gil_bound},
            [STRATEGIES[s] for s in dict.fromkeys(strategies) if s in STRATEGIES],
            setup,
            model_name=model_name, models_dir=models_dir, intrinsics=intrinsics, view_args=views.settings(),
        )  # fmt: skip
        self.remote = {n for n, e in self.estimators.items() if e.gil_bound and pool.process is not None}
        self._jobs: dict[str, dict[int, Future]] = {n: {} for n in self.names}
        self._sent: set[int] = set()  # kept frames the worker process holds already
        self._truth: Truth | None = None
        self._fusion: Future | None = None  # -> {name: (its per-view results, its fusion jobs)}

    def submit_view(
        self,
        index: int,
        *,
        is_keyframe: bool,
        kinds: tuple[str, ...] = ("frames", "keyframes"),
        frame: Frame | None = None,
    ) -> None:
        """Estimate on view ``index`` (its ``frame``, else the view source's) with every
        estimator of the given kinds that looks at it."""
        for name, estimator in self.estimators.items():
            if estimator.views in kinds and (estimator.views == "frames" or is_keyframe):
                if index in self._jobs[name]:
                    continue
                if name not in self.remote:
                    job = self.pool.threads.submit(self._view_task, estimator, index)
                else:  # the frame crosses to the worker process once if it keeps it
                    send = None
                    if index not in self._sent or not self.views.keeps(index):
                        send = frame if frame is not None else self.views.frame(index)
                        self._sent.add(index)
                    job = self.pool.submit_gil_bound(
                        (estimate_worker.estimate_view, name, index, send),
                        (self._view_task, estimator, index),
                    )
                self._jobs[name][index] = job

    def submit_scan(self, scan, *, kinds: tuple[str, ...] = ("frames", "keyframes")) -> None:
        """Every view of a whole scan; image estimators first (short tasks that release the GIL)."""
        keyframes = set(scan.keyframes)
        for kind in ("frames", "keyframes"):
            if kind in kinds:
                for i in range(len(scan.frames)):
                    self.submit_view(i, is_keyframe=i in keyframes, kinds=(kind,))

    def _view_task(self, estimator, index: int) -> tuple[Estimate, float, np.ndarray]:
        view = self.views.view(index)
        return estimator.estimate_view(view), view.time_s, view.T_base_cam

    def submit_fusion(self, scan) -> None:
        """Each estimator's fusion strategies, submitted from a thread of their own as soon as
        its per-view estimates are in, so that they run while the reconstruction does; call
        after every view is submitted."""
        if self._fusion is None:
            self._truth = Truth.of(scan, self.model, reference_frame(scan, self.setup.estimation))
            submitter = ThreadPoolExecutor(max_workers=1, thread_name_prefix="fusion-submit")
            self._fusion = submitter.submit(self._submit_fusions)
            submitter.shutdown(wait=False)  # its one task runs on; nothing else is submitted

    def _submit_fusions(self) -> dict:
        out = {}
        submit = self.pool.submit_gil_bound
        for name in self.names:
            jobs = self._jobs[name]
            seen = {i: jobs[i].result() for i in sorted(jobs)}
            out[name] = (
                seen,
                _submit_fusion(self.estimators[name], seen, self.setup, self._truth, self.fusion, submit),
            )
        return out

    def finish(self, scan, rec: ReconstructionResult, *, rlog: RerunLog | None = None) -> dict:
        """Wait for the per-view estimates, then every estimator's entries (results.json's
        ``estimators``)."""
        self.submit_fusion(scan)
        truth = self._truth
        try:
            with self.timings.measure("views_s"):
                jobs = [j for by_index in self._jobs.values() for j in by_index.values()]
                with tqdm(total=len(jobs), desc="estimate", unit="view", disable=not self.progress) as bar:
                    prepared = self.pool.wait_counting(self._fusion, jobs, bar)
                seen = {n: prepared[n][0] for n in self.names}
                for name in self.names:
                    self.timings[f"{name}_view_s_sum"] = sum(e.time_s for e, _, _ in seen[name].values())
            with self.timings.measure("multi_and_fusion_s"):
                pending = {
                    n: _submit_entries(
                        self.estimators[n],
                        seen[n],
                        prepared[n][1],
                        self.views,
                        rec,
                        truth,
                        self.setup,
                        self.fusion,
                        self.pool,
                    )  # fmt: skip
                    for n in self.names
                }
                self.pool.help()  # the main process is free now: it takes over queued tasks
                collected = {n: collect() for n, collect in pending.items()}
        except BrokenProcessPool as exc:
            raise worker_died(exc) from exc
        results = {n: entries for n, (entries, _) in collected.items()}
        if rlog:
            with self.timings.measure("recording_s"):
                log_estimation(
                    rlog,
                    seen=seen,
                    results=results,
                    fused={n: shown for n, (_, shown) in collected.items()},
                    views=self.views,
                    truth=truth,
                    mesh=load_mesh(self.info),
                    estimator_views={n: e.views for n, e in self.estimators.items()},
                    framing=Framing.of(scan, self.info, rec.reconstruction),
                )
        return results


def estimate_all(
    scan,
    rec: ReconstructionResult,
    setup: EstimationSetup,
    *,
    names: list[str] | None = None,
    fusion: list[str] | None = None,
    rlog: RerunLog | None = None,
    progress: bool = False,
    timings: Timings | None = None,
) -> dict:
    """Every estimator (``names``, default the scenario's) in single and multi view, and every
    fusion strategy (``fusion``, default the scenario's) over its per-view estimates, on a whole
    scan and its reconstruction: the ``estimators`` part of results.json (nothing is written)."""
    views = ViewSource.of_scan(
        scan,
        T_tool_cam=rec.T_tool_cam,
        segmentation=setup.segmentation,
        reconstruction=setup.reconstruction,
        loaded=rec.keyframes,
    )
    with estimation_pool(setup) as pool:
        estimation = Estimation(
            setup,
            model_name=scan.target["model"],
            models_dir=scan.models_dir,
            intrinsics=scan.intrinsics,
            views=views,
            pool=pool,
            names=names,
            fusion=fusion,
            progress=progress,
            timings=timings,
        )
        estimation.submit_scan(scan)
        return estimation.finish(scan, rec, rlog=rlog)


def _submit_fusion(estimator, seen, setup: EstimationSetup, truth: Truth, fusion: list[str], submit) -> dict:
    """One estimator's fusion jobs by ``submit``: each strategy of ``fusion`` and its multi-view
    strategy, over its per-view estimates ``seen`` (frame order), each as (entry, FusionResult).
    Returns {"views": the ViewEstimates handed over, "jobs": {strategy: job}}."""
    top = setup.estimation.candidates_per_view
    view_estimates = [
        ViewEstimates(
            i, time_s, T_base_cam, [(T, float(np.clip(s, 0.0, 1.0))) for T, s in est.candidates[:top]]
        )
        for i, (est, time_s, T_base_cam) in seen.items()
    ]
    # the same views with every candidate as it was before ICP: each strategy runs on them too,
    # for the entry's coarse errors (no ICP anywhere: the fusion's own pose is its coarse one)
    coarse_views = None
    if any(est.coarse for est, _, _ in seen.values()):
        coarse_views = [_before_icp(v, seen[v.index][0], top) for v in view_estimates]
    strategies = list(
        dict.fromkeys([*fusion, *([estimator.multi_view] if estimator.multi_view in STRATEGIES else [])])
    )
    jobs = {}
    for s in strategies:
        task = (fuse_traced, s, view_estimates, setup, truth, coarse_views)
        jobs[s] = submit(task, task)
    return {"views": view_estimates, "jobs": jobs}


def _submit_entries(
    estimator,
    seen: dict[int, tuple[Estimate, float, np.ndarray]],
    fused_jobs: dict,
    views: ViewSource,
    rec: ReconstructionResult,
    truth: Truth,
    setup: EstimationSetup,
    fusion: list[str],
    pool: Workers,
):
    """Submit one estimator's single and multi entries; returns the function that collects
    them with its fusion entries (``fused_jobs``, from _submit_fusion), {"single", "multi",
    "fusion": {strategy: entry}} (the strategies of ``fusion``), with what the recording shows
    of them (the per-view estimates handed to fusion, each strategy's result). ``seen``: its
    per-view estimates with each view's time and believed camera pose, in frame order."""
    per_view = {i: est for i, (est, _, _) in seen.items()}
    indices = list(per_view)
    single_index = setup.estimation.single_frame
    if single_index is None:
        single_index = indices[len(indices) // 2]

    def single_entry() -> dict:
        est = per_view.get(single_index) or estimator.estimate_view(views.view(single_index))
        cloud = views.view(single_index).cloud if estimator.views == "keyframes" else None
        points = 0 if cloud is None else len(cloud.points_base)
        return entry(est, truth, frames=[single_index], points=points, camera_frame=single_index)

    cloud = rec.cloud
    single_job = pool.threads.submit(single_entry)
    multi_job = None
    if estimator.multi_view == "reconstruction":
        local = (estimator.estimate_cloud, cloud)
        multi_job = (
            pool.submit_gil_bound((estimate_worker.estimate_cloud, estimator.name, cloud), local)
            if estimator.gil_bound  # in the worker process, if there is one
            else pool.threads.submit(*local)
        )

    def collect() -> tuple[dict, dict]:
        traced = {s: job.result() for s, job in fused_jobs["jobs"].items()}
        fused = {s: e for s, (e, _) in traced.items()}
        if multi_job is not None:
            multi = entry(multi_job.result(), truth, frames=cloud.frames, points=len(cloud.points_base))
        else:  # the strategy's entry, with what it took: every view's estimate and the fusion
            multi = dict(fused[estimator.multi_view])
            multi["frames"] = list(multi["details"].get("frames", []))
            multi["time_s"] = sum(e.time_s for e in per_view.values()) + multi["time_s"]
        extras = estimator.entry_extras()
        out = {"single": {**single_job.result(), **extras}, "multi": {**multi, **extras}}
        if fusion:
            out["fusion"] = {s: fused[s] for s in fusion}
        return out, {"views": fused_jobs["views"], "fusion": {s: r for s, (_, r) in traced.items()}}

    return collect


def _before_icp(view: ViewEstimates, estimate: Estimate, top: int) -> ViewEstimates:
    """A view's estimates as they were before ICP, with the same scores."""
    poses = [T for T, _ in estimate.coarse_candidates[:top]]
    candidates = [(T, s) for T, (_, s) in zip(poses, view.candidates, strict=True)]
    return ViewEstimates(view.index, view.time_s, view.T_base_cam, candidates)


def fuse(strategy: str, views: list[ViewEstimates], setup: EstimationSetup, truth: Truth) -> dict:
    """One fusion strategy over the per-view estimates, as a results.json entry."""
    return fuse_traced(strategy, views, setup, truth)[0]


def fuse_traced(
    strategy: str,
    views: list[ViewEstimates],
    setup: EstimationSetup,
    truth: Truth,
    coarse_views: list[ViewEstimates] | None = None,
) -> tuple[dict, FusionResult]:
    """``fuse``, and the strategy's own result (inliers, trace) for the recording. With
    ``coarse_views`` (the views' candidates before ICP), the entry's coarse errors are those of
    the strategy over them."""

    def run(over: list[ViewEstimates]) -> FusionResult:
        return STRATEGIES[strategy](setup.fusion[strategy]).fuse(
            over,
            symmetries=truth.symmetries,
            diameter_m=truth.model.info.diameter_m,
            centre_obj=truth.model.info.centre_m,
            seed=setup.seed,
        )

    t0 = time.perf_counter()
    result = run(views)
    est = Estimate(
        [] if result.T_base_obj is None else [(result.T_base_obj, result.confidence)],
        time.perf_counter() - t0,
        result.no_estimate_reason,
        details=result.details,
    )
    out = entry(est, truth, frames=[], points=0)
    if coarse_views is not None:
        out["coarse"] = coarse_errors(run(coarse_views).T_base_obj, truth)
    out["views"] = len(views)
    out["views_with_estimates"] = sum(1 for v in views if v.candidates)
    return out, result
