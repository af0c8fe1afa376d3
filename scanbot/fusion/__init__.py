"""Fusion of per-view pose estimates: SE(3) means (means.py) and strategies behind one interface
(base.py): RANSAC (the paper's), mPAPE, the particle filter, the HMM and its constant-transition
ablation."""

from scanbot.fusion import hmm as _hmm  # noqa: F401  (registration)
from scanbot.fusion import mpape as _mpape  # noqa: F401
from scanbot.fusion import particle as _particle  # noqa: F401
from scanbot.fusion import ransac as _ransac  # noqa: F401
from scanbot.fusion.base import STRATEGIES, FusionResult, FusionStrategy, ViewEstimates, parse_fusion_list

__all__ = ["STRATEGIES", "FusionResult", "FusionStrategy", "ViewEstimates", "parse_fusion_list"]
