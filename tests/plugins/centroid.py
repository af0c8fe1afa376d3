"""A plug-in estimator in one file: the object's bounding-box centre at the cloud's centroid,
turned about the vertical by its spec's ``yaw_deg``. Registering it is all it takes: the
scenario gains ``estimators.centroid``, ``run`` and ``compare`` run it, fusion fuses it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scanbot.config.schema import param, within
from scanbot.estimators import Estimate, Estimator, register
from scanbot.geometry.se3 import make_T, rpy_to_R


@dataclass(frozen=True)
class CentroidSpec:
    yaw_deg: float = param(0.0, within(-180, 180))


@register
class CentroidEstimator(Estimator):
    name = "centroid"
    spec_class = CentroidSpec
    min_points = 10

    def _estimate_cloud(self, cloud) -> Estimate:
        R = rpy_to_R(np.radians([0.0, 0.0, self.spec.yaw_deg]))
        return Estimate(
            [(make_T(R, cloud.points_base.mean(axis=0)), 1.0)], details={"points": len(cloud.points_base)}
        )
