"""Where the estimation stage's tasks run (``Workers``): the image estimators on
``estimation.workers`` threads (or inline for one), and with ``estimation.processes`` the
GIL-bound tasks (the point-cloud estimators and the fusions) in a worker process
(scanbot.stages.estimate_worker), which the main process helps with once it is free.

Why a process: those tasks are numpy on small arrays and hold the GIL nearly all the time; two of
them on two threads take as long as one after the other (PCA on the tee's reconstruction: 0.21 s
alone, 0.42 s each when two run on two threads, 0.22 s each in two processes). With the worker
process the whole default run took 14.3 s instead of 15.9 s (medians of four runs each, taken in
turn), the same results bit for bit.
"""

from __future__ import annotations

import threading
from concurrent.futures import Future, ProcessPoolExecutor, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool

from scanbot.errors import ScanbotError
from scanbot.stages import estimate_worker, worker_process


class Workers:
    """Where an estimation's tasks run: ``threads`` (``estimation.workers`` threads, or inline
    for one) and, with ``estimation.processes``, ``process``: the worker process of the GIL-bound
    tasks, configured by the Estimation that uses it (which knows the model); ``spawned``, one
    spawned beforehand (scanbot.stages.worker_process.spawn), is used instead of spawning one.
    Leaving the with-block waits for both; leaving it by an exception cancels what has not
    started."""

    def __init__(self, setup, spawned: ProcessPoolExecutor | None = None) -> None:
        workers = setup.estimation.workers
        self.threads = (
            ThreadPoolExecutor(max_workers=workers, thread_name_prefix="estimate")
            if workers > 1
            else _Inline()
        )
        self.processes = setup.estimation.processes
        self.process: ProcessPoolExecutor | None = None
        self._spawned = spawned  # until start_process takes it
        self._queued: list[_GilBoundJob] = []  # in submission order
        self._lock = threading.Lock()

    def start_process(
        self,
        estimator_classes: dict,
        strategy_classes: list,
        setup,
        *,
        model_name: str,
        models_dir,
        intrinsics,
        view_args: dict,
    ) -> None:
        """Start the worker process (with ``estimation.processes``, once) for these estimators
        and strategies: its first task configures it (scanbot.stages.estimate_worker.configure)."""
        if self.processes and self.process is None:
            self.process, self._spawned = self._spawned or worker_process.spawn(), None
            self.process.submit(
                estimate_worker.configure, estimator_classes, strategy_classes, setup, model_name, models_dir,
                intrinsics, view_args,
            )  # fmt: skip

    def submit_gil_bound(self, remote: tuple, local: tuple):
        """A GIL-bound task: ``remote`` (function, *args) in the worker process, or, without one,
        ``local`` on the threads; both give the same result. While queued in the worker process
        it can still be taken over by ``help``."""
        if self.process is None:
            return self.threads.submit(*local)
        try:
            job = _GilBoundJob(self.process.submit(*remote), local)
        except BrokenProcessPool as exc:
            raise worker_died(exc) from exc
        with self._lock:
            self._queued.append(job)
        return job

    def help(self) -> None:
        """Run queued worker-process tasks on this thread, the last submitted first, until the
        worker process has started all that are left (so a view job is never taken from under a
        later one that needs the frame it carries).

        Only once the fusions are submitted: each task taken over is a cancelled future the
        executor still lists, and should the worker process die then, Python 3.11's executor
        fails on it while failing the pending tasks (CPython gh-107219, fixed in 3.12), which can
        leave later ones unresolved. Taking over a given scan's queued views too (run --scan:
        12.05 -> 10.68 s) widened that window, so it is not done."""
        while True:
            with self._lock:
                job = self._queued.pop() if self._queued else None
            if job is None or not job.take_over():
                return

    @staticmethod
    def wait_counting(future: Future, jobs: list, bar):
        """``future``'s result; meanwhile ``bar`` (tqdm) counts the ``jobs`` done. (The main process
        does not take over queued tasks here: see ``help``.)"""
        while True:
            try:
                result = future.result(timeout=0.2)
                break
            except TimeoutError:
                bar.update(sum(job.done() for job in jobs) - bar.n)
        bar.update(bar.total - bar.n)
        return result

    def __enter__(self) -> Workers:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        cancel = exc_type is not None
        self.threads.shutdown(wait=True, cancel_futures=cancel)
        for process in (self.process, self._spawned):  # a spawned one unused: no GIL-bound task
            if process is not None:
                process.shutdown(wait=True, cancel_futures=cancel)


def worker_died(exc: BaseException) -> ScanbotError:
    return ScanbotError(
        f"the estimation's worker process ended unexpectedly ({exc}); to run every estimator in "
        "this process, set estimation.processes: 0"
    )


def estimation_pool(setup, spawned: ProcessPoolExecutor | None = None) -> Workers:
    """The executors of an estimation (``Workers``)."""
    return Workers(setup, spawned)


class _GilBoundJob:
    """A task queued in the worker process, which the main process may take over while it has not
    started there (``take_over`` runs it here). ``done`` and ``result`` as a Future's."""

    def __init__(self, remote: Future, local: tuple) -> None:
        self._remote = remote
        self._local = local
        self._here: Future | None = None

    def take_over(self) -> bool:
        if not self._remote.cancel():
            return False
        self._here = Future()
        try:
            self._here.set_result(self._local[0](*self._local[1:]))
        except Exception as exc:  # noqa: BLE001 - kept for result(), as a Future keeps it
            self._here.set_exception(exc)
        return True

    def done(self) -> bool:
        return (self._here or self._remote).done()

    def result(self):
        return (self._here or self._remote).result()


class _Inline:
    """An executor that runs each task at once, on the calling thread (estimation.workers = 1)."""

    def submit(self, fn, *args, **kwargs) -> Future:
        future: Future = Future()
        future.set_result(fn(*args, **kwargs))
        return future

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        return None
