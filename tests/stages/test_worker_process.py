"""The estimation's worker process spawned before the command's own imports
(scanbot.stages.worker_process): stopped at once when the command fails before using it, and
failing every task with its configuration's error when that fails."""

import multiprocessing
import signal

import pytest

from scanbot.errors import ModelError, ScanbotError
from scanbot.estimators.pca import PCAEstimator
from scanbot.sim.world import intrinsics_of
from scanbot.stages import estimate_worker
from scanbot.stages.estimate import EstimationSetup
from scanbot.stages.worker_process import spawn, spawned


def test_a_worker_spawned_for_a_command_that_fails_first_is_terminated_not_awaited(tiny):
    """Bad input found after the spawn (an occupied --out, an unknown estimator) ends the command
    at once: the process is killed in its imports (which take seconds), not waited for."""
    before = set(multiprocessing.active_children())
    with pytest.raises(ScanbotError, match="bad input"):
        with spawned(True) as worker:
            assert worker is not None
            (process,) = set(multiprocessing.active_children()) - before
            raise ScanbotError("bad input")
    assert not process.is_alive()
    assert process.exitcode == -signal.SIGTERM  # terminated, not ended after its warm-up
    with spawned(False) as worker:
        assert worker is None


def test_a_spawned_worker_runs_the_tasks_it_is_given_after_its_warm_up():
    worker = spawn()
    try:
        assert worker.submit(abs, -3).result() == 3
    finally:
        worker.shutdown(wait=True)


def test_a_worker_whose_configuration_fails_fails_every_later_task_with_that_error(tiny):
    setup = EstimationSetup.of(tiny)
    worker = spawn()
    try:
        configured = worker.submit(
            estimate_worker.configure, {"pca": PCAEstimator}, [], setup, "no_such_model", None,
            intrinsics_of(tiny), {},
        )  # fmt: skip
        with pytest.raises(ModelError, match="unknown object model 'no_such_model'"):
            configured.result()
        with pytest.raises(ModelError, match="unknown object model 'no_such_model'"):
            worker.submit(estimate_worker.estimate_cloud, "pca", None).result()
        with pytest.raises(ModelError, match="unknown object model 'no_such_model'"):
            worker.submit(estimate_worker.estimate_view, "pca", 0, None).result()
    finally:
        worker.shutdown(wait=True)
