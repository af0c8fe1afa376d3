"""Pose estimators behind one interface, registered by name (see base.py)."""

# registration happens on import of each estimator module
from scanbot.estimators import line2d as _line2d  # noqa: E402, F401
from scanbot.estimators import pca as _pca  # noqa: E402, F401
from scanbot.estimators import ppf as _ppf  # noqa: E402, F401
from scanbot.estimators.base import (
    ESTIMATORS,
    Estimate,
    Estimator,
    ModelCloud,
    Observation,
    get_estimator,
    model_cloud,
    parse_estimator_list,
)

__all__ = [
    "ESTIMATORS",
    "Estimate",
    "Estimator",
    "ModelCloud",
    "Observation",
    "get_estimator",
    "model_cloud",
    "parse_estimator_list",
]
