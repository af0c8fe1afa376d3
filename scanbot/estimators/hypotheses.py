"""Telling an estimator's hypotheses apart: which poses are one (modulo the declared
symmetries), and the evidence report of a ranking (scanbot.estimators.refine.select_and_polish):
every pose it judged with its evidence, and whether the choice was ambiguous."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from scanbot.estimators.base import ModelCloud
from scanbot.geometry.se3 import inv_T, rotation_distances
from scanbot.perception.freespace import FreeSpace

# a rival scoring within this of the chosen pose leaves the choice ambiguous (the junction box's
# quarter turn with its hub hidden: 0.0008 below; on an empty table, hub in view: 0.01); also the
# least gain refine's reseeding counts as evidence (RESEED_MIN_GAIN)
AMBIGUOUS_MARGIN = 0.005
DISTINCT_DEG = 5.0  # turned candidates closer than this (and DISTINCT_FRACTION) are one pose
DISTINCT_FRACTION = 0.02
# the contest between tied poses (settle_ties): a model point farther than CONTESTED_M from the
# other pose's surface is one the two disagree on; the images support it when they measured its
# depth within SUPPORT_M (2.5 sigma of the depth noise at 0.45 m), and contradict it when they saw
# more than that past it. A pose wins by CONTEST_MIN_HITS more (supported less contradicted)
# sample-image hits than the other: the junction box's hidden-hub quarter turn lost by 122 to 0
# (clutter seed 0), its half turn by 1135 to 167; a wrong pose of seed 8 scored -46 and -836.
CONTESTED_M = 0.006
SUPPORT_M = 0.003
CONTEST_MIN_HITS = 30
QUICK_TIE_POINTS = 3  # quick ICP's fitness counts its few points: a tie there is within 3 of them


def quick_tie_margin(quick_points: int) -> float:
    """How close to the quick winner a quick pose counts as tied: QUICK_TIE_POINTS of the quick
    ICP's points, at least AMBIGUOUS_MARGIN (the junction box's truth, seed 5 in clutter, fitted
    one point fewer than its half turn on 200: 0.0059 below it)."""
    return max(AMBIGUOUS_MARGIN, QUICK_TIE_POINTS / quick_points)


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
    quick_margin: float,
    contests: dict[int, dict] | None = None,
    accounted: frozenset[int] = frozenset(),
) -> dict:
    """Each judged pose's evidence (the ICP stage that judged it, the candidate it came from,
    fitness, residual, the share of its seen side the images saw through, the score it was
    ranked by, and how far it lies from the chosen pose modulo the declared symmetries), and
    whether the choice was ``ambiguous``: a pose distinct from the chosen one (DISTINCT_DEG,
    DISTINCT_FRACTION) scored within AMBIGUOUS_MARGIN of it at the fine ICP stage, or within
    ``quick_margin`` of the quick winner at the quick one (``rival`` is the best such pose),
    and no contest (settle_ties: ``contests`` by id, the tied quick poses it ``accounted`` for)
    decided between them; a contested hypothesis carries its ``contest``. So close a ranking
    tells a pose from its near-symmetric turn by chance, and a contest that decides nothing
    says the views do not show the surface that separates them (a hub hidden by neighbours)."""
    contests = contests or {}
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
        if id(r) in contests:
            h["contest"] = contests[id(r)]
        hypotheses.append(h)
        reference = chosen if stage == "fine" else quick_chosen
        rot_deg, offset_m = apart(r, reference)
        distinct = rot_deg > DISTINCT_DEG or offset_m > reach_m
        tied = h["score"] > score[id(reference)] - (AMBIGUOUS_MARGIN if stage == "fine" else quick_margin)
        # a tied quick pose was polished and contested as a fine one, or is one with a fine pose
        settled = (id(r) in contests and contests[id(r)]["decided"]) or id(r) in accounted
        if distinct and tied and not settled and (rival is None or h["score"] > rival["score"]):
            rival = h
    return {"hypotheses": hypotheses, "ambiguous": rival is not None, "rival": rival}


_TREES: dict[int, tuple[ModelCloud, cKDTree]] = {}


def _points_tree(model: ModelCloud) -> cKDTree:
    entry = _TREES.get(id(model))
    if entry is None or entry[0] is not model:
        entry = _TREES[id(model)] = (model, cKDTree(model.points))
    return entry[1]


def contest(free_space: FreeSpace, model: ModelCloud, T_a: np.ndarray, T_b: np.ndarray) -> dict:
    """What the depth images say about the surface two poses T_base_obj disagree on: for each,
    its model points farther than CONTESTED_M from the other's surface, and of those the
    (supported, seen through) sample-image hits (FreeSpace.judge with SUPPORT_M). ``net`` is
    supported less seen through. Fitness and the free-space share average over the whole
    model, where a hub of a few hundred points is a rounding error; here it is all there is."""
    tree = _points_tree(model)
    out = {}
    for key, (P, Q) in {"a": (T_a, T_b), "b": (T_b, T_a)}.items():
        M = inv_T(Q) @ P  # where P's model points lie in Q's model frame
        apart_m, _ = tree.query(model.points @ M[:3, :3].T + M[:3, 3])
        own = apart_m > CONTESTED_M
        supported, seen = free_space.judge(P, model.points[own], model.normals[own], SUPPORT_M)
        out[key] = {
            "points": int(own.sum()),
            "supported": supported,
            "seen_through": seen,
            "net": supported - seen,
        }
    return out


def settle_ties(
    best: Refined,
    judged: list[tuple[str, str, Refined]],
    score,
    polish,
    free_space: FreeSpace,
    model: ModelCloud,
    quick_margin: float,
) -> tuple[Refined, dict[int, dict], frozenset[int]]:
    """The pose among ``best`` and the distinct poses tied with it that the images support on
    the surface they disagree on (contest). Tied: the fine poses within AMBIGUOUS_MARGIN of
    ``best`` (by ``score``), and the quick ones within ``quick_margin`` of the quick winner,
    polished first (``polish``: the fine ICP; appended to ``judged``) unless a fine pose is one
    with them already. A pose wins a pair by CONTEST_MIN_HITS; the one with the most wins less
    losses is chosen, ``best`` on a tie. Returns the chosen pose, each other contender's contest
    against it (by id) and the ids of the tied quick poses, which it accounted for."""
    quick = [r for stage, _, r in judged if stage == "quick"]
    fine = [r for stage, _, r in judged if stage == "fine"]
    accounted = set()
    for r in quick[1:]:
        if score(r) <= score(quick[0]) - quick_margin:
            continue
        accounted.add(id(r))
        if all(distinct(r, f, model) for f in fine):  # else a fine pose stands for it already
            again = polish(r)
            judged.append(("fine", f"{_source(judged, r)} polished (tied)", again))
            fine.append(again)
    tied = [
        r
        for r in fine
        if r is not best and distinct(r, best, model) and score(r) > score(best) - AMBIGUOUS_MARGIN
    ]
    contenders = [best, *tied]
    if len(contenders) == 1:
        return best, {}, frozenset(accounted)
    pairs = {}
    tally = [0] * len(contenders)
    for i in range(len(contenders)):
        for j in range(i + 1, len(contenders)):
            c = pairs[i, j] = contest(free_space, model, contenders[i].T_base_obj, contenders[j].T_base_obj)
            lead = c["a"]["net"] - c["b"]["net"]
            if abs(lead) >= CONTEST_MIN_HITS:
                tally[i] += 1 if lead > 0 else -1
                tally[j] -= 1 if lead > 0 else -1
    k = max(range(len(contenders)), key=lambda i: (tally[i], -i))  # the first of the best: best on ties
    chosen = contenders[k]
    contests = {}
    for i, r in enumerate(contenders):
        if i == k:
            continue
        c = pairs[min(i, k), max(i, k)]
        mine, theirs = (c["a"], c["b"]) if i < k else (c["b"], c["a"])
        contests[id(r)] = {
            **mine,
            "chosen": theirs,
            "decided": theirs["net"] - mine["net"] >= CONTEST_MIN_HITS,
        }
    return chosen, contests, frozenset(accounted)


def _source(judged: list[tuple[str, str, Refined]], r: Refined) -> str:
    return next(source for _, source, x in judged if x is r)


def distinct(r: Refined, ref: Refined, model: ModelCloud) -> bool:
    """Whether two refined poses differ by more than DISTINCT_DEG or DISTINCT_FRACTION of the
    diameter, modulo the declared symmetries."""
    return bool(distinct_poses([ref.T_base_obj, r.T_base_obj], model) == [0, 1])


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
