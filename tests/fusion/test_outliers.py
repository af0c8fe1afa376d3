"""Every fusion strategy against a known share of gross outliers, on a scan-like arc of views:
each must land on the truth (to the noise of one view), not between truth and outliers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from scanbot.config import FUSION_SPECS
from scanbot.fusion import STRATEGIES, ViewEstimates
from scanbot.geometry.se3 import look_at, make_T, rotation_distance
from tests.helpers import perturb

TRUTH = make_T(Rotation.from_euler("xyz", [0.1, -0.2, 2.4]).as_matrix(), np.array([0.55, 0.0, 0.03]))
DIAMETER_M = 0.13
NOISE_MM, NOISE_DEG = 0.5, 0.3


def arc_views(outlier_share: float, seed: int) -> list[ViewEstimates]:
    """24 views on a 120-degree arc above the object, each with one candidate: the truth with
    noise of ``NOISE_MM`` / ``NOISE_DEG``, or (a known share of them) a random pose within 5 cm."""
    rng = np.random.default_rng(seed)
    n = 24
    bad = set(rng.choice(n, size=round(outlier_share * n), replace=False).tolist())
    views = []
    for i, az in enumerate(np.radians(np.linspace(120, 240, n))):
        eye = TRUTH[:3, 3] + 0.45 * np.array(
            [np.cos(az) * np.cos(0.95), np.sin(az) * np.cos(0.95), np.sin(0.95)]
        )
        T_cam = look_at(eye, TRUTH[:3, 3])
        if i in bad:
            T = make_T(
                Rotation.random(random_state=rng).as_matrix(), TRUTH[:3, 3] + rng.uniform(-0.05, 0.05, 3)
            )
            score = rng.uniform(0.5, 0.9)
        else:
            T, score = perturb(TRUTH, rng, mm=NOISE_MM, deg=NOISE_DEG), rng.uniform(0.7, 0.95)
        views.append(ViewEstimates(i, i / 30, T_cam, [(T, float(score))]))
    return views


@pytest.mark.parametrize("share", [0.125, 0.25])
@pytest.mark.parametrize("name", sorted(STRATEGIES))
def test_each_strategy_lands_on_the_truth_among_outliers(name, share):
    result = STRATEGIES[name](FUSION_SPECS[name]()).fuse(
        arc_views(share, seed=11), symmetries=[np.eye(4)], diameter_m=DIAMETER_M, seed=2
    )
    assert result.T_base_obj is not None, result.no_estimate_reason
    trans_mm = np.linalg.norm(result.T_base_obj[:3, 3] - TRUTH[:3, 3]) * 1000
    rot_deg = np.degrees(rotation_distance(result.T_base_obj[:3, :3], TRUTH[:3, :3]))
    # one view's noise is ~0.9 mm / 0.5 deg in norm; an average pulled by one outlier (~25 mm /
    # ~100 deg away, weight 1/24) would be off by ~1 mm / ~4 deg: the bounds separate the two
    assert trans_mm < 2.0 and rot_deg < 1.5, (trans_mm, rot_deg)
