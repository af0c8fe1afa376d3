"""Regression values: the estimators, the fusion strategies, the depth noise and the metrics on
fixed synthetic inputs (no rendering), against the values stored in tests/data/golden.json.

A refactor or a speed-up must keep results bit-identical (timings aside), and these cases make
any change visible in seconds, including changes too small to fail an accuracy bound (a trimming
that keeps the wrong correspondences moves a refined pose by micrometres). A deliberate change
of behaviour regenerates the file and says why in its commit:

    SCANBOT_UPDATE_GOLDEN=1 .venv/bin/python -m pytest tests/test_golden.py
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np
import pytest

from scanbot.config import FUSION_SPECS, CameraSpec, DepthNoiseSpec, RgbNoiseSpec
from scanbot.estimators import model_cloud
from scanbot.evaluation.metrics import pose_errors
from scanbot.fusion import STRATEGIES
from scanbot.geometry.camera import Intrinsics
from scanbot.geometry.se3 import make_T, rpy_to_R, transform_points
from scanbot.models import get_model
from scanbot.sim.noise import apply_depth_noise, apply_rgb_noise
from tests.fusion.test_outliers import arc_views
from tests.helpers import cloud, make_estimator

GOLDEN = Path(__file__).parent / "data" / "golden.json"
UPDATE = os.environ.get("SCANBOT_UPDATE_GOLDEN") == "1"
ATOL = 1e-8  # metres and rotation-matrix entries: far below any behaviour change, above BLAS noise
T_TRUE = make_T(rpy_to_R(np.radians([10.0, -20.0, 140.0])), np.array([0.55, -0.02, 0.04]))


def noisy_partial_cloud(name: str, seed: int = 7):
    """What a camera above sees of the model at T_TRUE, with 0.5 mm of noise along the normals
    and 12 % of the points lifted 2-10 mm off the surface (flying pixels)."""
    model = model_cloud(get_model(name))
    rng = np.random.default_rng(seed)
    pts, nrm = transform_points(T_TRUE, model.points), model.normals @ T_TRUE[:3, :3].T
    seen = ((np.array([0.55, -0.02, 0.6]) - pts) * nrm).sum(1) > 0
    pts, nrm = pts[seen], nrm[seen]
    pts = pts + nrm * rng.normal(0, 0.0005, (len(pts), 1))
    bad = rng.random(len(pts)) < 0.12
    pts[bad] += nrm[bad] * rng.uniform(0.002, 0.01, (bad.sum(), 1))
    return cloud(pts, nrm)


def estimator_case(estimator: str, name: str) -> dict:
    est = make_estimator(estimator, name).estimate_cloud(noisy_partial_cloud(name))
    return {"T_base_obj": est.best.tolist(), "scores": [s for _, s in est.candidates]}


def fusion_case(strategy: str) -> dict:
    result = STRATEGIES[strategy](FUSION_SPECS[strategy]()).fuse(
        arc_views(0.25, seed=5), symmetries=[np.eye(4)], diameter_m=0.13, seed=2
    )
    return {"T_base_obj": result.T_base_obj.tolist(), "confidence": result.confidence}


def few_views_case(strategy: str) -> dict:
    """Three views only: the initial particles, the first transitions and the first groups still
    shape the result (over a long arc the observations take over). The first view also holds a
    weak wrong candidate, so that how the first particles are drawn matters."""
    views = arc_views(0.0, seed=8)[:3]
    wrong = views[0].candidates[0][0] @ make_T(rpy_to_R(np.radians([0.0, 0.0, 25.0])), np.array([0.01, 0, 0]))
    views[0].candidates = [*views[0].candidates, (wrong, 0.3)]
    result = STRATEGIES[strategy](FUSION_SPECS[strategy]()).fuse(
        views, symmetries=[np.eye(4)], diameter_m=0.13, seed=4
    )
    return {"T_base_obj": result.T_base_obj.tolist(), "confidence": result.confidence}


def noise_case(realistic: bool = False, holes: bool = False) -> dict:
    """The default depth noise on a slanted plane with a box in front; ``realistic`` adds the
    realistic preset's distortion (a fixed unit-RMS pattern here) and flying pixels, and random
    dropout, so that every step of apply_depth_noise runs; ``holes`` cuts pixels without depth
    into the image and adds random dropout alone (the edges beside a hole, the draws in order)."""
    intr = Intrinsics(width=160, height=120, fx=142.575, fy=142.575, cx=79.5, cy=59.5)
    u, v = np.meshgrid(np.arange(160), np.arange(120))
    depth = (0.6 + 0.002 * u + 0.001 * v).astype(np.float32)  # a slanted plane, 0.6-1.0 m
    depth[40:80, 60:100] -= 0.05  # a box in front of it: edges
    spec, distortion = DepthNoiseSpec(), None
    if realistic:
        spec = DepthNoiseSpec(distortion_m=0.002, flying_pixels=0.3, random_dropout=0.02)
        pattern = np.sin(u / 23.0) * np.cos(v / 17.0) + 0.3
        distortion = (pattern / np.sqrt(np.mean(pattern**2))).astype(np.float32)
    if holes:
        depth[10:30, 20:50] = 0.0
        depth[90:, 130:] = 0.0
        spec = DepthNoiseSpec(random_dropout=0.05)
    out = apply_depth_noise(
        depth, intr=intr, camera=CameraSpec(), spec=spec, rng=np.random.default_rng(3), distortion=distortion
    )
    return {
        "mean_m": float(out[out > 0].mean()),
        "std_residual_m": float((out - depth)[out > 0].std()),
        "dropped": int((out == 0).sum()),
        "samples_m": out[::17, ::23].ravel().tolist(),
    }


def rgb_noise_case() -> dict:
    """Sensor noise on a ramp from black to white: it saturates at both ends."""
    rgb = np.repeat(np.linspace(0, 255, 96).astype(np.uint8)[None, :, None], 3, axis=2).repeat(8, axis=0)
    out = apply_rgb_noise(rgb, spec=RgbNoiseSpec(sigma=2.0), rng=np.random.default_rng(5))
    diff = out.astype(int) - rgb
    return {
        "mean_diff": float(diff.mean()),
        "std_diff": float(diff.std()),
        "samples": out[::3, ::7, 0].ravel().tolist(),
    }


def aligned_surface_case() -> dict:
    """The reconstruction report's shape error: the noisy partial tee fitted to its mesh."""
    from scanbot.evaluation.surface import aligned_surface_distance_m
    from scanbot.models import load_mesh

    points = noisy_partial_cloud("pvc_tee").points_base
    d = aligned_surface_distance_m(load_mesh(get_model("pvc_tee")), T_TRUE, points)
    return {"mean_m": float(d.mean()), "max_m": float(d.max()), "samples_m": d[::97].tolist()}


def metrics_case() -> dict:
    info = get_model("pvc_tee")
    T_est = T_TRUE @ make_T(rpy_to_R(np.radians([3.0, -2.0, 7.0])), np.array([0.004, -0.002, 0.001]))
    K = np.array([[570.3, 0, 319.5], [0, 570.3, 239.5], [0, 0, 1.0]])
    T_cam_base = np.linalg.inv(make_T(rpy_to_R(np.radians([180.0, 0.0, 0.0])), np.array([0.55, 0.0, 0.5])))
    e = pose_errors(T_est, T_TRUE, points_obj=model_cloud(info).vertices, symmetries=info.symmetries(),
                    diameter_m=info.diameter_m, K=K, T_cam_base=T_cam_base)  # fmt: skip
    return dataclasses.asdict(e)


CASES = {
    **{
        f"estimator/{e}/{n}": (estimator_case, (e, n))
        for e, n in [("pca", "pvc_tee"), ("ppf", "pvc_elbow"), ("ppf", "pvc_valve")]
    },  # fmt: skip
    **{f"fusion/{s}": (fusion_case, (s,)) for s in sorted(STRATEGIES)},
    **{f"fusion-3-views/{s}": (few_views_case, (s,)) for s in sorted(STRATEGIES)},
    "noise/depth": (noise_case, ()),
    "noise/depth-realistic": (noise_case, (True,)),
    "noise/depth-holes": (noise_case, (False, True)),
    "noise/rgb": (rgb_noise_case, ()),
    "metrics/tee": (metrics_case, ()),
    "surface/aligned-tee": (aligned_surface_case, ()),
}


@pytest.fixture(scope="module")
def golden():
    stored = json.loads(GOLDEN.read_text()) if GOLDEN.exists() else {}
    yield stored
    if UPDATE:
        GOLDEN.parent.mkdir(parents=True, exist_ok=True)
        GOLDEN.write_text(json.dumps(stored, indent=1, sort_keys=True) + "\n")


def close(a, b, path="") -> list[str]:
    if isinstance(a, dict):
        if set(a) != set(b):
            return [f"{path}: keys {sorted(a)} != {sorted(b)}"]
        return [d for k in a for d in close(a[k], b[k], f"{path}.{k}")]
    if isinstance(a, list):
        if len(a) != len(b):
            return [f"{path}: {len(a)} values != {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b, strict=True)) for d in close(x, y, f"{path}[{i}]")]
    if isinstance(a, bool) or a is None or isinstance(a, str):
        return [] if a == b else [f"{path}: {a!r} != {b!r}"]
    return [] if abs(a - b) <= ATOL * max(1.0, abs(b)) else [f"{path}: {a!r} != {b!r} (stored)"]


@pytest.mark.parametrize("case", sorted(CASES))
def test_result_equals_the_stored_one(golden, case):
    fn, args = CASES[case]
    value = json.loads(json.dumps(fn(*args)))  # as stored: plain floats
    if UPDATE:
        golden[case] = value
        return
    assert case in golden, (
        f"no stored value for {case}: regenerate tests/data/golden.json (see the docstring)"
    )
    assert close(value, golden[case]) == []
