"""The keyframes' masks vote on the fused points (scanbot/perception/consensus.py): a neighbour
one keyframe's mask let in goes when the others, seeing it, leave it out; the target stays,
also where a neighbour hides it from some keyframes. Scenes ray-cast with Open3D."""

import numpy as np
import pytest

from scanbot.config import ReconstructionSpec, SegmentationSpec
from scanbot.geometry.se3 import look_at
from scanbot.perception.consensus import KeyframeMask, consensus_keep, consensus_votes
from scanbot.perception.reconstruct import mask_consensus_share
from tests.perception.test_depth_segment import INTR, TABLE, box, render

TARGET = box((0.06, 0.06, 0.04), (0.55, 0.0, 0.02))
NEIGHBOUR = box((0.03, 0.03, 0.03), (0.55, 0.06, 0.015))  # touching the target's +y side
EYES = [
    np.array(e) for e in ([0.35, -0.15, 0.40], [0.55, -0.25, 0.35], [0.75, -0.15, 0.40], [0.55, 0.30, 0.35])
]


def keyframe(eye: np.ndarray, *, with_neighbour_in_mask: bool) -> tuple[KeyframeMask, np.ndarray]:
    T_base_cam = look_at(eye, np.array([0.55, 0.0, 0.02]))
    depth, ids = render([TABLE, TARGET, NEIGHBOUR], T_base_cam)
    mask = (ids == 1) | ((ids == 2) if with_neighbour_in_mask else False)
    return KeyframeMask(T_base_cam, depth, mask), ids


def surface_points(T_base_cam: np.ndarray, depth: np.ndarray, select: np.ndarray) -> np.ndarray:
    v, u = np.nonzero(select & (depth > 0))
    p_cam = INTR.backproject(np.column_stack([u, v]).astype(float), depth[v, u].astype(float))
    return p_cam @ T_base_cam[:3, :3].T + T_base_cam[:3, 3]


@pytest.fixture(scope="module")
def fused():
    """Four keyframes; the first one's mask holds the neighbour too. The fused cloud: every
    keyframe's masked pixels lifted into the base frame, so the neighbour's points come from the
    first keyframe alone."""
    keys, labels, clouds = [], [], []
    for i, eye in enumerate(EYES):
        key, ids = keyframe(eye, with_neighbour_in_mask=(i == 0))
        keys.append(key)
        points = surface_points(key.T_base_cam, key.depth_m, key.segmented_mask)
        clouds.append(points)
        v, u = np.nonzero(key.segmented_mask & (key.depth_m > 0))
        labels.append(ids[v, u])
    return keys, np.vstack(clouds), np.concatenate(labels)


def test_the_scene_has_both_and_the_first_keyframe_lets_the_neighbour_in(fused):
    keys, points, labels = fused
    assert (labels == 1).sum() > 3000 and (labels == 2).sum() > 200


def test_the_neighbour_goes_where_other_keyframes_see_it_and_the_target_stays(fused):
    keys, points, labels = fused
    keep = consensus_keep(points, keys, INTR, 0.6)
    seen, _ = consensus_votes(points, keys, INTR)
    target, neighbour = labels == 1, labels == 2
    assert keep[target].all()
    # seen by another keyframe too: out, but for its contact with the target (within a pixel and
    # the depth tolerance of the target's own surface)
    assert keep[neighbour & (seen >= 2)].mean() < 0.15
    # seen by the first keyframe alone: nothing contradicts it, and it stays
    assert keep[neighbour & (seen == 1)].all()


def test_a_point_hidden_from_a_keyframe_gets_no_vote_there(fused):
    """The last keyframe looks from the neighbour's side: the target's face behind the neighbour
    is hidden from it, so that keyframe neither votes for nor against the points there."""
    keys, points, labels = fused
    seen_all, _ = consensus_votes(points, keys, INTR)
    seen_without_last, _ = consensus_votes(points, keys[:3], INTR)
    behind = (labels == 1) & (points[:, 1] > 0.029)  # the target's +y face, where the neighbour touches
    assert behind.sum() > 20
    assert np.all(seen_all[behind] - seen_without_last[behind] <= 1)
    # and some +y-face points the neighbour covers are not seen by the last keyframe at all
    assert np.any(seen_all[behind] == seen_without_last[behind])


def test_every_keyframe_agreeing_keeps_everything(fused):
    keys, points, labels = fused
    target_only = points[labels == 1]
    clean = [KeyframeMask(k.T_base_cam, k.depth_m, k.segmented_mask) for k in keys[1:]]
    assert consensus_keep(target_only, clean, INTR, 0.6).all()


def test_the_share_applies_with_depth_segmentation_unless_set():
    spec = ReconstructionSpec()
    assert mask_consensus_share(spec, SegmentationSpec(method="depth")) == 0.6
    assert mask_consensus_share(spec, SegmentationSpec(method="colour")) is None
    assert mask_consensus_share(spec, SegmentationSpec(method="truth")) is None
    assert mask_consensus_share(ReconstructionSpec(mask_consensus=0.8), SegmentationSpec()) == 0.8
