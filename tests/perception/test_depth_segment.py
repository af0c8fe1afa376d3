"""Depth segmentation on known scenes ray-cast with Open3D (independent of MuJoCo's renderer): a
part with its own depth steps is one part, a neighbour touching it is not, and the table is
nothing."""

import numpy as np
import open3d as o3d
import pytest
import trimesh

from scanbot.config import SegmentationSpec
from scanbot.geometry.camera import Intrinsics
from scanbot.geometry.se3 import look_at
from scanbot.perception.depth_segment import EXTENT_MARGIN, extent_m, for_target, segment_by_depth

INTR = Intrinsics(width=320, height=240, fx=285.15, fy=285.15, cx=159.5, cy=119.5)


def box(size, centre):
    mesh = trimesh.creation.box(extents=size)
    mesh.apply_translation(centre)
    return mesh


def render(meshes, T_base_cam):
    """Depth (m) and, per pixel, the index of the mesh hit (-1: none) from a pinhole at T_base_cam."""
    scene = o3d.t.geometry.RaycastingScene()
    for m in meshes:
        scene.add_triangles(
            o3d.core.Tensor(np.asarray(m.vertices, np.float32)),
            o3d.core.Tensor(np.asarray(m.faces, np.uint32)),
        )
    u, v = np.meshgrid(np.arange(INTR.width, dtype=float), np.arange(INTR.height, dtype=float))
    rays_cam = np.stack([(u - INTR.cx) / INTR.fx, (v - INTR.cy) / INTR.fy, np.ones_like(u)], axis=-1)
    dirs = rays_cam @ T_base_cam[:3, :3].T
    origins = np.broadcast_to(T_base_cam[:3, 3], dirs.shape)
    hits = scene.cast_rays(o3d.core.Tensor(np.concatenate([origins, dirs], -1).astype(np.float32)))
    t = hits["t_hit"].numpy()  # along a ray of unit camera z: the depth itself
    ids = hits["geometry_ids"].numpy().astype(np.int64)
    hit = np.isfinite(t)
    return np.where(hit, t, 0.0).astype(np.float32), np.where(hit, ids, -1)


# the table, a stepped part (a 70 x 50 x 18 mm block with a 30 mm high block on its back half:
# depth steps and folds of its own), and a 70 x 60 x 60 mm neighbour pressed against its side,
# set 10 mm back: where it rises above the part, the two meet in a concave corner, a fold
# without a depth step
TABLE = box((1.0, 1.0, 0.04), (0.55, 0.0, -0.02))
PART = [box((0.07, 0.05, 0.018), (0.55, 0.0, 0.009)), box((0.035, 0.05, 0.03), (0.5675, 0.0, 0.033))]
NEIGHBOUR = box((0.07, 0.06, 0.06), (0.56, 0.055, 0.03))
PART_VERTICES = np.vstack([m.vertices for m in PART])
PART_DIAMETER_M = float(np.linalg.norm(PART_VERTICES[:, None] - PART_VERTICES[None], axis=-1).max())


@pytest.fixture(scope="module")
def scene():
    T_base_cam = look_at(np.array([0.30, -0.12, 0.40]), np.array([0.55, 0.0, 0.02]))
    depth, ids = render([TABLE, *PART, NEIGHBOUR], T_base_cam)
    return depth, ids, T_base_cam


def iou(a, b) -> float:
    return float((a & b).sum() / (a | b).sum())


def test_the_scene_shows_the_part_its_steps_and_its_neighbour(scene):
    depth, ids, _ = scene
    part = np.isin(ids, [1, 2])
    assert part.sum() > 1500 and (ids == 3).sum() > 1500
    assert ids[119, 159] in (1, 2)  # the camera aims at the part


def test_a_part_with_its_own_steps_and_folds_is_one_part_and_its_neighbour_mostly_not(scene):
    depth, ids, T_base_cam = scene
    part, neighbour = np.isin(ids, [1, 2]), ids == 3

    def segment(spec):
        return segment_by_depth(depth, T_base_cam, INTR, spec)

    # without joining, the part's own steps and folds split it: one face alone
    assert iou(segment(SegmentationSpec(method="depth", depth_max_extent_m=0.0)), part) < 0.5
    # with depth steps alone the neighbour, met in a concave corner, is one fragment with it
    no_folds = segment(for_target(SegmentationSpec(method="depth", depth_crease_deg=0.0), PART_DIAMETER_M))
    assert (no_folds & neighbour).sum() > 0.9 * neighbour.sum()
    # folds part them, and the part's size keeps all but the neighbour's face next to it out
    found = segment(for_target(SegmentationSpec(method="depth"), PART_DIAMETER_M))
    assert iou(found, part) > 0.8
    assert (found & part).sum() > 0.95 * part.sum()
    assert (found & neighbour).sum() < 0.15 * neighbour.sum()


def test_a_neighbour_joins_when_the_target_could_be_that_large(scene):
    depth, ids, T_base_cam = scene
    huge = segment_by_depth(depth, T_base_cam, INTR, SegmentationSpec(method="depth", depth_max_extent_m=1.0))
    assert (huge & (ids == 3)).sum() > 0.9 * (ids == 3).sum()


def test_the_table_alone_is_nothing():
    T_base_cam = look_at(np.array([0.30, -0.12, 0.40]), np.array([0.55, 0.0, 0.0]))
    depth, _ = render([TABLE], T_base_cam)
    spec = for_target(SegmentationSpec(method="depth"), 0.1)
    assert not segment_by_depth(depth, T_base_cam, INTR, spec).any()


def test_for_target_sets_only_a_missing_extent_of_depth_segmentation():
    assert for_target(SegmentationSpec(method="depth"), 0.2).depth_max_extent_m == pytest.approx(
        EXTENT_MARGIN * 0.2
    )
    given = SegmentationSpec(method="depth", depth_max_extent_m=0.05)
    assert for_target(given, 0.2) is given
    colour = SegmentationSpec()
    assert for_target(colour, 0.2) is colour


def test_extent_is_the_largest_distance_between_two_points():
    rng = np.random.default_rng(0)
    cube = rng.uniform(-0.05, 0.05, (2000, 3))
    corners = np.array([[-0.05, -0.05, -0.05], [0.05, 0.05, 0.05]])
    assert extent_m(np.vstack([cube, corners])) == pytest.approx(np.sqrt(3) * 0.1)
    flat = np.column_stack([rng.uniform(0, 0.1, 100), rng.uniform(0, 0.02, 100), np.zeros(100)])
    assert extent_m(flat) == pytest.approx(np.max(np.linalg.norm(flat[:, None] - flat[None], axis=-1)))
    assert extent_m(np.zeros((1, 3))) == 0.0
