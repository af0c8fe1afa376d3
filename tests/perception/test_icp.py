import numpy as np
import pytest
import trimesh

from scanbot.calibration import pose_error
from scanbot.geometry.se3 import make_T, rpy_to_R, transform_points
from scanbot.models import get_model, load_mesh
from scanbot.perception.icp import constrained_step, trimmed_icp


@pytest.fixture(scope="module")
def tee_surface():
    mesh = load_mesh(get_model("pvc_tee"))
    points, face = trimesh.sample.sample_surface_even(mesh, 6000, seed=1)
    return points, mesh.face_normals[face]


def test_trimmed_icp_recovers_a_known_perturbation_with_outliers(tee_surface):
    target, normals = tee_surface
    rng = np.random.default_rng(0)
    # a partial view: the upper half, shifted and turned by a few mm / degrees, plus 15 % outliers
    source_true = target[target[:, 2] > 0][::2]
    T_err = make_T(rpy_to_R(np.radians([1.0, -0.8, 1.5])), np.array([0.003, -0.002, 0.0015]))
    source = transform_points(T_err, source_true)
    outliers = rng.uniform(source.min(0) - 0.02, source.max(0) + 0.02, size=(int(0.15 * len(source)), 3))
    result = trimmed_icp(np.vstack([source, outliers]), target, normals, inlier_ratio=0.8)
    t_mm, r_deg = pose_error(result.T_target_source @ T_err, np.eye(4))
    # sampling spacing is ~1.5 mm; the recovered pose must be far tighter than that
    assert t_mm < 0.1 and r_deg < 0.05
    assert result.converged and result.rmse_m < result.initial_rmse_m


def test_trimmed_icp_is_identity_on_aligned_clouds(tee_surface):
    target, normals = tee_surface
    result = trimmed_icp(target[::3], target, normals)
    t_mm, r_deg = pose_error(result.T_target_source, np.eye(4))
    assert t_mm < 1e-3 and r_deg < 1e-3


def test_trimmed_icp_rejects_tiny_inputs(tee_surface):
    target, normals = tee_surface
    with pytest.raises(ValueError, match="at least 6"):
        trimmed_icp(target[:3], target, normals)


def _l_extrusion(rng, length_m=0.12, noise_m=0.0003, normal_noise=0.05):
    """An L-section extrusion along y (two faces of a box seen from one side): nothing on it fixes
    a slide along y. Points carry sensor-like noise, normals estimation-like noise."""
    u = rng.uniform(0, 0.04, 4000)
    y = rng.uniform(-length_m / 2, length_m / 2, 4000)
    top = rng.random(4000) < 0.5
    points = np.where(top[:, None], np.c_[u, y, np.zeros_like(u)], np.c_[np.zeros_like(u), y, -u])
    normals = np.where(top[:, None], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0])
    normals = normals + rng.normal(0, normal_noise, normals.shape)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return points + rng.normal(0, noise_m, points.shape), normals


def test_a_slide_the_points_cannot_see_keeps_the_pose_it_came_with():
    rng = np.random.default_rng(4)
    target, normals = _l_extrusion(rng)
    source_true, _ = _l_extrusion(rng)
    # off by 2 mm across both faces, 5 mm along the extrusion and half a degree about it
    T_err = make_T(rpy_to_R(np.radians([0.0, 0.5, 0.0])), np.array([0.002, 0.005, -0.0015]))
    source = transform_points(T_err, source_true)
    free = trimmed_icp(source, target, normals, max_iterations=50)
    kept = trimmed_icp(source, target, normals, max_iterations=50, degenerate_ratio=0.01)
    residual = kept.T_target_source @ T_err  # identity where ICP could see the error
    # across the faces the error is gone to within the noise (normals 3 degrees off, points 0.3 mm)
    assert abs(residual[0, 3]) < 5e-5 and abs(residual[2, 3]) < 5e-5
    assert pose_error(make_T(residual[:3, :3], np.zeros(3)), np.eye(4))[1] < 0.1
    assert kept.converged and kept.weak_motions == 1 and free.weak_motions == 0
    # along the extrusion the points stay where they came from: the 5 mm error is kept, not fitted
    # to noise, while the unconstrained step creeps 3 mm along it in 50 iterations
    centre = source.mean(axis=0)

    def slide_m(T):
        return (transform_points(T, centre[None])[0] - centre)[1]

    assert abs(slide_m(kept.T_target_source)) < 5e-5
    assert abs(slide_m(free.T_target_source)) > 0.002


def test_a_well_constrained_cloud_takes_the_full_step_bit_for_bit(tee_surface):
    target, normals = tee_surface
    source = transform_points(
        make_T(rpy_to_R(np.radians([1.0, 0.0, -1.0])), [0.002, 0.0, 0.001]), target[::3]
    )
    free = trimmed_icp(source, target, normals)
    kept = trimmed_icp(source, target, normals, degenerate_ratio=0.01)
    assert np.array_equal(free.T_target_source, kept.T_target_source) and kept.weak_motions == 0


def test_the_kept_step_does_not_depend_on_where_the_base_frame_is():
    rng = np.random.default_rng(7)
    points, normals = _l_extrusion(rng)
    x = rng.normal(0, 1e-3, 6)  # a step (rotation vector, translation) about the origin
    offset = np.array([0.4, -0.3, 0.2])  # the same cloud 0.56 m from the origin
    # the same motion about the new origin: p + o -> R p + t + o = R (p + o) + t + o - R o
    x_moved = np.r_[x[:3], x[3:] - np.cross(x[:3], offset)]
    kept, weak = constrained_step(x, points, normals, 0.01)
    kept_moved, weak_moved = constrained_step(x_moved, points + offset, normals, 0.01)
    assert weak == weak_moved == 1 and not np.allclose(kept, x)  # the slide along y was removed
    np.testing.assert_allclose(kept_moved, np.r_[kept[:3], kept[3:] - np.cross(kept[:3], offset)], atol=1e-15)
