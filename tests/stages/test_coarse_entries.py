"""The ``coarse`` errors of result entries: the pose before ICP, judged like the entry itself; for
a fusion strategy, the same strategy over the views' candidates before ICP."""

from __future__ import annotations

import numpy as np
import pytest

from scanbot.config import Scenario
from scanbot.estimators import Estimate, model_cloud
from scanbot.fusion import ViewEstimates
from scanbot.geometry.se3 import make_T, rpy_to_R
from scanbot.models import get_model
from scanbot.stages.estimate import EstimationSetup, fuse_traced
from scanbot.stages.results import Truth, entry

T_TRUE = make_T(rpy_to_R(np.radians([0.0, 0.0, 30.0])), np.array([0.55, 0.0, 0.02]))
# 5 deg about z through the model origin, and 3 mm along x: the pvc_tee's symmetries (a half turn
# about its x axis) cannot undo a turn about z or a shift along x
OFF = make_T(rpy_to_R(np.radians([0.0, 0.0, 5.0])), np.array([0.003, 0.0, 0.0]))


@pytest.fixture(scope="module")
def truth():
    info = get_model("pvc_tee")
    cameras = {
        i: make_T(np.eye(3), np.array([0.55, 0.0, 0.5])) @ make_T(rpy_to_R([np.pi, 0, 0]), np.zeros(3))
        for i in range(8)
    }
    K = np.array([[285.0, 0, 160], [0, 285.0, 120], [0, 0, 1]])
    return Truth(T_TRUE, model_cloud(info), info.symmetries(), K, cameras, reference_frame=4)


def test_an_entry_judges_its_coarse_pose_like_itself(truth):
    est = Estimate([(T_TRUE, 0.9)], coarse=[T_TRUE @ OFF])
    out = entry(est, truth, frames=[4], points=100)
    assert out["rot_err_deg"] == pytest.approx(0.0, abs=1e-6) and out["trans_err_mm"] == pytest.approx(
        0.0, abs=1e-6
    )
    assert out["coarse"]["rot_err_deg"] == pytest.approx(5.0, abs=1e-9)
    assert out["coarse"]["trans_err_mm"] == pytest.approx(3.0, abs=1e-9)
    # not refined: the coarse errors are the entry's own
    plain = entry(Estimate([(T_TRUE @ OFF, 0.9)]), truth, frames=[4], points=100)
    assert plain["coarse"] == {"rot_err_deg": plain["rot_err_deg"], "trans_err_mm": plain["trans_err_mm"]}
    none = entry(Estimate([], no_estimate_reason="nothing"), truth, frames=[4], points=0)
    assert none["coarse"] == {"rot_err_deg": None, "trans_err_mm": None}


@pytest.mark.parametrize("strategy", ["ransac", "mpape", "particle", "hmm", "mhmm"])
def test_a_strategy_over_the_coarse_views_gives_the_coarse_errors(truth, strategy):
    # every view's refined candidate is the truth, its coarse one 5 deg / 3 mm off: each strategy
    # gives the truth from the refined views and the offset pose from the coarse ones
    # (the particle filter's estimate keeps part of its diffusion: diffusion_deg / diffusion_m)
    setup = EstimationSetup.of(Scenario())
    spec = setup.fusion["particle"]
    deg, mm = (spec.diffusion_deg, spec.diffusion_m * 1000) if strategy == "particle" else (1e-6, 1e-6)
    views = [ViewEstimates(i, i / 30, truth.T_base_cam_gt[i], [(T_TRUE, 0.9)]) for i in range(8)]
    coarse = [ViewEstimates(v.index, v.time_s, v.T_base_cam, [(T_TRUE @ OFF, 0.9)]) for v in views]
    out, _ = fuse_traced(strategy, views, setup, truth, coarse)
    assert out["rot_err_deg"] == pytest.approx(0.0, abs=deg) and out["trans_err_mm"] == pytest.approx(
        0.0, abs=mm
    )
    assert out["coarse"]["rot_err_deg"] == pytest.approx(5.0, abs=deg)
    assert out["coarse"]["trans_err_mm"] == pytest.approx(3.0, abs=mm)
    same, _ = fuse_traced(strategy, views, setup, truth)
    assert same["coarse"] == {"rot_err_deg": same["rot_err_deg"], "trans_err_mm": same["trans_err_mm"]}
