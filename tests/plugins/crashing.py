"""A plug-in estimator that ends the process it estimates in, if that is the estimation's worker
process: how a run reports a worker process that died (a segfault, the OOM killer)."""

from __future__ import annotations

import multiprocessing
import os
from dataclasses import dataclass

from scanbot.estimators import Estimate, Estimator, register


@dataclass(frozen=True)
class CrashingSpec:
    pass


@register
class CrashingEstimator(Estimator):
    name = "crashing"
    spec_class = CrashingSpec
    min_points = 10

    def _estimate_cloud(self, cloud) -> Estimate:
        if multiprocessing.parent_process() is not None:
            os._exit(3)
        return Estimate([], no_estimate_reason="estimated in the main process")
