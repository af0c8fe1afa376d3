"""Reconstruction-quality geometry against scenes whose answer follows from the layout: a wide
plate under a small block, seen by cameras straight above and below it."""

import numpy as np
import pytest
import trimesh

from scanbot.evaluation.surface import (
    aligned_surface_distance_m,
    completeness,
    ray_cast_hits,
    surface_distance_m,
    visible_surface_samples,
)
from scanbot.geometry.camera import Intrinsics
from scanbot.geometry.se3 import inv_T, make_T, so3_exp, transform_points

# a 1 m x 1 m plate, 10 mm thick (top face at z = +5 mm), and a 40 mm block floating above its
# centre between z = 200 and 250 mm
PLATE_TOP_M = 0.005
BLOCK_HALF_M, BLOCK_Z_M = 0.02, (0.2, 0.25)
CAMERA_Z_M = 0.5
INTR = Intrinsics(width=64, height=48, fx=100.0, fy=100.0, cx=31.5, cy=23.5)
T_BASE_OBJ = make_T(so3_exp(np.array([0.3, -0.2, 0.5])), np.array([0.4, -0.1, 0.2]))


def scene_mesh() -> trimesh.Trimesh:
    plate = trimesh.creation.box(extents=(1.0, 1.0, 2 * PLATE_TOP_M))
    block = trimesh.creation.box(
        extents=(2 * BLOCK_HALF_M, 2 * BLOCK_HALF_M, BLOCK_Z_M[1] - BLOCK_Z_M[0]),
        transform=make_T(np.eye(3), np.array([0.0, 0.0, sum(BLOCK_Z_M) / 2])),
    )
    return trimesh.util.concatenate([plate, block])


def camera_above() -> np.ndarray:
    """Looking straight down (optical axis -z of the object), image x along object x."""
    return T_BASE_OBJ @ make_T(np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, CAMERA_Z_M]))


def camera_below() -> np.ndarray:
    return T_BASE_OBJ @ make_T(np.diag([1.0, 1.0, 1.0]), np.array([0.0, 0.0, -CAMERA_Z_M]))


def in_image(p_cam: np.ndarray) -> np.ndarray:
    uv = p_cam[:, :2] / p_cam[:, 2:3] * [INTR.fx, INTR.fy] + [INTR.cx, INTR.cy]
    return (
        (uv[:, 0] > -0.5) & (uv[:, 0] < INTR.width - 0.5) & (uv[:, 1] > -0.5) & (uv[:, 1] < INTR.height - 0.5)
    )


def expected_from_above(points_obj: np.ndarray) -> np.ndarray:
    """Plate-top samples inside the image and outside the block's shadow, plus the block's top.
    The camera sits on the block's axis, so the shadow is the block's top square scaled by the
    distances: half-width 0.02 * (0.5 - 0.005) / (0.5 - 0.25)."""
    p_cam = transform_points(inv_T(inv_T(T_BASE_OBJ) @ camera_above()), points_obj)
    shadow = BLOCK_HALF_M * (CAMERA_Z_M - PLATE_TOP_M) / (CAMERA_Z_M - BLOCK_Z_M[1])
    on_plate_top = np.abs(points_obj[:, 2] - PLATE_TOP_M) < 1e-9
    in_shadow = np.abs(points_obj[:, :2]).max(1) < shadow
    return in_image(p_cam) & ((on_plate_top & ~in_shadow) | on_block_top(points_obj))


def near_shadow_edge(points_obj: np.ndarray) -> np.ndarray:
    shadow = BLOCK_HALF_M * (CAMERA_Z_M - PLATE_TOP_M) / (CAMERA_Z_M - BLOCK_Z_M[1])
    return np.abs(np.abs(points_obj[:, :2]).max(1) - shadow) < 1e-4


def on_block_top(points_obj: np.ndarray) -> np.ndarray:
    return np.abs(points_obj[:, 2] - BLOCK_Z_M[1]) < 1e-9


def samples(mesh: trimesh.Trimesh) -> np.ndarray:
    # the function's own sampling (its defaults: 20000 samples, seed 0): the test then knows which
    # point each returned one is
    points, _ = trimesh.sample.sample_surface(mesh, 20000, seed=0)
    return np.asarray(points)


def seen_mask(points_obj: np.ndarray, visible_base: np.ndarray) -> np.ndarray:
    visible_obj = transform_points(inv_T(T_BASE_OBJ), visible_base)
    index = {tuple(np.round(p, 9)) for p in visible_obj}
    return np.array([tuple(np.round(p, 9)) in index for p in points_obj])


def test_a_camera_above_sees_the_plate_top_inside_its_image_except_the_blocks_shadow():
    mesh = scene_mesh()
    points = samples(mesh)
    visible = visible_surface_samples(mesh, T_BASE_OBJ, [camera_above()], INTR)
    seen = seen_mask(points, visible)
    assert len(visible) == seen.sum()  # every returned point is one of the samples, in base frame
    expected = expected_from_above(points)
    judged = ~near_shadow_edge(points)
    assert expected.sum() > 300 and (expected & on_block_top(points)).sum() > 15
    np.testing.assert_array_equal(seen[judged], expected[judged])


def test_cameras_add_up_and_a_camera_that_sees_nothing_does_not_end_the_search():
    mesh = scene_mesh()
    points = samples(mesh)
    away = T_BASE_OBJ @ make_T(np.eye(3), np.array([0.0, 0.0, CAMERA_Z_M]))  # looks up, at nothing
    visible = visible_surface_samples(mesh, T_BASE_OBJ, [away, camera_above(), camera_below()], INTR)
    seen = seen_mask(points, visible)
    p_below = transform_points(inv_T(inv_T(T_BASE_OBJ) @ camera_below()), points)
    expected = expected_from_above(points) | (in_image(p_below) & (np.abs(points[:, 2] + PLATE_TOP_M) < 1e-9))
    judged = ~near_shadow_edge(points)
    assert (expected & (points[:, 2] < 0)).sum() > 300
    np.testing.assert_array_equal(seen[judged], expected[judged])
    assert len(visible_surface_samples(mesh, T_BASE_OBJ, [away], INTR)) == 0


def test_surfaces_beyond_the_range_are_not_visible():
    mesh = scene_mesh()
    points = samples(mesh)
    # the block's top is 0.25 m from the camera, the plate 0.495 m
    visible = visible_surface_samples(mesh, T_BASE_OBJ, [camera_above()], INTR, max_range_m=0.4)
    seen = seen_mask(points, visible)
    np.testing.assert_array_equal(seen, on_block_top(points))


def test_surface_distance_of_points_at_known_heights_over_the_plate():
    mesh = trimesh.creation.box(extents=(1.0, 1.0, 2 * PLATE_TOP_M))
    heights = np.array([0.0, 0.001, 0.01, 0.1])
    points_obj = np.column_stack([np.full(4, 0.1), np.full(4, -0.2), PLATE_TOP_M + heights])
    dist = surface_distance_m(mesh, T_BASE_OBJ, transform_points(T_BASE_OBJ, points_obj))
    np.testing.assert_allclose(dist, heights, atol=1e-6)  # float32 ray casting
    assert surface_distance_m(mesh, T_BASE_OBJ, np.zeros((0, 3))).shape == (0,)


def test_completeness_is_the_share_of_visible_samples_near_a_point():
    visible = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]])
    points = np.array([[0.0, 0, 0.0019], [1, 0, 0.0021], [3.001, 0, 0]])
    assert completeness(visible, points) == pytest.approx(0.5)
    assert completeness(visible, points, threshold_m=0.003) == pytest.approx(0.75)
    assert completeness(visible, np.zeros((0, 3))) == 0.0
    assert completeness(np.zeros((0, 3)), points) == 0.0


def test_aligned_distance_removes_a_rigid_offset_but_keeps_the_shape_error():
    mesh = trimesh.creation.box(extents=(0.1, 0.08, 0.06))
    points_obj, _ = trimesh.sample.sample_surface_even(mesh, 3000, seed=1)
    points_obj = np.asarray(points_obj)
    offset = make_T(so3_exp(np.array([0.0, 0.0, 0.01])), np.array([0.002, -0.001, 0.0015]))
    points_base = transform_points(T_BASE_OBJ @ offset, points_obj)
    assert surface_distance_m(mesh, T_BASE_OBJ, points_base).mean() > 5e-4
    assert aligned_surface_distance_m(mesh, T_BASE_OBJ, points_base).mean() < 2e-5
    # fewer than 6 points: no fit, the plain distance
    few = points_base[:5]
    np.testing.assert_array_equal(
        aligned_surface_distance_m(mesh, T_BASE_OBJ, few), surface_distance_m(mesh, T_BASE_OBJ, few)
    )


def test_single_points_and_the_thresholds_edge():
    mesh = trimesh.creation.box(extents=(1.0, 1.0, 2 * PLATE_TOP_M))
    one = transform_points(T_BASE_OBJ, np.array([[0.0, 0.0, PLATE_TOP_M + 0.003]]))
    np.testing.assert_allclose(surface_distance_m(mesh, T_BASE_OBJ, one), [0.003], atol=1e-6)
    # strictly within: a point exactly 2 mm away does not count (0.002 is exact in binary64 here)
    assert completeness(np.zeros((1, 3)), np.array([[0.0, 0.0, 0.002]])) == 0.0
    assert completeness(np.zeros((1, 3)), np.array([[0.0, 0.0, 0.0019]])) == 1.0
    assert completeness(np.zeros((2, 3)), np.array([[0.0, 0.0, 0.001]])) == 1.0  # one point, many samples


def test_six_points_are_fitted_before_measuring():
    mesh = trimesh.creation.box(extents=(0.1, 0.08, 0.06))
    # six points on three faces, all shifted 1 mm along x: a rigid offset, no shape error
    points_obj = np.array(
        [[0.05, 0.01, 0.0], [0.05, -0.02, 0.01], [-0.01, 0.04, 0.0], [0.02, 0.04, -0.01],
         [0.0, 0.01, 0.03], [-0.02, -0.01, 0.03]]
    )  # fmt: skip
    points_base = transform_points(T_BASE_OBJ, points_obj + [0.001, 0.0, 0.0])
    plain = surface_distance_m(mesh, T_BASE_OBJ, points_base)
    aligned = aligned_surface_distance_m(mesh, T_BASE_OBJ, points_base)
    assert plain.max() > 5e-4 and aligned.max() < plain.max() / 3


def test_ray_cast_hits_the_plate_and_misses_beside_it():
    mesh = trimesh.creation.box(extents=(1.0, 1.0, 2 * PLATE_TOP_M))
    origins = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.7, 0.0, 1.0], [0.0, 0.0, 1.0]])
    dirs = np.array([[0.0, 0.0, -1.0], [0.4, 0.0, -1.0], [0.0, 0.0, -1.0], [0.0, 0.0, 1.0]])
    np.testing.assert_array_equal(ray_cast_hits(mesh, origins, dirs), [True, True, False, False])


def test_a_grazing_camera_sees_the_plate_only_where_it_looks_more_than_three_degrees_above_it():
    # a plate alone, the camera 85 degrees off its normal, 4.4 cm above it: toward the far edge
    # the angle to the surface normal passes 87.1 degrees (cos 0.05), beyond which a sample no
    # longer counts as facing the camera
    plate = trimesh.creation.box(extents=(1.0, 1.0, 2 * PLATE_TOP_M))
    tilt = np.radians(85.0)
    eye = np.array([0.0, -np.sin(tilt), np.cos(tilt)]) * CAMERA_Z_M + [0.0, 0.0, PLATE_TOP_M]
    from scanbot.geometry.se3 import look_at

    T_obj_cam = look_at(eye, np.array([0.0, 0.0, PLATE_TOP_M]), up=(0.0, 1.0, 0.0))
    visible = visible_surface_samples(plate, T_BASE_OBJ, [T_BASE_OBJ @ T_obj_cam], INTR)
    points = samples(plate)
    seen = seen_mask(points, visible)
    to_cam = eye - points
    cos = to_cam[:, 2] / np.linalg.norm(to_cam, axis=1)  # the top's normal is +z
    top = np.abs(points[:, 2] - PLATE_TOP_M) < 1e-9
    p_cam = transform_points(inv_T(T_obj_cam), points)
    expected = top & (cos > 0.05) & (p_cam[:, 2] > 0) & in_image(p_cam)
    assert expected.sum() > 200 and (top & (p_cam[:, 2] > 0) & in_image(p_cam) & (cos <= 0.05)).sum() > 50
    assert np.array_equal(seen, expected)


def test_the_visible_range_defaults_to_the_cameras():
    import inspect

    from scanbot.config import CameraSpec

    default = inspect.signature(visible_surface_samples).parameters["max_range_m"].default
    assert default == CameraSpec().max_range_m
