"""The per-view estimator contract and its registry.

Every estimator is built from its spec (the scenario's ``estimators.<name>``), the model it looks
for and a context (camera, stand-off), and estimates from a view (``estimate_view``: one frame,
see scanbot.perception.views) and from an object cloud (``estimate_cloud``: the multi-view
reconstruction, or one view's cloud). Both return an ``Estimate``: candidate poses T_base_obj with
scores in [0, 1], best first, or no estimate with the reason, plus the run time.

Multi view means one of two things, declared by ``multi_view``: the estimator on the
reconstruction ("reconstruction"), or a fusion strategy over its per-view estimates (the name of
the strategy, e.g. LINE-2D's "ransac"). ``views`` says which frames it estimates on.

Adding an estimator: one file with a subclass decorated by ``register`` (tests/plugins/ has one).
"""

from __future__ import annotations

import abc
import time
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
import trimesh

from scanbot.config.estimators import register_spec
from scanbot.errors import ScanbotError, parse_name_list
from scanbot.geometry.camera import Intrinsics
from scanbot.geometry.outer_surface import outer_samples
from scanbot.model_checks import mesh_defects
from scanbot.models import ModelInfo, load_mesh
from scanbot.perception.views import ObjectCloud, View


@dataclass
class ModelCloud:
    """The model as estimators see it: surface samples with outward normals (model frame)."""

    info: ModelInfo
    points: np.ndarray  # (M, 3)
    normals: np.ndarray  # (M, 3)
    vertices: np.ndarray  # mesh vertices, for the metrics
    area_m2: float  # the mesh's surface area (the samples' spacing follows from it)


_MODEL_CLOUDS: dict[tuple[str, float], ModelCloud] = {}


def model_cloud(info: ModelInfo, spacing_m: float = 0.0015) -> ModelCloud:
    """Even surface samples about ``spacing_m`` apart (cached per model file and spacing)."""
    key = (str(info.mesh_path), spacing_m)
    if key not in _MODEL_CLOUDS:
        mesh = load_mesh(info)
        area = float(mesh.area)
        count = int(min(max(area / spacing_m**2, 500), 50000))
        points, face = trimesh.sample.sample_surface_even(mesh, count, seed=0)
        normals = mesh.face_normals[face]
        if mesh_defects(mesh):
            # a mesh that is not one closed surface may hide parts and walls inside: only what
            # can be seen from outside is sampled (and counts in the spacing)
            outer = outer_samples(mesh, points, normals)
            area *= outer.mean()
            points, normals = points[outer], normals[outer]
        _MODEL_CLOUDS[key] = ModelCloud(
            info, np.asarray(points), np.asarray(normals), np.asarray(mesh.vertices), area
        )
    return _MODEL_CLOUDS[key]


@dataclass
class Estimate:
    """Candidates (T_base_obj, score in [0, 1]), best first; empty with ``no_estimate_reason``
    otherwise. ``details`` go into results.json; ``trace`` only into the recording. ``coarse``:
    each candidate's pose before ICP refined it (empty: the candidates are not refined)."""

    candidates: list[tuple[np.ndarray, float]]
    time_s: float = 0.0
    no_estimate_reason: str | None = None
    details: dict = field(default_factory=dict)
    trace: dict = field(default_factory=dict)
    coarse: list[np.ndarray] = field(default_factory=list)

    @property
    def best(self) -> np.ndarray | None:
        return self.candidates[0][0] if self.candidates else None

    @property
    def coarse_candidates(self) -> list[tuple[np.ndarray, float]]:
        """The candidates as they were before ICP, with their scores."""
        if not self.coarse:
            return self.candidates
        return [(T, s) for T, (_, s) in zip(self.coarse, self.candidates, strict=True)]


@dataclass(frozen=True)
class EstimatorContext:
    """What an estimator may need beyond its spec and model: the scan's camera, the scan's
    stand-off distance (LINE-2D's default template distance) and whether to show progress."""

    intrinsics: Intrinsics
    standoff_m: float
    progress: bool = False


class Estimator(abc.ABC):
    name: ClassVar[str] = ""
    spec_class: ClassVar[type]
    views: ClassVar[str] = "keyframes"  # the frames it estimates on: "keyframes" or "frames"
    multi_view: ClassVar[str] = "reconstruction"  # or the fusion strategy giving its multi-view estimate
    min_points: ClassVar[int] = 50
    # its work holds the GIL (numpy on small arrays): with estimation.processes it runs in the
    # estimation's worker process (scanbot.stages.estimate_worker), not on a thread
    gil_bound: ClassVar[bool] = True

    def __init__(self, spec, *, model: ModelCloud, context: EstimatorContext) -> None:
        self.spec = spec
        self.model = model
        self.context = context

    def estimate_view(self, view: View) -> Estimate:
        """One frame. The default works on the view's segmented cloud."""
        t0 = time.perf_counter()
        if view.cloud is None:
            return Estimate(
                [], time.perf_counter() - t0, f"frame {view.index} has no object pixels after segmentation"
            )
        return self.estimate_cloud(view.cloud)

    def estimate_cloud(self, cloud: ObjectCloud) -> Estimate:
        """An object cloud (the reconstruction, or one view's): checks the input, then runs
        ``_estimate_cloud``, timed."""
        t0 = time.perf_counter()
        n = len(cloud.points_base)
        if n < self.min_points:
            return Estimate(
                [],
                time.perf_counter() - t0,
                f"{n} object points, {self.name} needs at least {self.min_points}",
            )
        if not np.all(np.isfinite(cloud.points_base)):
            return Estimate([], time.perf_counter() - t0, "the object cloud holds non-finite points")
        result = self._estimate_cloud(cloud)
        result.time_s = time.perf_counter() - t0
        return result

    def _estimate_cloud(self, cloud: ObjectCloud) -> Estimate:
        return Estimate([], 0.0, f"{self.name} does not estimate from point clouds")

    def entry_extras(self) -> dict:
        """Estimator facts for its results.json entries (e.g. LINE-2D's template count)."""
        return {}


ESTIMATORS: dict[str, type[Estimator]] = {}


def register(cls: type[Estimator]) -> type[Estimator]:
    """Register an estimator class and give it its scenario section ``estimators.<name>``."""
    if not cls.name:
        raise TypeError(f"{cls.__name__} needs a name to be registered")
    if cls.views not in ("keyframes", "frames"):
        raise TypeError(f"{cls.__name__}.views must be 'keyframes' or 'frames'")
    ESTIMATORS[cls.name] = cls
    register_spec(cls.name, cls.spec_class)
    return cls


def get_estimator_class(name: str) -> type[Estimator]:
    if name not in ESTIMATORS:
        raise ScanbotError(
            f"unknown estimator '{name}': known estimators are {', '.join(sorted(ESTIMATORS))}"
        )
    return ESTIMATORS[name]


def parse_estimator_list(text: str) -> list[str]:
    return parse_name_list(text, ESTIMATORS, "estimator(s)")
