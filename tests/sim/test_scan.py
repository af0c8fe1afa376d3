"""The scan: determinism, encoder latency, ground truth, and what lands on disk."""

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from scanbot.geometry.se3 import rotation_distance
from scanbot.kinematics import ur5
from scanbot.scan_io import DEPTH_SCALE_M, load_scan
from scanbot.sim.scan import Scanner, keyframe_indices
from tests.conftest import tiny_scenario

NO_ERRORS = {"noise": False, "quantization": False, "latency": False, "vibration": False}


def collect(scenario):
    return list(Scanner(scenario).frames())


def test_same_seed_gives_identical_frames(tiny):
    a, b = collect(tiny), collect(tiny)
    for fa, fb in zip(a, b, strict=True):
        assert np.array_equal(fa.rgb, fb.rgb)
        assert np.array_equal(fa.depth_m, fb.depth_m)
        assert np.array_equal(fa.joints_rad, fb.joints_rad)
        assert np.array_equal(fa.T_base_cam_gt, fb.T_base_cam_gt)
    c = collect(tiny.replace(seed=tiny.seed + 1))
    assert not np.array_equal(a[2].depth_m, c[2].depth_m)


def test_encoder_latency_shifts_readings_by_the_configured_time():
    # 50 Hz camera: the frame period equals the 20 ms latency, so each reading is the previous
    # frame's true joint angles (both instants fall on physics steps).
    scenario = tiny_scenario(
        camera={"rate_hz": 50.0},
        encoders={**NO_ERRORS, "latency": True, "latency_s": 0.02},
        noise={"depth": {"lateral": False}, "rgb": {"enabled": False}},
    )
    frames = collect(scenario)
    assert all(np.isclose(f.time_s - p.time_s, 0.02) for p, f in zip(frames, frames[1:], strict=False))
    for prev, frame in zip(frames, frames[1:], strict=False):
        np.testing.assert_allclose(frame.joints_rad, prev.joints_true_rad, atol=1e-12)
    moving = np.abs(frames[-1].joints_true_rad - frames[-2].joints_true_rad).max()
    assert moving > 1e-3  # the arm moves, so the shift is observable


def test_without_error_sources_encoders_give_the_true_camera_pose():
    frames = collect(tiny_scenario(encoders=NO_ERRORS))
    for f in frames:
        assert np.array_equal(f.joints_rad, f.joints_true_rad)
        T = ur5().fk(f.joints_rad) @ Scanner(tiny_scenario(encoders=NO_ERRORS)).world.T_tool_cam
        assert np.linalg.norm(T[:3, 3] - f.T_base_cam_gt[:3, 3]) < 1e-9
        assert rotation_distance(T[:3, :3], f.T_base_cam_gt[:3, :3]) < 1e-9


def test_vibration_moves_the_camera_off_the_flange_pose():
    scenario = tiny_scenario(encoders={**NO_ERRORS, "vibration": True, "vibration_amplitude_m": 5e-4})
    scanner = Scanner(scenario)
    offsets = []
    for f in scanner.frames():
        T = ur5().fk(f.joints_true_rad) @ scanner.world.T_tool_cam
        offsets.append(np.linalg.norm(T[:3, 3] - f.T_base_cam_gt[:3, 3]))
    assert 1e-5 < max(offsets) < 2e-3


def test_encoder_quantization_and_noise():
    scenario = tiny_scenario(encoders={**NO_ERRORS, "quantization": True, "noise": True})
    res = scenario.encoders.resolution_rad
    for f in collect(scenario):
        counts = f.joints_rad / res
        assert np.allclose(counts, np.round(counts), atol=1e-6)
        assert np.abs(f.joints_rad - f.joints_true_rad).max() < res + 6 * scenario.encoders.noise_std_rad


def test_keyframes_are_evenly_spaced():
    assert keyframe_indices(140, 15) == [round(x) for x in np.linspace(0, 139, 15)]
    assert keyframe_indices(5, 1) == [0]


def test_scan_directory_round_trip(tiny_scan_dir, tiny):
    scan = load_scan(tiny_scan_dir)
    meta = scan.meta
    assert meta["fingerprint"] == tiny.scan_fingerprint()
    assert len(meta["frames"]) == tiny.trajectory.frames
    assert [f["index"] for f in meta["frames"] if f["keyframe"]] == meta["keyframes"]
    assert np.allclose(np.asarray(meta["intrinsics"]["K"]), scan.intrinsics.K)
    fresh = collect(tiny)
    for i in (0, len(fresh) - 1):
        loaded = scan.load_frame(i)
        assert np.array_equal(loaded.rgb, fresh[i].rgb)
        assert np.array_equal(loaded.mask, fresh[i].mask)
        assert np.abs(loaded.depth_m - fresh[i].depth_m).max() <= DEPTH_SCALE_M / 2 + 1e-6
        assert np.allclose(loaded.joints_rad, fresh[i].joints_rad, atol=0)
        assert np.allclose(loaded.T_base_cam_gt, fresh[i].T_base_cam_gt, atol=0)
    leftovers = [p.name for p in tiny_scan_dir.parent.iterdir() if p.name.startswith(".")]
    assert leftovers == []


def test_rerun_recording_verifies(tiny_scan_dir):
    rrd = tiny_scan_dir.parent / "tiny.rrd"
    assert rrd.stat().st_size > 100_000
    rerun = Path(__import__("sys").executable).parent / "rerun"
    result = subprocess.run(
        [str(rerun), "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    listing = subprocess.run(
        [str(rerun), "rrd", "print", str(rrd)], capture_output=True, text=True, timeout=120
    )
    for entity in (
        "/world/robot",
        "/world/robot/joint_transforms",
        "/world/camera/image/rgb",
        "/world/camera/image/depth",
        "/world/camera/image/mask",
        "/world/camera_gt",
        "/world/table",
    ):
        assert f" - {entity}" in listing.stdout


@pytest.mark.parametrize("field", ["joints_rad", "T_base_cam_gt", "T_base_obj_gt", "time_s"])
def test_scan_json_frames_carry_the_required_fields(tiny_scan_dir, field):
    meta = json.loads((tiny_scan_dir / "scan.json").read_text())
    assert all(field in f for f in meta["frames"])
    assert "intrinsics" in meta


def test_rerun_all_frames_puts_depth_and_masks_on_every_frame(tmp_path, tiny):
    import rerun.chunk as rc

    from scanbot.commands import scan

    rrd = tmp_path / "all.rrd"
    scan(tiny, tmp_path / "scan", rerun_path=rrd, rerun_all_frames=True, progress=False)
    stamped: dict[str, set[int]] = {}
    for c in rc.RrdReader(rrd).stream():
        if not c.is_static and c.entity_path.startswith("/world/camera/image/"):
            stamped.setdefault(c.entity_path, set()).update(c.to_record_batch().column("frame").to_pylist())
    frames = set(range(tiny.trajectory.frames))
    assert len(frames) > len(keyframe_indices(tiny.trajectory.frames, tiny.trajectory.keyframes))
    for sub in ("rgb", "depth", "mask"):
        assert stamped[f"/world/camera/image/{sub}"] == frames, sub
