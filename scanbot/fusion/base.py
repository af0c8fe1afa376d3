"""The fusion-strategy interface: per-view estimates of any estimator in, one pose out.

Each view carries its candidate poses T_base_obj with scores in [0, 1], its frame's time and its
camera pose T_base_cam (from the encoders). A strategy returns a fused pose with a confidence, or
"no estimate" with the reason. Shared rules: no view with an estimate gives no estimate; a single
such view degrades to its best estimate, and says so; NaN or non-rigid poses are rejected.

Each strategy is built from its spec (the scenario's ``fusion.<name>``). Adding a strategy: one
file with a subclass decorated by ``register``.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from scanbot.config.fusion import register_spec
from scanbot.errors import ScanbotError, parse_name_list


@dataclass
class ViewEstimates:
    index: int
    time_s: float
    T_base_cam: np.ndarray
    candidates: list[tuple[np.ndarray, float]]  # (T_base_obj, score in [0, 1]), best first


@dataclass
class FusionResult:
    T_base_obj: np.ndarray | None
    confidence: float = 0.0
    no_estimate_reason: str | None = None
    inliers: list[int] = field(default_factory=list)  # indices into the flattened candidates
    details: dict = field(default_factory=dict)  # written to results.json
    trace: dict = field(default_factory=dict)  # for the recording only (e.g. the particles per step)


def check_poses(poses: list[np.ndarray]) -> None:
    """Reject NaN or non-rigid input poses with a clear message."""
    for i, T in enumerate(poses):
        T = np.asarray(T)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ValueError(f"estimate {i} is not a finite 4x4 transform")
        R = T[:3, :3]
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise ValueError(f"estimate {i} has a rotation part that is not orthonormal with det +1")


def check_scores(scores: list[float]) -> None:
    """Scores are confidences in [0, 1]; anything else is a bug in the estimator that made them."""
    for i, s in enumerate(scores):
        if not (np.isfinite(s) and 0.0 <= s <= 1.0):
            raise ValueError(f"estimate {i} has score {s}, not a confidence in [0, 1]")


class FusionStrategy(abc.ABC):
    name: ClassVar[str] = ""
    spec_class: ClassVar[type]

    def __init__(self, spec) -> None:
        self.spec = spec

    def fuse(
        self,
        views: list[ViewEstimates],
        *,
        symmetries: list[np.ndarray],
        diameter_m: float,
        centre_obj: np.ndarray | None = None,
        seed: int = 0,
    ) -> FusionResult:
        """One pose from the views' candidates; ``symmetries`` of the model (T_obj_obj', identity
        included), its diameter and bounding-box centre (model frame), and the seed of any random
        draws."""
        check_poses([T for v in views for T, _ in v.candidates])
        check_scores([s for v in views for _, s in v.candidates])
        with_estimates = [v for v in views if v.candidates]
        if not with_estimates:
            return FusionResult(None, 0.0, "no view has an estimate")
        if all(s == 0 for v in with_estimates for _, s in v.candidates):
            return FusionResult(
                None, 0.0, "every per-view estimate scores 0 (e.g. ICP fitness 0): there is nothing to weigh"
            )
        if len(with_estimates) == 1:
            T, score = with_estimates[0].candidates[0]
            return FusionResult(
                T,
                float(score),
                None,
                details={"note": f"one view only (frame {with_estimates[0].index}): its best estimate"},
            )
        centre = np.zeros(3) if centre_obj is None else np.asarray(centre_obj, float)
        return self._fuse(
            with_estimates, symmetries=symmetries, diameter_m=diameter_m, centre_obj=centre, seed=seed
        )

    @abc.abstractmethod
    def _fuse(
        self,
        views: list[ViewEstimates],
        *,
        symmetries: list[np.ndarray],
        diameter_m: float,
        centre_obj: np.ndarray,
        seed: int,
    ) -> FusionResult: ...


STRATEGIES: dict[str, type[FusionStrategy]] = {}


def register(cls: type[FusionStrategy]) -> type[FusionStrategy]:
    """Register a strategy class and give it its scenario section ``fusion.<name>``."""
    STRATEGIES[cls.name] = cls
    register_spec(cls.name, cls.spec_class)
    return cls


def parse_fusion_list(text: str) -> list[str]:
    """``--fusion``: comma-separated strategy names, or ``none`` for no fusion at all (the
    scenario's ``estimation.fusion: []``)."""
    if text.strip().lower() == "none":
        return []
    try:
        return parse_name_list(text, STRATEGIES, "fusion strategy(s)")
    except ScanbotError as error:
        raise ScanbotError(f"{error}, or none (no fusion)") from None
