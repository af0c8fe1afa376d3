"""Each estimator's own pose, before ICP: ICP would take a nearly right coarse pose to the same
minimum as a right one, so the estimators are checked with the refinement off."""

import numpy as np
import pytest

from scanbot.config import IcpSpec, PPFSpec
from scanbot.geometry.se3 import make_T, rpy_to_R
from tests.helpers import errors, make_estimator, posed_cloud

NO_ICP = IcpSpec(enabled=False)
T_TRUE = make_T(rpy_to_R(np.radians([10.0, -20.0, 140.0])), np.array([0.55, -0.02, 0.04]))


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SCANBOT_CACHE_DIR", str(tmp_path / "cache"))


def observed(name: str):
    return posed_cloud(name, T_TRUE, stride=3)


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


@pytest.mark.parametrize("name", ["pca", "ppf"])
def test_with_icp_each_candidate_keeps_the_pose_it_started_from(name):
    # ICP starts from the estimator's own candidates: each refined candidate's coarse pose is one
    # of the no-ICP candidates, bit for bit, and ICP brings the winner closer than it started
    info, obs = observed("pvc_tee")
    raw = make_estimator(name, "pvc_tee", icp=NO_ICP).estimate_cloud(obs)
    est = make_estimator(name, "pvc_tee").estimate_cloud(obs)
    assert len(est.coarse) == len(est.candidates)
    starts = [T for T, _ in raw.candidates]
    for T in est.coarse:
        assert any(np.array_equal(T, S) for S in starts)
    assert [T for T, _ in est.coarse_candidates] == est.coarse
    assert [s for _, s in est.coarse_candidates] == [s for _, s in est.candidates]
    before, after = errors(est.coarse[0], T_TRUE, info), errors(est.best, T_TRUE, info)
    assert after.rot_err_deg < 0.2 and after.trans_err_mm < 0.2, after
    assert after.trans_err_mm < before.trans_err_mm or after.rot_err_deg < before.rot_err_deg


def test_without_icp_the_candidates_are_their_own_coarse_poses():
    _, obs = observed("pvc_tee")
    est = make_estimator("ppf", "pvc_tee", icp=NO_ICP).estimate_cloud(obs)
    assert est.coarse == [] and est.coarse_candidates == est.candidates
    # the votes' details come without ICP too (the ICP figures do not)
    assert est.details["clusters"] >= 1 and "icp_fitness" not in est.details
