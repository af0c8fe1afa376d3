"""The estimation stage's worker process (``estimation.processes: 1``): the GIL-bound tasks, the
point-cloud estimators (PCA, PPF and their ICP) and the fusion strategies, run here while the
main process renders the scan, runs the image estimators and fuses the reconstruction (why:
scanbot/stages/estimate_pool.py).

The process is spawned (a fork would copy the renderer's threads and GL context). Its tasks run
one at a time, in the order they were submitted; each is the function the main process would run
on the same inputs, so the results are bit for bit those of a run without the process. Estimator
and strategy classes reach it by reference, so plug-ins registered in the main process are
imported (and registered) here too.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

from scanbot.estimators import Estimate, EstimatorContext, model_cloud
from scanbot.models import get_model
from scanbot.perception.views import ObjectCloud, ViewSource
from scanbot.sim.scan import Frame

_STATE: dict = {}  # this process's estimators and views (set by ``initialize``)


def start(
    estimator_classes: dict[str, type],
    strategy_classes: list[type],
    setup,
    *,
    model_name: str,
    models_dir,
    intrinsics,
    view_args: dict,
) -> ProcessPoolExecutor:
    """The worker process, building the named estimators (of ``setup``) once as it starts."""
    return ProcessPoolExecutor(
        max_workers=1,
        mp_context=get_context("spawn"),
        initializer=initialize,
        initargs=(estimator_classes, strategy_classes, setup, model_name, models_dir, intrinsics, view_args),
    )


def initialize(estimator_classes, strategy_classes, setup, model_name, models_dir, intrinsics, view_args):
    """Runs once in the worker process. ``strategy_classes`` are only unpickled: that imports their
    modules, whose decorators register them."""
    del strategy_classes
    model = model_cloud(get_model(model_name, models_dir), setup.estimation.model_spacing_m)
    context = EstimatorContext(intrinsics, setup.standoff_m)
    _STATE["estimators"] = {
        name: cls(setup.estimators[name], model=model, context=context)
        for name, cls in estimator_classes.items()
    }
    _STATE["views"] = ViewSource(**view_args)


def estimate_view(name: str, index: int, frame: Frame | None):
    """One estimator on view ``index``: (Estimate, the view's time, its believed T_base_cam), as
    Estimation._view_task returns them. ``frame``: the view's frame, None when it was sent
    before (a kept keyframe, which every estimator of this process shares)."""
    views = _STATE["views"]
    if frame is not None:
        views.feed(frame)
    view = views.view(index)
    return _STATE["estimators"][name].estimate_view(view), view.time_s, view.T_base_cam


def estimate_cloud(name: str, cloud: ObjectCloud) -> Estimate:
    """One estimator on an object cloud (the reconstruction)."""
    return _STATE["estimators"][name].estimate_cloud(cloud)
