"""Specs of the physical scene: the objects, the table, the camera on the flange, the robot's
servos and the scan trajectory. Lengths in metres, angles in degrees (as named)."""

from __future__ import annotations

from dataclasses import dataclass

from scanbot.config.schema import (
    SpecError,
    at_least,
    length,
    non_negative,
    nonempty,
    one_of,
    param,
    positive,
    probability,
    within,
)


@dataclass(frozen=True)
class PoseSpec:
    """A rigid transform given as translation (m) and URDF roll-pitch-yaw (degrees)."""

    translation_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class ObjectSpec:
    """An object from models/ placed on the table. Its height is found so that it rests on the
    table top; ``position_xy_m`` is where its bounding-box centre sits, in the base frame."""

    model: str = param("pvc_tee", nonempty)
    position_xy_m: tuple[float, float] = (0.55, 0.0)
    rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rgb: tuple[float, float, float] = param((0.88, 0.88, 0.85), probability)


@dataclass(frozen=True)
class ClutterSpec:
    """Distractors around the target (scanbot/sim/clutter.py, docs/clutter.md): ``count``
    catalogue models drawn from ``models`` (empty: every catalogue model but the target's),
    dropped at seeded spots within ``spread_m`` of the target's centre with their bounding
    circles ``clearance_m`` apart, and settled by MuJoCo's physics for ``settle_s``; with
    ``bin_size_xy_m``, inside a bin's walls."""

    count: int = param(0, at_least(0))
    models: tuple[str, ...] = ()
    spread_m: float = param(0.22, positive)  # of the distractors' centres from the target's
    # between bounding circles in the table plane; negative: they may overlap (objects dropped
    # onto others, leaning on the target, hiding it)
    clearance_m: float = param(0.005, within(-0.2, 1))
    drop_height_m: float = param(0.01, non_negative)  # each one's lowest point above the table
    settle_s: float = param(3.0, within(0.5, 30))  # of physics; the last 0.5 s must move nothing
    density_kg_m3: float = param(1000.0, positive)
    rgb: tuple[float, float, float] = param((0.88, 0.88, 0.85), probability)
    # an open box around the target: its inner size (x, y in the base frame), centred on the
    # target's bounding-box centre; None: no bin. The distractors drop inside it.
    bin_size_xy_m: tuple[float, float] | None = param(None, positive)
    bin_wall_height_m: float = param(0.08, positive)
    bin_wall_thickness_m: float = param(0.01, positive)
    bin_rgb: tuple[float, float, float] = param((0.3, 0.33, 0.38), probability)


@dataclass(frozen=True)
class TableSpec:
    """The table the robot stands on; its top is the plane z = 0 of the base frame."""

    size_xy_m: tuple[float, float] = param((1.4, 1.2), positive)
    center_xy_m: tuple[float, float] = (0.35, 0.0)
    rgb: tuple[float, float, float] = param((0.18, 0.2, 0.23), probability)


@dataclass(frozen=True)
class LightingSpec:
    """How the scene is lit and how glossy the objects are (MuJoCo's Phong terms, 0..1). The
    defaults are MuJoCo's own material (specular 0.5, shininess 0.5) under dim specular lights."""

    diffuse_scale: float = param(1.0, within(0, 2))
    light_specular: float = param(0.1, probability)
    object_specular: float = param(0.5, probability)
    object_shininess: float = param(0.5, probability)


@dataclass(frozen=True)
class CameraSpec:
    """Pinhole RGB-D camera on the flange. Defaults follow an ASUS Xtion Pro at 640x480.

    MuJoCo renders square pixels with the principal point at the image centre, so ``fy`` must
    equal ``fx`` and ``cx``, ``cy`` (null = centre) must be ((width-1)/2, (height-1)/2).
    """

    width: int = param(640, within(16, 4096))
    height: int = param(480, within(16, 4096))
    fx: float = param(570.3, positive)
    fy: float = param(570.3, positive)
    cx: float | None = None
    cy: float | None = None
    min_range_m: float = param(0.35, positive)
    max_range_m: float = param(3.5, positive)
    rate_hz: float = param(30.0, positive)
    # error of the intrinsics the pipeline believes (a calibration's), drawn from the device_seed:
    # relative standard deviation of fx and fy, and of cx, cy in pixels; the render stays exact
    focal_error_rel: float = param(0.0, within(0, 0.1))
    principal_error_px: float = param(0.0, within(0, 50))
    T_tool_cam: PoseSpec = PoseSpec(translation_m=(0.0, -0.065, 0.035), rpy_deg=(0.0, 0.0, 0.0))

    def check(self) -> None:
        if abs(self.fy - self.fx) >= 1e-9:
            raise SpecError(
                "fy", f"({self.fy}) must equal 'camera.fx' ({self.fx}): MuJoCo renders square pixels"
            )
        for key, value, centre in (
            ("cx", self.cx, (self.width - 1) / 2),
            ("cy", self.cy, (self.height - 1) / 2),
        ):
            if value is not None and abs(value - centre) >= 1e-6:
                raise SpecError(
                    key,
                    f"must be null or {centre} (the image centre, where MuJoCo puts the principal point), "
                    f"got {value}",
                )
        if self.min_range_m >= self.max_range_m:
            raise SpecError(
                "min_range_m", f"({self.min_range_m}) must be below 'camera.max_range_m' ({self.max_range_m})"
            )


@dataclass(frozen=True)
class RobotSpec:
    """Joint position servos with gravity compensation, like a UR controller's inner loop."""

    kp: tuple[float, ...] = param((4000.0, 4000.0, 3000.0, 800.0, 800.0, 800.0), length(6), positive)
    damping_ratio: float = param(1.0, positive)
    timestep_s: float = param(0.002, within(0, 0.01, open_lo=True))
    ik_seed_rad: tuple[float, ...] = param((0.0, -1.9, 1.9, -1.6, -1.5708, 0.0), length(6))


@dataclass(frozen=True)
class TrajectorySpec:
    """Pre-scan trajectory: an arc of view poses around the object, all looking at its centre.

    Azimuth is measured in the base frame about the vertical through the object centre
    (0 deg = camera on the +x side); elevation is above the horizontal.
    """

    type: str = param("arc", one_of("arc"))
    standoff_m: float = param(0.45, positive)
    elevation_deg: float = param(55.0, within(0, 90, open_lo=True, open_hi=True))
    azimuth_start_deg: float = 120.0
    azimuth_end_deg: float = 240.0
    waypoints: int = param(25, at_least(2))
    duration_s: float = param(4.7, positive)
    settle_s: float = param(0.3, non_negative)
    frames: int = param(140, at_least(1))
    keyframes: int = param(15, at_least(1))

    def check(self) -> None:
        if self.keyframes > self.frames:
            raise SpecError("keyframes", f"must be within 1..frames ({self.frames}), got {self.keyframes}")
