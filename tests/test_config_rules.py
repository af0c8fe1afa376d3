"""Every key of a scenario, against values that make no physical sense, written here by hand from
what each key means (not read from the schema): a rule dropped from a spec is caught here, and a
key added without a line here fails the coverage test. Each refusal must name its dotted key, and
its whole message is compared with the one stored in tests/data/config_messages.json (what the user
reads; rewrite it after a deliberate change with SCANBOT_UPDATE_GOLDEN=1). The checks that relate
two keys are tried on both sides of their limit."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from scanbot.config import Scenario, leaf_keys, with_setting
from scanbot.errors import ConfigError

MESSAGES = Path(__file__).parent / "data" / "config_messages.json"
UPDATE = os.environ.get("SCANBOT_UPDATE_GOLDEN") == "1"
SOURCE = "the test"  # with_setting's source leads every message; the key must come from the check

BOOL = "yes"  # a string where true/false is expected

# key: values that must be refused. Several values where one key has several rules.
INVALID: dict[str, list] = {
    "name": [""],
    "preset": ["lab", 3],
    "seed": [-1, 1.5],
    "device_seed": [-1, 0.5],
    "objects.0.model": ["", 3],
    "objects.0.position_xy_m": [[0.5], [0.5, 0.0, 0.0]],
    "objects.0.rpy_deg": [[0.0, 0.0]],
    "objects.0.rgb": [[1.2, 0.0, 0.0], [-0.1, 0.0, 0.0], [0.5, 0.5]],
    "clutter.count": [-1, 2.5],
    "clutter.models": ["pvc_tee", [3]],
    "clutter.spread_m": [0.0],
    "clutter.clearance_m": [-0.5, 2.0],
    "clutter.drop_height_m": [-0.01],
    "clutter.settle_s": [0.1, 60.0],
    "clutter.density_kg_m3": [0.0],
    "clutter.rgb": [[1.2, 0.0, 0.0], [0.5, 0.5]],
    "clutter.bin_size_xy_m": [[0.4, 0.0], [0.4], "wide"],
    "clutter.bin_wall_height_m": [0.0],
    "clutter.bin_wall_thickness_m": [-0.01],
    "clutter.bin_rgb": [[0.3, 0.3, 2.0]],
    "table.size_xy_m": [[0.0, 1.2], [-1.0, 1.2], [1.0]],
    "table.center_xy_m": [[0.3]],
    "table.rgb": [[0.2, 0.2, 1.5]],
    "lighting.diffuse_scale": [-0.5, 3.0],
    "lighting.light_specular": [-0.1, 1.5],
    "lighting.object_specular": [1.2],
    "lighting.object_shininess": [-0.2],
    "camera.width": [0, -640, 640.5],
    "camera.height": [0],
    "camera.fx": [0.0, -570.0],
    "camera.fy": [0.0],
    "camera.cx": [-1.0, 700.0],
    "camera.cy": [-1.0, 500.0],
    "camera.min_range_m": [-0.1],
    "camera.max_range_m": [0.0, 0.3],  # 0.3 < min_range_m
    "camera.rate_hz": [0.0, -30.0],
    "camera.focal_error_rel": [-0.003, 0.5],  # a 50 % focal error is no calibration
    "camera.principal_error_px": [-2.0, 100.0],
    "camera.T_tool_cam.translation_m": [[0.0, 0.0]],
    "camera.T_tool_cam.rpy_deg": [[0.0, 0.0, 0.0, 0.0]],
    "noise.depth.axial": [BOOL, 1],
    "noise.depth.axial_scale": [-1.0],
    "noise.depth.lateral": [BOOL],
    "noise.depth.quantization": [BOOL],
    "noise.depth.baseline_m": [0.0, -0.075],
    "noise.depth.subpixel": [0.0, -0.125],
    "noise.depth.edge_dropout": [BOOL],
    "noise.depth.edge_jump_m": [-0.02],
    "noise.depth.grazing_dropout": [BOOL],
    "noise.depth.grazing_angle_deg": [95.0, -5.0],
    "noise.depth.random_dropout": [1.5, -0.1],
    "noise.depth.distortion_m": [-0.002],
    "noise.depth.flying_pixels": [-0.3, 1.3],
    "noise.rgb.enabled": [BOOL],
    "noise.rgb.sigma": [-2.0],
    "encoders.noise": [BOOL],
    "encoders.noise_std_rad": [-2e-5],
    "encoders.quantization": [BOOL],
    "encoders.resolution_rad": [-1e-5],  # 0: no quantization
    "encoders.latency": [BOOL],
    "encoders.latency_s": [-0.008],
    "encoders.latency_jitter_s": [-0.008],
    "encoders.rate_hz": [0.0, -125.0],
    "rosbag.colour_topic": ["camera/color/image_raw", 3],
    "rosbag.depth_topic": ["/camera/depth image"],
    "rosbag.camera_info_topic": [4],
    "rosbag.joint_states_topic": ["joint_states"],
    "rosbag.tf_static_topic": ["tf_static"],
    "rosbag.tool_frame": [""],
    "rosbag.joint_latency_s": [-0.01],
    "rosbag.max_depth_offset_s": [0.0, -0.01],
    "rosbag.max_joint_gap_s": [0.0],
    "encoders.joint_offset_std_deg": [-0.05],
    "encoders.repeatability_m": [-0.0001],
    "encoders.vibration": [BOOL],
    "encoders.vibration_amplitude_m": [-0.0002],
    "encoders.vibration_amplitude_deg": [-0.03],
    "encoders.vibration_frequencies_hz": [[0.0, 11.0], [-7.0]],
    "trajectory.type": ["spiral"],
    "trajectory.standoff_m": [0.0, -0.45],
    "trajectory.elevation_deg": [95.0, -95.0],
    "trajectory.azimuth_start_deg": ["left"],
    "trajectory.azimuth_end_deg": ["right"],
    "trajectory.waypoints": [1, 0],
    "trajectory.duration_s": [0.0, -4.7],
    "trajectory.settle_s": [-0.3],
    "trajectory.frames": [0, 1e6],  # 1e6 frames: more than the camera can capture in duration_s
    "trajectory.keyframes": [0, 141],  # more than frames
    "robot.kp": [[0.0, 4000.0, 3000.0, 800.0, 800.0, 800.0], [4000.0, 4000.0]],
    "robot.damping_ratio": [-1.0],
    "robot.timestep_s": [0.0],
    "robot.ik_seed_rad": [[0.0, -1.9, 1.9]],
    "calibration.board.squares_xy": [[1, 5], [7]],
    "calibration.board.square_m": [0.0],
    "calibration.board.marker_m": [0.0, 0.05],  # 0.05 does not fit in a 0.04 m square
    "calibration.board.dictionary": ["DICT_NONE"],
    "calibration.board.center_xy_m": [[0.5]],
    "calibration.board.yaw_deg": ["north"],
    "calibration.poses": [2, 0],
    "calibration.method": ["magic"],
    "calibration.distance_range_m": [[0.55, 0.38], [0.0, 0.5], [0.4]],
    "calibration.max_tilt_deg": [-5.0, 95.0],
    "calibration.max_roll_deg": [-5.0, 200.0],
    "calibration.settle_s": [-0.4],
    "calibration.min_corners": [0, 3],  # a board pose needs at least 4 corners
    "calibration.use_truth": [BOOL],
    "calibration.inject_error.translation_m": [[0.0, 0.0]],
    "calibration.inject_error.rpy_deg": [[0.0]],
    "segmentation.hsv_low": [[0, 0], [0, 0, 300], ["h", 0, 0]],
    "segmentation.hsv_high": [[180, 255], [400, 255, 255]],
    "segmentation.min_pixels": [0, -50],
    "segmentation.grow_fraction": [-0.1, 1.5],
    "segmentation.method": ["edges", 1],
    "segmentation.depth_table_clearance_m": [0.0],
    "segmentation.depth_max_height_m": [0.0],
    "segmentation.depth_step_m": [-0.006],
    "segmentation.depth_join_gap_m": [0.0],
    "segmentation.depth_max_extent_m": [-0.1],
    "segmentation.depth_crease_deg": [-1.0, 200.0],
    "segmentation.table_z_m": ["low"],
    "reconstruction.refine": [BOOL],
    "reconstruction.bilateral_diameter_px": [-1],
    "reconstruction.bilateral_sigma_depth_m": [0.0, -0.006],
    "reconstruction.bilateral_sigma_space_px": [0.0],
    "reconstruction.mask_erosion_px": [-1],
    "reconstruction.icp_inlier_ratio": [0.0, 1.5],
    "reconstruction.icp_min_improvement": [-0.1, 1.0],
    "reconstruction.icp_degenerate_ratio": [-0.01, 1.0],
    "reconstruction.icp_max_rmse_m": [0.0, -0.005],
    "reconstruction.anchor": ["median_of_means"],
    "reconstruction.icp_max_iterations": [0],
    "reconstruction.voxel_m": [0.0, -0.0015],
    "reconstruction.sor_neighbors": [0],
    "reconstruction.sor_std_ratio": [0.0],
    "reconstruction.normal_radius_m": [0.0],
    "reconstruction.mask_consensus": [-0.1, 1.5],
    "estimation.estimators": [[], ["sift"], ["sift", "surf"], ["pca", "pca"], "pca"],
    "estimation.fusion": [["voting"], ["ransac", "ransac"]],
    "estimation.single_frame": [-1, "middle", 140],  # 140: the default scan has frames 0..139
    "estimation.candidates_per_view": [0],
    "estimation.model_spacing_m": [0.0],
    "estimation.workers": [0, 1000],
    "estimation.processes": [-1, 2],
    "fusion.ransac.translation_threshold_m": [0.0, -0.01],
    "fusion.ransac.rotation_threshold_deg": [0.0, 181.0],
    "fusion.ransac.min_inliers": [0],
    "fusion.mpape.views": [0],
    "fusion.mpape.top_k": [0],
    "fusion.mpape.sigma_translation_m": [0.0],
    "fusion.mpape.sigma_rotation_deg": [0.0],
    "fusion.particle.particles": [0],
    "fusion.particle.from_observations": [-1, 300],  # not below particles
    "fusion.particle.diffusion_m": [-0.001],
    "fusion.particle.diffusion_deg": [-0.5],
    "fusion.particle.observation_sigma_m": [0.0],
    "fusion.particle.converged_m": [0.0],
    "fusion.particle.converged_deg": [0.0],
    "fusion.hmm.azimuth_bins": [0],
    "fusion.hmm.elevation_bins": [0],
    "fusion.mhmm.azimuth_bins": [0],
    "fusion.mhmm.elevation_bins": [0],
}
# the ICP refinement's keys, the same for each estimator
for _name in ("pca", "ppf", "line2d"):
    INVALID.update(
        {
            f"estimators.{_name}.icp.enabled": [BOOL],
            f"estimators.{_name}.icp.coarse_fractions": [[0.0], [-0.1], []],  # of the diameter
            f"estimators.{_name}.icp.fine_fraction": [0.0, -0.02],
            f"estimators.{_name}.icp.quick_points": [0, 5],  # a pose needs 6 correspondences
            f"estimators.{_name}.icp.quick_iterations": [0],
            f"estimators.{_name}.icp.fine_points": [0, 5],
            f"estimators.{_name}.icp.fine_iterations": [0],
            f"estimators.{_name}.icp.inlier_ratio": [0.0, 1.5],
            f"estimators.{_name}.icp.max_normal_angle_deg": [0.0, 200.0],
            f"estimators.{_name}.icp.reseed_ratio_threshold": [0.0, 1.5],
        }
    )
INVALID.update(
    {
        "estimators.pca.sign_tolerance": [-0.02],
        "estimators.pca.flips": ["some"],
        "estimators.pca.axis_ratio_threshold": [0.0, 1.5, -0.2],
        "estimators.pca.visible_iterations": [-1, 1.5, "four"],
        "estimators.ppf.sampling_fraction": [0.0, 1.5],
        "estimators.ppf.angle_bins": [0, 2.5],
        "estimators.ppf.alpha_bins": [0],
        "estimators.ppf.reference_stride": [0],
        "estimators.ppf.max_entries_per_key": [0],
        "estimators.ppf.cluster_translation_fraction": [0.0],
        "estimators.ppf.cluster_rotation_deg": [0.0, 200.0],
        "estimators.ppf.refine_clusters": [0],
        "estimators.line2d.subdivisions": [-1, 9],
        "estimators.line2d.min_elevation_deg": [95.0, -95.0],
        "estimators.line2d.inplane_step_deg": [0.0, 400.0],
        "estimators.line2d.distances_m": [[], [0.0], [-0.4]],
        "estimators.line2d.similarity_threshold": [-1.0, 150.0],
        "estimators.line2d.max_occluded_fraction": [-0.1, 1.0],
        "estimators.line2d.matches_per_frame": [0],
    }
)

CASES = [(key, value) for key, values in INVALID.items() for value in values]

HSV_BOTH = {"hsv_low": [0, 0, 0], "hsv_high": [179, 255, 255]}  # a section: the two come together
# checks relating two keys: (settings applied first, key, value refused)
RELATED: list[tuple[dict, str, object]] = [
    # both HSV bounds given: each channel within H 0..179, S and V 0..255
    *[
        ({"segmentation": HSV_BOTH}, key, value)
        for key in ("segmentation.hsv_low", "segmentation.hsv_high")
        for value in ([180, 0, 0], [0, 256, 0], [0, 0, 256], [-1, 0, 0], [0, -1, 0])
    ],
    ({}, "segmentation.hsv_high", [179, 255, 255]),  # without hsv_low
    ({}, "camera.fy", 570.8),  # fx is 570.3: MuJoCo's pixels are square
    ({"camera": {"fx": 1e-9, "fy": 1e-9}}, "camera.fy", 2e-9),  # a difference of exactly the tolerance
    ({}, "camera.cx", 320.0),  # the centre of 640 columns is 319.5
    ({}, "camera.cy", 240.0),
    ({"camera.width": 320, "camera.height": 240}, "camera.cx", 319.5),  # the default's centre
    ({}, "camera.max_range_m", 0.35),  # equal to min_range_m
    ({}, "calibration.board.marker_m", 0.04),  # equal to square_m
    ({}, "calibration.board.dictionary", "CharucoBoard"),  # in cv2.aruco, but no dictionary
    ({"trajectory.duration_s": 5.0}, "trajectory.frames", 152),  # 5 s at 30 Hz: frames 0..150
    ({}, "trajectory.keyframes", 141),
    ({"trajectory.frames": 50}, "estimation.single_frame", 50),
]
# the same checks at their limit, accepted
ACCEPTED: list[tuple[dict, str, object]] = [
    ({"segmentation": HSV_BOTH}, "segmentation.hsv_low", [179, 255, 255]),
    ({"segmentation": HSV_BOTH}, "segmentation.hsv_high", [0, 0, 0]),
    ({}, "camera.fy", 570.3),
    ({}, "camera.cx", 319.5),
    ({}, "camera.cy", 239.5),
    ({"camera.width": 320, "camera.height": 240}, "camera.cx", 159.5),
    ({"camera.width": 320, "camera.height": 240}, "camera.cy", 119.5),
    ({}, "camera.max_range_m", 0.3501),
    ({}, "calibration.board.marker_m", 0.0399),
    ({}, "calibration.board.dictionary", "DICT_4X4_50"),
    ({}, "calibration.distance_range_m", [0.45, 0.45]),
    ({"trajectory.duration_s": 5.0}, "trajectory.frames", 151),
    ({}, "trajectory.keyframes", 140),
    ({"trajectory.frames": 50}, "estimation.single_frame", 49),
]


def _with(settings: dict) -> Scenario:
    """The default scenario with ``settings`` applied one after another."""
    scenario = Scenario()
    for k, v in settings.items():
        scenario = with_setting(scenario, k, v)
    return scenario


def _refusal(settings: dict, key: str, value) -> str:
    with pytest.raises(ConfigError) as info:
        with_setting(_with(settings), key, value, source=SOURCE)
    return str(info.value)


def _case_ids() -> set[str]:
    return {f"{k}={v}" for k, v in CASES} | {_case_id(*c) for c in RELATED}


@pytest.fixture(scope="module")
def messages():
    stored = json.loads(MESSAGES.read_text()) if MESSAGES.exists() else {}
    seen: dict[str, str] = {}
    yield stored, seen
    if UPDATE:  # the cases run now rewritten, the others kept, the ones gone dropped
        kept = {k: v for k, v in {**stored, **seen}.items() if k in _case_ids()}
        MESSAGES.write_text(json.dumps(dict(sorted(kept.items())), indent=1) + "\n")


def test_every_stored_message_belongs_to_a_case():
    stored = json.loads(MESSAGES.read_text())
    assert set(stored) == _case_ids(), "rewrite the messages: SCANBOT_UPDATE_GOLDEN=1"


def _check_message(messages, case: str, key: str, message: str) -> None:
    stored, seen = messages
    seen[case] = message
    # the message names the dotted key ('objects.0.rgb' as 'objects[0].rgb')
    shown = key.replace("objects.0", "objects[0]")
    assert message.startswith(f"{SOURCE}: "), message
    assert shown in message.removeprefix(f"{SOURCE}: "), message
    if not UPDATE:
        assert case in stored, f"no stored message for {case}: run with SCANBOT_UPDATE_GOLDEN=1"
        assert message == stored[case]


def test_every_key_of_a_scenario_has_its_invalid_values_here():
    keys = set(leaf_keys(Scenario().to_dict()))
    assert keys - set(INVALID) == set(), "add the new keys' invalid values to INVALID"
    assert set(INVALID) - keys == set(), "INVALID names keys the scenario no longer has"


@pytest.mark.parametrize(("key", "value"), CASES, ids=[f"{k}={v}" for k, v in CASES])
def test_an_invalid_value_is_refused_naming_its_key(messages, key, value):
    _check_message(messages, f"{key}={value}", key, _refusal({}, key, value))


def _case_id(settings: dict, key: str, value) -> str:
    return (
        ",".join(f"{k}={v}" for k, v in settings.items()) + (" then " if settings else "") + f"{key}={value}"
    )


@pytest.mark.parametrize(("settings", "key", "value"), RELATED, ids=[_case_id(*c) for c in RELATED])
def test_a_value_breaking_a_check_between_keys_is_refused_naming_its_key(messages, settings, key, value):
    _check_message(messages, _case_id(settings, key, value), key, _refusal(settings, key, value))


@pytest.mark.parametrize(("settings", "key", "value"), ACCEPTED, ids=[_case_id(*c) for c in ACCEPTED])
def test_a_value_at_the_limit_of_a_check_between_keys_is_accepted(settings, key, value):
    scenario = _with({**settings, key: value})
    section, _, leaf = key.rpartition(".")
    node = scenario
    for part in section.split("."):
        node = getattr(node, part)
    assert getattr(node, leaf) == (tuple(value) if isinstance(value, list) else value)
