"""Pose estimators behind one per-view contract, registered by name (see base.py)."""

from scanbot.estimators import line2d as _line2d  # noqa: F401  (registration)
from scanbot.estimators import pca as _pca  # noqa: F401
from scanbot.estimators import ppf as _ppf  # noqa: F401
from scanbot.estimators.base import (
    ESTIMATORS,
    Estimate,
    Estimator,
    EstimatorContext,
    ModelCloud,
    get_estimator_class,
    model_cloud,
    parse_estimator_list,
    register,
)

__all__ = [
    "ESTIMATORS",
    "Estimate",
    "Estimator",
    "EstimatorContext",
    "ModelCloud",
    "get_estimator_class",
    "model_cloud",
    "parse_estimator_list",
    "register",
]
