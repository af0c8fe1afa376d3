"""A plug-in fusion strategy in one file: the best-scoring candidate of all views."""

from __future__ import annotations

from dataclasses import dataclass

from scanbot.config.schema import param, probability
from scanbot.fusion.base import FusionResult, FusionStrategy, register


@dataclass(frozen=True)
class BestViewSpec:
    min_score: float = param(0.0, probability)


@register
class BestViewFusion(FusionStrategy):
    name = "best_view"
    spec_class = BestViewSpec

    def _fuse(self, views, *, symmetries, diameter_m, centre_obj, seed) -> FusionResult:
        scored = [(s, v.index, T) for v in views for T, s in v.candidates if s >= self.spec.min_score]
        if not scored:
            return FusionResult(None, 0.0, f"no candidate scores {self.spec.min_score} or more")
        score, index, T = max(scored, key=lambda c: (c[0], -c[1]))
        return FusionResult(T, score, details={"frames": [index]})
