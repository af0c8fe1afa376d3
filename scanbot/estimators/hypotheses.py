"""Telling an estimator's hypotheses apart: which poses are one (modulo the declared
symmetries), and the evidence report of a ranking (scanbot.estimators.refine.select_and_polish):
every pose it judged with its evidence, and whether the choice was ambiguous."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from scanbot.estimators.base import ModelCloud
from scanbot.geometry.se3 import rotation_distances

# a rival scoring within this of the chosen pose leaves the choice ambiguous (the junction box's
# quarter turn with its hub hidden: 0.0008 below; on an empty table, hub in view: 0.01); also the
# least gain refine's reseeding counts as evidence (RESEED_MIN_GAIN)
AMBIGUOUS_MARGIN = 0.005
DISTINCT_DEG = 5.0  # turned candidates closer than this (and DISTINCT_FRACTION) are one pose
DISTINCT_FRACTION = 0.02


class Refined(NamedTuple):
    """A candidate after ICP, with the coarse pose it started from (``turned``: found by turning
    the winner by one of the model's near-symmetries)."""

    T_base_obj: np.ndarray
    fitness: float
    rmse_m: float
    T_base_obj_coarse: np.ndarray
    turned: bool = False


class Selection(NamedTuple):
    """select_and_polish's answer: the refined candidates (best first) and the evidence of every
    pose it judged (evidence_report)."""

    refined: list[Refined]
    evidence: dict


def evidence_report(
    judged: list[tuple[str, str, Refined]],
    chosen: Refined,
    score: dict[int, float],
    seen_through: dict[int, float | None],
    model: ModelCloud,
) -> dict:
    """Each judged pose's evidence (the ICP stage that judged it, the candidate it came from,
    fitness, residual, the share of its seen side the images saw through, the score it was
    ranked by, and how far it lies from the chosen pose modulo the declared symmetries), and
    whether the choice was ``ambiguous``: a pose distinct from the chosen one (DISTINCT_DEG,
    DISTINCT_FRACTION) scored within AMBIGUOUS_MARGIN of it, at the chosen pose's ICP stage or at
    the quick one (``rival`` is the best such pose). So close a ranking tells a pose from its
    near-symmetric turn by chance: the views do not show what separates them (a junction box's
    hub hidden by its neighbours)."""
    symmetries = np.asarray(model.info.symmetries(), float)
    reach_m = DISTINCT_FRACTION * model.info.diameter_m

    def apart(r: Refined, ref: Refined) -> tuple[float, float]:
        """(rotation deg, translation m) from ref's nearest symmetric copy to r."""
        copies = ref.T_base_obj[None] @ symmetries
        rot = rotation_distances(r.T_base_obj[:3, :3], copies[:, :3, :3])
        k = int(np.argmin(rot))
        return float(np.degrees(rot[k])), float(np.linalg.norm(r.T_base_obj[:3, 3] - copies[k, :3, 3]))

    quick_chosen = next(r for stage, _, r in judged if stage == "quick")
    hypotheses, rival = [], None
    for stage, source, r in judged:
        rot_deg, offset_m = apart(r, chosen)
        h = {
            "stage": stage,
            "from": source,
            "T_base_obj": r.T_base_obj.tolist(),
            "chosen": r is chosen,
            "fitness": r.fitness,
            "rmse_mm": r.rmse_m * 1000 if np.isfinite(r.rmse_m) else None,  # None: no ICP step
            "seen_through": seen_through[id(r)],
            "score": score[id(r)],
            "rotation_to_chosen_deg": rot_deg,
            "translation_to_chosen_mm": offset_m * 1000,
        }
        hypotheses.append(h)
        reference = chosen if stage == "fine" else quick_chosen
        rot_deg, offset_m = apart(r, reference)
        distinct = rot_deg > DISTINCT_DEG or offset_m > reach_m
        tied = h["score"] > score[id(reference)] - AMBIGUOUS_MARGIN
        if distinct and tied and (rival is None or h["score"] > rival["score"]):
            rival = h
    return {"hypotheses": hypotheses, "ambiguous": rival is not None, "rival": rival}


def distinct_poses(poses: list[np.ndarray], model: ModelCloud) -> list[int]:
    """The indices of the first of each group of poses T_base_obj within DISTINCT_DEG and
    DISTINCT_FRACTION of the diameter of each other, modulo the model's declared symmetries (the
    turns of a box converge on a few poses, each reached in its symmetric versions)."""
    symmetries = np.asarray(model.info.symmetries(), float)
    reach_m = DISTINCT_FRACTION * model.info.diameter_m
    kept: list[int] = []
    versions: list[np.ndarray] = []  # each kept pose in its symmetric versions
    for i, T in enumerate(poses):
        for V in versions:
            close = (rotation_distances(T[:3, :3], V[:, :3, :3]) <= np.radians(DISTINCT_DEG)) & (
                np.linalg.norm(V[:, :3, 3] - T[:3, 3], axis=1) <= reach_m
            )
            if close.any():
                break
        else:
            kept.append(i)
            versions.append(T[None] @ symmetries)
    return kept
