"""Scenario schema, YAML loading and validation.

A scenario is a tree of frozen dataclasses. Loading checks every key against the schema: an unknown
key, a wrong type, a value out of range or a malformed file raises ``ConfigError`` naming the key
path (``camera.fx``) and what was expected, before anything runs.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import types
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from scanbot.errors import ConfigError


@dataclass(frozen=True)
class PoseSpec:
    """A rigid transform given as translation (m) and URDF roll-pitch-yaw (degrees)."""

    translation_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class ObjectSpec:
    """An object from models/ placed on the table. Its height is found so that it rests on the
    table top; ``position_xy_m`` is where its bounding-box centre sits, in the base frame."""

    model: str = "pvc_tee"
    position_xy_m: tuple[float, float] = (0.55, 0.0)
    rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rgb: tuple[float, float, float] = (0.88, 0.88, 0.85)


@dataclass(frozen=True)
class TableSpec:
    """The table the robot stands on; its top is the plane z = 0 of the base frame."""

    size_xy_m: tuple[float, float] = (1.4, 1.2)
    center_xy_m: tuple[float, float] = (0.35, 0.0)
    rgb: tuple[float, float, float] = (0.18, 0.2, 0.23)


@dataclass(frozen=True)
class CameraSpec:
    """Pinhole RGB-D camera on the flange. Defaults follow an ASUS Xtion Pro at 640x480.

    MuJoCo renders square pixels with the principal point at the image centre, so ``fy`` must
    equal ``fx`` and ``cx``, ``cy`` (null = centre) must be ((width-1)/2, (height-1)/2).
    """

    width: int = 640
    height: int = 480
    fx: float = 570.3
    fy: float = 570.3
    cx: float | None = None
    cy: float | None = None
    min_range_m: float = 0.35
    max_range_m: float = 3.5
    rate_hz: float = 30.0
    T_tool_cam: PoseSpec = PoseSpec(translation_m=(0.0, -0.065, 0.035), rpy_deg=(0.0, 0.0, 0.0))


@dataclass(frozen=True)
class DepthNoiseSpec:
    """Structured-light depth noise; each part can be switched off (see scanbot/sim/camera.py)."""

    axial: bool = True
    axial_scale: float = 1.0
    lateral: bool = True
    quantization: bool = True
    baseline_m: float = 0.075
    subpixel: float = 0.125
    edge_dropout: bool = True
    edge_jump_m: float = 0.02
    grazing_dropout: bool = True
    grazing_angle_deg: float = 78.0
    random_dropout: float = 0.0


@dataclass(frozen=True)
class RgbNoiseSpec:
    enabled: bool = True
    sigma: float = 2.0


@dataclass(frozen=True)
class NoiseSpec:
    depth: DepthNoiseSpec = DepthNoiseSpec()
    rgb: RgbNoiseSpec = RgbNoiseSpec()


@dataclass(frozen=True)
class EncoderSpec:
    """The three misalignment sources the paper names, each switchable.

    Encoder readings lag the image by ``latency_s`` (PC-controller communication delay), carry
    Gaussian noise and are quantized to ``resolution_rad``; the camera vibrates on its mount.
    """

    noise: bool = True
    noise_std_rad: float = 2.0e-5
    quantization: bool = True
    resolution_rad: float = 3.835e-5  # 2*pi / 2**17 counts per turn
    latency: bool = True
    latency_s: float = 0.008
    vibration: bool = True
    vibration_amplitude_m: float = 2.0e-4
    vibration_amplitude_deg: float = 0.03
    vibration_frequencies_hz: tuple[float, ...] = (7.0, 11.0, 17.0)


@dataclass(frozen=True)
class TrajectorySpec:
    """Pre-scan trajectory: an arc of view poses around the object, all looking at its centre.

    Azimuth is measured in the base frame about the vertical through the object centre
    (0 deg = camera on the +x side); elevation is above the horizontal.
    """

    type: str = "arc"
    standoff_m: float = 0.45
    elevation_deg: float = 55.0
    azimuth_start_deg: float = 120.0
    azimuth_end_deg: float = 240.0
    waypoints: int = 25
    duration_s: float = 4.7
    settle_s: float = 0.3
    frames: int = 140
    keyframes: int = 15


@dataclass(frozen=True)
class RobotSpec:
    """Joint position servos with gravity compensation, like a UR controller's inner loop."""

    kp: tuple[float, ...] = (4000.0, 4000.0, 3000.0, 800.0, 800.0, 800.0)
    damping_ratio: float = 1.0
    timestep_s: float = 0.002
    ik_seed_rad: tuple[float, ...] = (0.0, -1.9, 1.9, -1.6, -1.5708, 0.0)


@dataclass(frozen=True)
class BoardSpec:
    """ChArUco calibration board lying on the table (cv2.aruco.CharucoBoard)."""

    squares_xy: tuple[int, int] = (7, 5)
    square_m: float = 0.04
    marker_m: float = 0.03
    dictionary: str = "DICT_5X5_100"
    center_xy_m: tuple[float, float] = (0.5, 0.0)
    yaw_deg: float = 0.0


@dataclass(frozen=True)
class CalibrationSpec:
    """Hand-eye calibration: the arm visits ``poses`` random views of the board (tilted up to
    ``max_tilt_deg`` from vertical, rolled up to ``max_roll_deg`` about the optical axis) and
    cv2.calibrateHandEye solves AX = XB with ``method``.

    The rest of the pipeline uses the estimate, or the truth when ``use_truth``; ``inject_error``
    is composed onto whichever is used (T_tool_cam @ inject_error), for sweeps.
    """

    board: BoardSpec = BoardSpec()
    poses: int = 15
    method: str = "park"
    distance_range_m: tuple[float, float] = (0.38, 0.55)
    max_tilt_deg: float = 35.0
    max_roll_deg: float = 60.0
    settle_s: float = 0.4
    min_corners: int = 8
    use_truth: bool = False
    inject_error: PoseSpec = PoseSpec()


@dataclass(frozen=True)
class SegmentationSpec:
    """Object segmentation by colour: HSV thresholds (OpenCV ranges: H 0-179, S and V 0-255), or
    null for the automatic default (Otsu on V, the bright component nearest the image centre)."""

    hsv_low: tuple[int, int, int] | None = None
    hsv_high: tuple[int, int, int] | None = None
    min_pixels: int = 50


@dataclass(frozen=True)
class ReconstructionSpec:
    """Multi-view reconstruction from the keyframes (paper §2.1)."""

    refine: bool = True
    bilateral_diameter_px: int = 7  # depth pre-filter (KinectFusion's bilateral); 0 = off
    bilateral_sigma_depth_m: float = 0.006
    bilateral_sigma_space_px: float = 3.5
    mask_erosion_px: int = 1
    icp_inlier_ratio: float = 0.8
    icp_min_improvement: float = 0.1  # relative RMSE drop needed to accept a correction
    anchor: str = "mean"  # where the ICP-consistent result sits: "mean" of the FK poses, or "first" frame
    icp_max_iterations: int = 30
    voxel_m: float = 0.0015
    sor_neighbors: int = 20
    sor_std_ratio: float = 2.0
    normal_radius_m: float = 0.006


@dataclass(frozen=True)
class Line2DSpec:
    """LINE-2D templates (views on an icosphere over the upper hemisphere, in-plane turns,
    distances; null distances = the trajectory's stand-off), matching, and RANSAC fusion."""

    subdivisions: int = 2
    min_elevation_deg: float = 20.0
    inplane_step_deg: float = 9.0
    distances_m: tuple[float, ...] | None = None
    similarity_threshold: float = 80.0
    matches_per_frame: int = 1  # RANSAC hypotheses: each frame's best match (the paper's)
    icp: bool = False
    ransac_translation_threshold_m: float = 0.01
    ransac_rotation_threshold_deg: float = 15.0  # about twice the template spacing
    ransac_min_inliers: int = 5


@dataclass(frozen=True)
class EstimationSpec:
    """Which estimators ``scanbot run`` runs, and the single-view frame (null = the middle
    keyframe)."""

    estimators: tuple[str, ...] = ("pca", "ppf", "line2d")
    single_keyframe: int | None = None
    line2d: Line2DSpec = Line2DSpec()
    fusion: tuple[str, ...] = ("ransac", "mpape", "particle", "hmm", "mhmm")


@dataclass(frozen=True)
class Scenario:
    name: str = "default"
    seed: int = 0
    objects: tuple[ObjectSpec, ...] = (ObjectSpec(),)
    table: TableSpec = TableSpec()
    camera: CameraSpec = CameraSpec()
    noise: NoiseSpec = NoiseSpec()
    encoders: EncoderSpec = EncoderSpec()
    trajectory: TrajectorySpec = TrajectorySpec()
    robot: RobotSpec = RobotSpec()
    calibration: CalibrationSpec = CalibrationSpec()
    segmentation: SegmentationSpec = SegmentationSpec()
    reconstruction: ReconstructionSpec = ReconstructionSpec()
    estimation: EstimationSpec = EstimationSpec()

    @property
    def target(self) -> ObjectSpec:
        """The object the scan is about: the first in ``objects``."""
        return self.objects[0]

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def fingerprint(self) -> str:
        """Hash of the full resolved scenario: equal fingerprints mean identical scans."""
        blob = json.dumps(self.to_dict(), sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:16]

    def replace(self, **changes: Any) -> Scenario:
        return dataclasses.replace(self, **changes)

    def scan_fingerprint(self) -> str:
        """Hash of what a scan depends on (not calibration, segmentation or reconstruction)."""
        d = self.to_dict()
        keys = ("seed", "objects", "table", "camera", "noise", "encoders", "trajectory", "robot")
        return hashlib.sha256(json.dumps({k: d[k] for k in keys}, sort_keys=True).encode()).hexdigest()[:16]

    def calibration_fingerprint(self) -> str:
        """Hash of what a hand-eye calibration depends on (not the objects or the scan path)."""
        keys = ("seed", "table", "camera", "noise", "encoders", "robot")
        d = self.to_dict()
        blob = {k: d[k] for k in keys}
        blob["calibration"] = {
            k: v for k, v in d["calibration"].items() if k not in ("use_truth", "inject_error")
        }
        return hashlib.sha256(json.dumps(blob, sort_keys=True).encode()).hexdigest()[:16]


HANDEYE_METHODS = ("tsai", "park", "horaud", "andreff", "daniilidis")


def _aruco():
    import cv2

    return cv2.aruco


# ---------------------------------------------------------------------------------------------
# Loading


def load_scenario(path: str | Path, *, seed: int | None = None) -> Scenario:
    """Load and validate a scenario YAML file; ``seed`` overrides the file's seed."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(
            f"scenario file {path} does not exist: pass a YAML file such as scenes/default.yaml"
        )
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path} is not valid YAML ({exc}); fix the syntax and run again") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path} must hold a mapping of scenario keys at the top level")
    data.setdefault("name", path.stem)
    scenario = scenario_from_dict(data, source=str(path))
    if seed is not None:
        scenario = scenario.replace(seed=_check_seed(seed, "--seed"))
    return scenario


def scenario_from_dict(data: dict, *, source: str = "scenario") -> Scenario:
    scenario = _build(Scenario, data, "", source)
    _check_semantics(scenario, source)
    return scenario


def _check_seed(seed: Any, where: str) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"{where} must be a non-negative integer, got {seed!r}")
    return seed


def _build(cls: type, data: Any, prefix: str, source: str) -> Any:
    if not isinstance(data, dict):
        where = f"'{prefix.rstrip('.')}'" if prefix else "the top level"
        raise ConfigError(f"{source}: {where} must be a mapping of keys, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    for key in data:
        if key not in names:
            close = difflib.get_close_matches(str(key), names, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise ConfigError(
                f"{source}: unknown key '{prefix}{key}'{hint}; valid keys here: {', '.join(names)}"
            )
    kwargs = {}
    for name in names:
        if name in data:
            kwargs[name] = _coerce(hints[name], data[name], f"{prefix}{name}", source)
    return cls(**kwargs)


def _coerce(tp: Any, value: Any, key: str, source: str) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return _build(tp, value, key + ".", source)
    if origin in (types.UnionType, typing.Union):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _coerce(args[0], value, key, source)
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{source}: '{key}' must be a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            if len(value) == 0:
                raise ConfigError(f"{source}: '{key}' must not be empty")
            return tuple(_coerce(args[0], v, f"{key}[{i}]", source) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{source}: '{key}' must be a list of {len(args)} values, got {value!r}")
        return tuple(
            _coerce(a, v, f"{key}[{i}]", source) for i, (a, v) in enumerate(zip(args, value, strict=True))
        )
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{source}: '{key}' must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{source}: '{key}' must be an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{source}: '{key}' must be a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{source}: '{key}' must be a string, got {value!r}")
        return value
    raise TypeError(f"unsupported schema type {tp} for {key}")  # a schema bug, not user input


def _require(ok: bool, source: str, message: str) -> None:
    if not ok:
        raise ConfigError(f"{source}: {message}")


def _check_semantics(s: Scenario, source: str) -> None:
    _check_seed(s.seed, f"{source}: 'seed'")
    c = s.camera
    _require(
        16 <= c.width <= 4096 and 16 <= c.height <= 4096,
        source,
        f"'camera.width' and 'camera.height' must be within 16..4096, got {c.width}x{c.height}",
    )
    _require(c.fx > 0, source, f"'camera.fx' must be positive, got {c.fx}")
    _require(
        abs(c.fy - c.fx) < 1e-9,
        source,
        f"'camera.fy' ({c.fy}) must equal 'camera.fx' ({c.fx}): MuJoCo renders square pixels",
    )
    for key, value, centre in (("cx", c.cx, (c.width - 1) / 2), ("cy", c.cy, (c.height - 1) / 2)):
        _require(
            value is None or abs(value - centre) < 1e-6,
            source,
            f"'camera.{key}' must be null or {centre} (the image centre, where MuJoCo puts the "
            f"principal point), got {value}",
        )
    _require(
        0 < c.min_range_m < c.max_range_m,
        source,
        "'camera.min_range_m' must be positive and below 'camera.max_range_m'",
    )
    _require(c.rate_hz > 0, source, f"'camera.rate_hz' must be positive, got {c.rate_hz}")
    d = s.noise.depth
    _require(d.axial_scale >= 0, source, "'noise.depth.axial_scale' must be >= 0")
    _require(
        d.baseline_m > 0 and d.subpixel > 0,
        source,
        "'noise.depth.baseline_m' and 'noise.depth.subpixel' must be positive",
    )
    _require(0 < d.grazing_angle_deg < 90, source, "'noise.depth.grazing_angle_deg' must be within (0, 90)")
    _require(0 <= d.random_dropout < 1, source, "'noise.depth.random_dropout' must be within [0, 1)")
    _require(s.noise.rgb.sigma >= 0, source, "'noise.rgb.sigma' must be >= 0")
    e = s.encoders
    for key in (
        "noise_std_rad",
        "resolution_rad",
        "latency_s",
        "vibration_amplitude_m",
        "vibration_amplitude_deg",
    ):
        _require(getattr(e, key) >= 0, source, f"'encoders.{key}' must be >= 0")
    _require(
        all(f > 0 for f in e.vibration_frequencies_hz),
        source,
        "'encoders.vibration_frequencies_hz' must all be positive",
    )
    t = s.trajectory
    _require(t.type == "arc", source, f"'trajectory.type' must be 'arc', got '{t.type}'")
    _require(t.standoff_m > 0, source, "'trajectory.standoff_m' must be positive")
    _require(0 < t.elevation_deg < 90, source, "'trajectory.elevation_deg' must be within (0, 90)")
    _require(t.waypoints >= 2, source, "'trajectory.waypoints' must be at least 2")
    _require(
        t.duration_s > 0 and t.settle_s >= 0,
        source,
        "'trajectory.duration_s' must be positive and 'trajectory.settle_s' >= 0",
    )
    _require(t.frames >= 1, source, "'trajectory.frames' must be at least 1")
    _require(
        1 <= t.keyframes <= t.frames,
        source,
        f"'trajectory.keyframes' must be within 1..frames ({t.frames}), got {t.keyframes}",
    )
    _require(
        t.duration_s * c.rate_hz >= t.frames - 1,
        source,
        f"'trajectory.frames' ({t.frames}) cannot be captured at {c.rate_hz} Hz in "
        f"{t.duration_s} s: raise 'trajectory.duration_s' or 'camera.rate_hz'",
    )
    r = s.robot
    _require(len(r.kp) == 6 and all(k > 0 for k in r.kp), source, "'robot.kp' must be 6 positive gains")
    _require(len(r.ik_seed_rad) == 6, source, "'robot.ik_seed_rad' must hold 6 joint angles")
    _require(r.damping_ratio > 0, source, "'robot.damping_ratio' must be positive")
    _require(0 < r.timestep_s <= 0.01, source, "'robot.timestep_s' must be within (0, 0.01]")
    _require(len(s.objects) >= 1, source, "'objects' must list at least one object")
    cal = s.calibration
    _require(
        cal.method in HANDEYE_METHODS,
        source,
        f"'calibration.method' must be one of {', '.join(HANDEYE_METHODS)}, got '{cal.method}'",
    )
    _require(cal.poses >= 3, source, "'calibration.poses' must be at least 3 (AX = XB needs 3 views)")
    lo, hi = cal.distance_range_m
    _require(0 < lo <= hi, source, "'calibration.distance_range_m' must be [low, high] with 0 < low <= high")
    _require(
        0 <= cal.max_tilt_deg < 80 and 0 <= cal.max_roll_deg <= 180,
        source,
        "'calibration.max_tilt_deg' must be within [0, 80) and 'calibration.max_roll_deg' within [0, 180]",
    )
    b = cal.board
    _require(
        b.squares_xy[0] >= 3 and b.squares_xy[1] >= 3,
        source,
        "'calibration.board.squares_xy' must be at least [3, 3]",
    )
    _require(
        0 < b.marker_m < b.square_m,
        source,
        "'calibration.board.marker_m' must be positive and smaller than 'calibration.board.square_m'",
    )
    _require(
        b.dictionary.startswith("DICT_") and hasattr(_aruco(), b.dictionary),
        source,
        f"'calibration.board.dictionary' must name a cv2.aruco dictionary such as DICT_5X5_100, got '{b.dictionary}'",
    )
    seg = s.segmentation
    _require(
        (seg.hsv_low is None) == (seg.hsv_high is None),
        source,
        "'segmentation.hsv_low' and 'segmentation.hsv_high' must be given together (or both null)",
    )
    if seg.hsv_low is not None:
        _require(
            all(0 <= v <= m for v, m in zip(seg.hsv_low + seg.hsv_high, (179, 255, 255) * 2, strict=True)),
            source,
            "'segmentation.hsv_low/high' must lie within H 0..179, S 0..255, V 0..255",
        )
    rc = s.reconstruction
    _require(
        0.1 <= rc.icp_inlier_ratio <= 1.0, source, "'reconstruction.icp_inlier_ratio' must be within [0.1, 1]"
    )
    _require(
        rc.voxel_m > 0 and rc.normal_radius_m > 0,
        source,
        "'reconstruction.voxel_m' and 'reconstruction.normal_radius_m' must be positive",
    )
    for i, o in enumerate(s.objects):
        _require(all(0 <= v <= 1 for v in o.rgb), source, f"'objects[{i}].rgb' must be within [0, 1]")
    _require(all(0 <= v <= 1 for v in s.table.rgb), source, "'table.rgb' must be within [0, 1]")
