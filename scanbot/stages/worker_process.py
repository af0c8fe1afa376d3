"""The estimation's worker process (scanbot.stages.estimate_worker), spawned early.

Spawning it takes a few milliseconds; its imports (numpy, SciPy, OpenCV, Open3D, scanbot's
estimators: 1.5-2 s of one core) then run while the command imports its own modules and checks
its inputs, when the second core would be idle. The command configures it for its model later
(``Workers.start_process``). This module imports nothing heavy, so a command can spawn before
its own imports: ``scanbot run`` spawns first thing (the default run, taken in turn with and
without: medians 15.04 -> 14.29 s and 17.42 -> 16.13 s in two sets of six rounds, no change in a
noisier third; scripts/bench/bench_interleaved.py).
"""

from __future__ import annotations

from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from multiprocessing import get_context


def spawn() -> ProcessPoolExecutor:
    """A one-process executor whose process is started now and imports the estimation's modules
    (``warm_up``) before its first task."""
    executor = ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn"), initializer=warm_up)
    executor.submit(int)  # the executor starts its process with its first task
    return executor


def warm_up() -> None:
    """The modules the worker's tasks run in (their pickled functions name them; the fusion
    tasks' own module, scanbot.stages.estimate, adds 12 ms to these)."""
    import scanbot.fusion  # noqa: F401  (the strategies)
    import scanbot.stages.estimate_worker  # noqa: F401  (the estimators, the views)
    from scanbot.lazy import import_open3d

    import_open3d()  # the views' segmentation, PPF


def terminate(executor: ProcessPoolExecutor) -> None:
    """Stop a worker process that has not been given work, without waiting for its imports."""
    stop = getattr(executor, "terminate_workers", None)  # Python 3.14
    if stop is not None:
        stop()
    else:
        for process in list((getattr(executor, "_processes", None) or {}).values()):
            process.terminate()
    executor.shutdown(wait=True)


@contextmanager
def spawned(enabled: bool) -> Iterator[ProcessPoolExecutor | None]:
    """A worker process spawned now (None unless ``enabled``) for the block to hand on to
    ``scanbot.commands.run``, which shuts it down; should the block fail before (bad input),
    it is terminated at once."""
    executor = spawn() if enabled else None
    try:
        yield executor
    except BaseException:
        if executor is not None:
            terminate(executor)
        raise
