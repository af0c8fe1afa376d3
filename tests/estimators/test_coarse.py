"""Each estimator's own pose, before ICP: ICP would take a nearly right coarse pose to the same
minimum as a right one, so the estimators are checked with the refinement off."""

import numpy as np
import pytest

from scanbot.config import IcpSpec, PPFSpec
from scanbot.estimators import model_cloud
from scanbot.geometry.se3 import make_T, rpy_to_R, transform_points
from scanbot.models import get_model
from tests.helpers import cloud, errors, make_estimator

NO_ICP = IcpSpec(enabled=False)
T_TRUE = make_T(rpy_to_R(np.radians([10.0, -20.0, 140.0])), np.array([0.55, -0.02, 0.04]))


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SCANBOT_CACHE_DIR", str(tmp_path / "cache"))


def observed(name: str):
    info = get_model(name)
    model = model_cloud(info)
    return info, cloud(transform_points(T_TRUE, model.points[::3]), model.normals[::3] @ T_TRUE[:3, :3].T)


@pytest.mark.parametrize("name", ["pvc_valve", "pvc_tee", "pvc_junction_box", "pvc_elbow"])
def test_pca_table1_pose_of_a_full_cloud_is_right_before_icp(name):
    # the cloud is every third model point: its principal axes differ from the model's by the
    # subsampling only (< 1 deg on these shapes), and its centroid by well under a millimetre
    info, obs = observed(name)
    est = make_estimator("pca", name, icp=NO_ICP).estimate_cloud(obs)
    err = errors(est.best, T_TRUE, info)  # the first candidate is Table 1's pose
    assert err.rot_err_deg < 1.5 and err.trans_err_mm < 1.0, err


@pytest.mark.parametrize("name", ["pvc_valve", "pvc_tee", "pvc_junction_box", "pvc_elbow"])
def test_ppf_vote_of_a_full_cloud_is_right_before_icp(name):
    # PPF's resolution: alpha in bins of 360/alpha_bins = 12 deg, features in 180/angle_bins =
    # 6 deg, averaged over a pose cluster: a quarter of an alpha bin; translation within half
    # the feature distance step (sampling_fraction x diameter)
    spec = PPFSpec()
    info, obs = observed(name)
    est = make_estimator("ppf", name, icp=NO_ICP).estimate_cloud(obs)
    err = errors(est.best, T_TRUE, info)
    assert err.rot_err_deg < 360 / spec.alpha_bins / 4, err
    assert err.trans_err_mm < spec.sampling_fraction * info.diameter_m * 1000 / 2, err
