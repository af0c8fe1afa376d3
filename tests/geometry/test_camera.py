import numpy as np

from scanbot.geometry.camera import Intrinsics, convert_camera_axes
from scanbot.geometry.se3 import inv_T, look_at, make_T, rpy_to_R, transform_points

INTR = Intrinsics(width=640, height=480, fx=570.3, fy=570.3, cx=319.5, cy=239.5)


def test_project_backproject_round_trip():
    rng = np.random.default_rng(1)
    uv = rng.uniform([0, 0], [640, 480], size=(500, 2))
    z = rng.uniform(0.3, 3.0, size=500)
    pts = INTR.backproject(uv, z)
    # float64 round trip: far below a thousandth of a pixel
    assert np.abs(INTR.project(pts) - uv).max() < 1e-9
    assert np.allclose(pts[:, 2], z)


def test_pixel_quantization_bounds_the_backprojection_error():
    """A point seen at its rounded pixel lands within half a pixel's footprint (z / f / 2 per axis)."""
    rng = np.random.default_rng(2)
    pts = np.column_stack(
        [rng.uniform(-0.3, 0.3, 200), rng.uniform(-0.2, 0.2, 200), rng.uniform(0.4, 2.0, 200)]
    )
    uv = np.rint(INTR.project(pts))
    back = INTR.backproject(uv, pts[:, 2])
    footprint = pts[:, 2] / INTR.fx / 2
    assert np.all(np.abs(back[:, 0] - pts[:, 0]) <= footprint + 1e-12)
    assert np.all(np.abs(back[:, 1] - pts[:, 1]) <= footprint + 1e-12)


def test_depth_to_points_matches_backproject():
    depth = np.zeros((480, 640), np.float32)
    depth[100, 200] = 1.5
    depth[300, 50] = 0.7
    pts = INTR.depth_to_points(depth)
    expected = INTR.backproject(np.array([[200.0, 100.0], [50.0, 300.0]]), np.array([1.5, 0.7]))
    assert np.allclose(pts, expected, atol=1e-7)


def test_world_to_pixel_to_world_round_trip():
    """robosuite-style: a world point projected through a camera pose and back-projected with its
    depth returns to itself."""
    T_world_cam = look_at(np.array([0.2, -0.3, 0.6]), np.array([0.5, 0.1, 0.0]))
    rng = np.random.default_rng(3)
    p_world = rng.uniform([0.4, 0.0, 0.0], [0.6, 0.2, 0.1], size=(100, 3))
    p_cam = transform_points(inv_T(T_world_cam), p_world)
    uv = INTR.project(p_cam)
    back = transform_points(T_world_cam, INTR.backproject(uv, p_cam[:, 2]))
    assert np.abs(back - p_world).max() < 1e-12


def test_fovy_matches_the_vertical_extent():
    # the image's top edge (v = -0.5) lies at angle fovy/2 above the optical axis
    half = np.radians(INTR.fovy_deg) / 2
    assert np.isclose(np.tan(half) * INTR.fy, INTR.height / 2)


def test_camera_axes_conversion_is_self_inverse_and_flips_view_direction():
    T = make_T(rpy_to_R(np.array([0.1, 0.2, 0.3])), np.array([1.0, 2.0, 3.0]))
    assert np.allclose(convert_camera_axes(convert_camera_axes(T)), T)
    # OpenCV looks along +z; the same camera in MuJoCo axes looks along -z
    assert np.allclose(convert_camera_axes(T)[:3, 2], -T[:3, 2])
    assert np.allclose(convert_camera_axes(T)[:3, 1], -T[:3, 1])


def test_look_at_points_z_at_target_with_y_down():
    T = look_at(np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 1.0]))
    assert np.allclose(T[:3, 2], [1, 0, 0])
    assert np.allclose(T[:3, 1], [0, 0, -1])
    assert np.isclose(np.linalg.det(T[:3, :3]), 1.0)


def test_depth_to_points_skips_pixels_without_depth_inside_the_mask():
    intr = Intrinsics(width=8, height=6, fx=10.0, fy=10.0, cx=3.5, cy=2.5)
    depth = np.full((6, 8), 0.5, np.float32)
    depth[2, 3] = 0.0  # no measurement, though inside the mask
    mask = np.zeros((6, 8), bool)
    mask[1:4, 2:6] = True
    points = intr.depth_to_points(depth, mask)
    assert len(points) == mask.sum() - 1 and np.all(points[:, 2] == 0.5)
