"""Small builders the tests share: estimators with their model and context, clouds, errors."""

from __future__ import annotations

import dataclasses

import numpy as np

from scanbot.config import ESTIMATOR_SPECS
from scanbot.estimators import EstimatorContext, get_estimator_class, model_cloud
from scanbot.evaluation.metrics import PoseErrors, pose_errors
from scanbot.geometry.camera import Intrinsics
from scanbot.geometry.se3 import make_T, so3_exp, transform_points
from scanbot.models import ModelInfo, get_model
from scanbot.perception.views import ObjectCloud

CONTEXT = EstimatorContext(Intrinsics(320, 240, 285.15, 285.15, 159.5, 119.5), standoff_m=0.45)


def make_estimator(name: str, model_name: str, context: EstimatorContext = CONTEXT, **changes):
    """The registered estimator ``name`` with its default spec (``changes`` replace fields)."""
    spec = dataclasses.replace(ESTIMATOR_SPECS[name](), **changes)
    return get_estimator_class(name)(spec, model=model_cloud(get_model(model_name)), context=context)


def cloud(points: np.ndarray, normals: np.ndarray) -> ObjectCloud:
    return ObjectCloud(np.asarray(points, float), np.asarray(normals, float))


def errors(T_est: np.ndarray, T_gt: np.ndarray, info: ModelInfo) -> PoseErrors:
    """The run's pose errors of an estimate, on the mesh vertices, modulo the model's symmetries."""
    return pose_errors(
        T_est,
        T_gt,
        points_obj=model_cloud(info).vertices,
        symmetries=info.symmetries(),
        diameter_m=info.diameter_m,
    )


def perturb(T: np.ndarray, rng: np.random.Generator, *, mm: float, deg: float) -> np.ndarray:
    """T composed with a random motion of about ``mm`` / ``deg`` per axis (in T's frame)."""
    return T @ make_T(so3_exp(rng.normal(0, np.radians(deg), 3)), rng.normal(0, mm / 1000, 3))


def posed_cloud(name: str, T_base_obj: np.ndarray, *, stride: int = 1, camera_base: np.ndarray | None = None):
    """(ModelInfo, the model's surface samples (every ``stride``-th) placed at T_base_obj, noise
    free); with ``camera_base``, only those facing that camera position."""
    info = get_model(name)
    model = model_cloud(info)
    points = transform_points(T_base_obj, model.points[::stride])
    normals = model.normals[::stride] @ T_base_obj[:3, :3].T
    if camera_base is not None:
        facing = ((camera_base - points) * normals).sum(1) > 0
        points, normals = points[facing], normals[facing]
    return info, cloud(points, normals)
