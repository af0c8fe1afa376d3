"""Free space: a model surface placed where a depth image saw something farther is seen through."""

import numpy as np

from scanbot.geometry.camera import Intrinsics
from scanbot.geometry.se3 import make_T
from scanbot.perception.freespace import MARGIN_M, FreeSpace, nearest_depth

INTR = Intrinsics(160, 120, 140.0, 140.0, 79.5, 59.5)
CAMERA = make_T(np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, 0.5]))  # 0.5 m above z = 0, looking down


def square(size_m: float = 0.04, n: int = 20):
    """The top face of a square patch (model frame): points and upward normals."""
    g = np.linspace(-size_m / 2, size_m / 2, n)
    xy = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    return np.c_[xy, np.zeros(len(xy))], np.tile([0.0, 0.0, 1.0], (len(xy), 1))


def table_seen(height_m: float = 0.0) -> np.ndarray:
    """The depth image of a table at z = height_m."""
    return np.full((INTR.height, INTR.width), 0.5 - height_m, np.float32)


def test_a_surface_floating_in_front_of_the_measured_table_is_seen_through():
    points, normals = square()
    free = FreeSpace.of_images([table_seen()], [CAMERA], INTR.K)
    on_table = make_T(np.eye(3), np.array([0.0, 0.0, 0.0]))
    floating = make_T(np.eye(3), np.array([0.0, 0.0, 0.03]))  # 3 cm above what the camera saw
    below = make_T(np.eye(3), np.array([0.0, 0.0, -0.03]))  # hidden under the table: no evidence against
    assert free.violation(on_table, points, normals) == 0.0
    assert free.violation(floating, points, normals) == 1.0
    assert free.violation(below, points, normals) == 0.0
    # within the margin of the measured surface is not seen through
    just_above = make_T(np.eye(3), np.array([0.0, 0.0, 0.8 * MARGIN_M]))
    assert free.violation(just_above, points, normals) == 0.0


def test_faces_turned_away_and_pixels_without_depth_count_for_nothing():
    points, normals = square()
    floating = make_T(np.eye(3), np.array([0.0, 0.0, 0.03]))
    upside_down = FreeSpace.of_images([table_seen()], [CAMERA], INTR.K)
    assert upside_down.violation(floating, points, -normals) == 0.0  # its back faces the camera
    dropped = table_seen()
    dropped[:, : INTR.width // 2] = 0.0  # half the image has no measurement
    half = FreeSpace.of_images([dropped], [CAMERA], INTR.K)
    assert half.violation(floating, points, normals) == 1.0  # the measured half alone decides
    none = FreeSpace.of_images([np.zeros_like(dropped)], [CAMERA], INTR.K)
    assert none.violation(floating, points, normals) == 0.0


def test_the_nearest_depth_forgives_two_pixels_at_a_silhouette_but_not_a_dropout():
    depth = np.full((20, 20), 0.6, np.float32)
    depth[:, 10:] = 0.45  # an object's edge at column 10
    depth[5, 3] = 0.0  # one dropped pixel on the table
    near = nearest_depth(depth)
    assert near[0, 8] == np.float32(0.45) and near[0, 7] == np.float32(0.6)  # 2 px reach
    assert near[5, 3] == 0.0  # no measurement there: unknown, not the neighbours' table


def test_visible_keeps_the_front_plate_and_drops_the_one_it_hides():
    # two parallel plates 2 cm apart, seen from above: the lower one is hidden where the upper
    # one covers it, and seen where it sticks out; points facing away are never seen
    top, up = square()
    low = top.copy()
    low[:, 2] -= 0.02
    low[:, 0] += 0.03  # 1 cm of it under the top plate, 3 cm beyond
    points, normals = np.vstack([top, low]), np.vstack([up, up])
    free = FreeSpace.of_images([table_seen()], [CAMERA], INTR.K)
    seen = free.visible(np.eye(4), points, normals, cell_m=0.004)
    assert seen[: len(top)].all()
    low_seen = seen[len(top) :]
    # the lower plate's points under the upper one (x <= 0.02 - a cell) are hidden, the rest seen
    under = low[:, 0] < 0.02 - 0.004
    beyond = low[:, 0] > 0.02 + 0.004
    assert not low_seen[under].any() and low_seen[beyond].all()
    assert not free.visible(np.eye(4), top, -up, cell_m=0.004).any()  # turned away


def test_surfaces_seen_at_grazing_angles_are_not_judged():
    # a patch floating 3 cm above the table is seen through when it faces the camera within
    # 75 degrees, and not judged beyond (a silhouette's depth is the background's)
    points, normals = square(0.01, 5)
    free = FreeSpace.of_images([table_seen()], [CAMERA], INTR.K)
    floating = make_T(np.eye(3), np.array([0.0, 0.0, 0.03]))
    for tilt_deg, judged in ((60.0, True), (80.0, False)):
        tilt = np.radians(tilt_deg)
        n = np.tile([np.sin(tilt), 0.0, np.cos(tilt)], (len(points), 1))  # camera straight above
        assert free.violation(floating, points, n) == (1.0 if judged else 0.0), tilt_deg


def test_a_neighbour_in_front_of_the_target_occludes_it_and_does_not_contradict_its_pose():
    # clutter: a part 6 cm above the table hides half of a square on the table; the square's
    # true pose is not seen through (the neighbour is nearer than it, not farther), a pose
    # floating in front of the neighbour is
    points, normals = square()
    depth = table_seen()
    depth[:, : INTR.width // 2] = 0.5 - 0.06  # the neighbour over the left half of the image
    free = FreeSpace.of_images([depth], [CAMERA], INTR.K)
    assert free.violation(make_T(np.eye(3), np.zeros(3)), points, normals) == 0.0
    above_both = make_T(np.eye(3), np.array([0.0, 0.0, 0.09]))
    assert free.violation(above_both, points, normals) == 1.0
