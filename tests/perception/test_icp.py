import numpy as np
import pytest
import trimesh

from scanbot.calibration import pose_error
from scanbot.geometry.se3 import make_T, rpy_to_R, transform_points
from scanbot.models import get_model, load_mesh
from scanbot.perception.icp import trimmed_icp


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
