"""Rendering: a noise-free depth frame back-projected with K and the GT camera pose lands on the
object's mesh surface."""

import mujoco
import numpy as np
import open3d as o3d
import pytest

from scanbot.geometry.se3 import transform_points
from scanbot.models import load_mesh
from scanbot.sim.camera import RGBDRenderer
from scanbot.sim.robot import RobotSim
from scanbot.sim.scan import Scanner
from tests.conftest import tiny_scenario


def mesh_distance_m(mesh, points: np.ndarray) -> np.ndarray:
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(mesh.vertices, dtype=o3d.core.float32),
        o3d.core.Tensor(mesh.faces, dtype=o3d.core.uint32),
    )
    return scene.compute_distance(o3d.core.Tensor(points, dtype=o3d.core.float32)).numpy()


def view_scenario(w: int, h: int):
    return tiny_scenario(camera={"width": w, "height": h, "fx": 570.3 * w / 640, "fy": 570.3 * w / 640})


@pytest.fixture(scope="module", params=[(160, 120), (640, 480)], ids=["160x120", "640x480"])
def clean_view(request):
    w, h = request.param
    scanner = Scanner(view_scenario(w, h))
    world = scanner.world
    robot = RobotSim(world, scanner.trajectory(0.5))
    mujoco.mj_forward(world.model, robot.data)
    renderer = RGBDRenderer(world)
    rgb, depth, mask = renderer.render(robot.data)
    renderer.close()
    return world, robot.T_base_cam_true(), rgb, depth, mask


def test_clean_depth_lands_on_the_mesh_surface(clean_view):
    world, T_base_cam, _, depth, mask = clean_view
    on_target = mask == world.target.instance_id
    assert on_target.sum() > 200
    p_cam = world.intrinsics.depth_to_points(depth, on_target)
    T_obj_base = np.linalg.inv(world.target.T_base_obj)
    p_obj = transform_points(T_obj_base @ T_base_cam, p_cam)
    dist = mesh_distance_m(load_mesh(world.target.info), p_obj)
    # silhouette pixels may mix object and background samples; the interior must be exact
    assert np.median(dist) < 0.2e-3
    assert np.quantile(dist, 0.98) < 1e-3


def test_outputs_follow_the_image_conventions(clean_view):
    world, _, rgb, depth, mask = clean_view
    h, w = world.intrinsics.height, world.intrinsics.width
    assert rgb.shape == (h, w, 3) and rgb.dtype == np.uint8
    assert depth.shape == (h, w) and depth.dtype == np.float32
    assert mask.shape == (h, w) and mask.dtype == np.uint16
    assert set(np.unique(mask)) <= {0, world.target.instance_id}
    # the object is lighter than the table (the paper segments by intensity)
    on = mask == world.target.instance_id
    assert rgb[on].mean() > rgb[~on].mean() + 60


def test_mask_matches_mujoco_segmentation(clean_view):
    """The instance mask decoded from the IDCOLOR pass equals mujoco.Renderer's own segmentation
    (geom id per pixel) mapped to instance ids through the world's geom table."""
    world, _, _, _, mask = clean_view
    h, w = mask.shape
    scanner = Scanner(view_scenario(w, h))
    robot = RobotSim(scanner.world, scanner.trajectory(0.5))
    mujoco.mj_forward(scanner.world.model, robot.data)
    with mujoco.Renderer(scanner.world.model, h, w) as renderer:
        renderer.enable_segmentation_rendering()
        renderer.update_scene(robot.data, camera=scanner.world.camera_id)
        seg = renderer.render()  # (h, w, 2): object id and type
    geom = (seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)) & (seg[..., 0] >= 0)
    expected = np.zeros((h, w), np.uint16)
    expected[geom] = scanner.world.geom_instance[seg[..., 0][geom]]
    assert (expected == world.target.instance_id).sum() > 100  # the object is in view
    np.testing.assert_array_equal(mask, expected)
