"""The estimation stage's worker process (``estimation.processes: 1``): the GIL-bound tasks, the
point-cloud estimators (PCA, PPF and their ICP) and the fusion strategies, run here while the
main process renders the scan, runs the image estimators and fuses the reconstruction (why:
scanbot/stages/estimate_pool.py).

The process is spawned (a fork would copy the renderer's threads and GL context), early
(scanbot.stages.worker_process), and ``configure`` is its first task. Its tasks run one at a
time, in the order they were submitted; each is the function the main process would run
on the same inputs, so the results are bit for bit those of a run without the process. Estimator
and strategy classes reach it by reference, so plug-ins registered in the main process are
imported (and registered) here too.
"""

from __future__ import annotations

from scanbot.estimators import Estimate, EstimatorContext, model_cloud
from scanbot.models import get_model
from scanbot.perception.views import ObjectCloud, ViewSource
from scanbot.progress import set_quiet
from scanbot.sim.scan import Frame

_STATE: dict = {}  # this process's estimators and views (set by ``configure``)


def configure(estimator_classes, strategy_classes, setup, model_name, models_dir, intrinsics, view_args):
    """The worker process's first task: build the named estimators (of ``setup``) and the view
    source. ``strategy_classes`` are only unpickled: that imports their modules, whose
    decorators register them. Should it fail, every later task fails with its error."""
    del strategy_classes
    set_quiet(True)  # the main process built the same estimators first and said what it reused
    try:
        model = model_cloud(get_model(model_name, models_dir), setup.estimation.model_spacing_m)
        context = EstimatorContext(intrinsics, setup.standoff_m)
        _STATE["estimators"] = {
            name: cls(setup.estimators[name], model=model, context=context)
            for name, cls in estimator_classes.items()
        }
        _STATE["views"] = ViewSource(**view_args)
    except Exception as exc:
        _STATE["failed"] = exc
        raise


def _state(key: str):
    if "failed" in _STATE:
        raise _STATE["failed"]
    return _STATE[key]


def estimate_view(name: str, index: int, frame: Frame | None):
    """One estimator on view ``index``: (Estimate, the view's time, its believed T_base_cam), as
    Estimation._view_task returns them. ``frame``: the view's frame, None when it was sent
    before (a kept keyframe, which every estimator of this process shares)."""
    views = _state("views")
    if frame is not None:
        views.feed(frame)
    view = views.view(index)
    return _state("estimators")[name].estimate_view(view), view.time_s, view.T_base_cam


def estimate_cloud(name: str, cloud: ObjectCloud) -> Estimate:
    """One estimator on an object cloud (the reconstruction)."""
    return _state("estimators")[name].estimate_cloud(cloud)
