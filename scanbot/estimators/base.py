"""The estimator interface and registry.

An estimator takes an ``Observation`` (a segmented object cloud with normals in the base frame:
one frame, or the multi-view reconstruction) and a ``ModelCloud``, and returns an ``Estimate``:
candidate poses T_base_obj with scores, best first, or no estimate with the reason, plus its run
time. Estimators are registered by name so that the CLI and the experiments can pick them.
"""

from __future__ import annotations

import abc
import time
from dataclasses import dataclass, field

import numpy as np
import trimesh

from scanbot.errors import ScanbotError, parse_name_list
from scanbot.models import ModelInfo, load_mesh


@dataclass
class Observation:
    points_base: np.ndarray  # (N, 3) metres
    normals_base: np.ndarray  # (N, 3) unit, outward
    mode: str  # "single" or "multi"
    frames: list[int] = field(default_factory=list)


@dataclass
class ModelCloud:
    """The model as estimators see it: surface samples with outward normals (model frame)."""

    info: ModelInfo
    points: np.ndarray  # (M, 3)
    normals: np.ndarray  # (M, 3)
    vertices: np.ndarray  # mesh vertices, for the metrics


_MODEL_CLOUDS: dict[tuple[str, float], ModelCloud] = {}


def _model_cloud(info: ModelInfo, spacing_m: float) -> ModelCloud:
    key = (str(info.mesh_path), spacing_m)
    if key in _MODEL_CLOUDS:
        return _MODEL_CLOUDS[key]
    mesh = load_mesh(info)
    area = float(mesh.area)
    count = int(min(max(area / spacing_m**2, 500), 50000))
    points, face = trimesh.sample.sample_surface_even(mesh, count, seed=0)
    cloud = ModelCloud(
        info, np.asarray(points), np.asarray(mesh.face_normals[face]), np.asarray(mesh.vertices)
    )
    _MODEL_CLOUDS[key] = cloud
    return cloud


def model_cloud(info: ModelInfo, spacing_m: float = 0.0015) -> ModelCloud:
    """Even surface samples about ``spacing_m`` apart (cached per model)."""
    return _model_cloud(info, spacing_m)


@dataclass
class Estimate:
    """Candidates (T_base_obj, score), best first; empty with ``no_estimate_reason`` otherwise."""

    candidates: list[tuple[np.ndarray, float]]
    time_s: float
    no_estimate_reason: str | None = None
    details: dict = field(default_factory=dict)

    @property
    def best(self) -> np.ndarray | None:
        return self.candidates[0][0] if self.candidates else None


class Estimator(abc.ABC):
    name: str = ""
    min_points: int = 50

    def estimate(self, observation: Observation, model: ModelCloud) -> Estimate:
        """Timed entry point: checks the input, then runs ``_estimate``."""
        t0 = time.perf_counter()
        n = len(observation.points_base)
        if n < self.min_points:
            return Estimate(
                [],
                time.perf_counter() - t0,
                f"{n} object points, {self.name} needs at least {self.min_points}",
            )
        if not np.all(np.isfinite(observation.points_base)):
            return Estimate([], time.perf_counter() - t0, "the observation holds non-finite points")
        result = self._estimate(observation, model)
        result.time_s = time.perf_counter() - t0
        return result

    @abc.abstractmethod
    def _estimate(self, observation: Observation, model: ModelCloud) -> Estimate: ...


ESTIMATORS: dict[str, type[Estimator]] = {}


def register(cls: type[Estimator]) -> type[Estimator]:
    ESTIMATORS[cls.name] = cls
    return cls


def get_estimator(name: str, **kwargs) -> Estimator:
    if name not in ESTIMATORS:
        raise ScanbotError(
            f"unknown estimator '{name}': known estimators are {', '.join(sorted(ESTIMATORS))}"
        )
    return ESTIMATORS[name](**kwargs)


def parse_estimator_list(text: str) -> list[str]:
    return parse_name_list(text, ESTIMATORS, "estimator(s)")
