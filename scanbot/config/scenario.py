"""The scenario: one spec tree holding every parameter of a run, with the fingerprints that key
the caches (scan, calibration) and the rules that tie sections together."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from scanbot.config.calibration import CalibrationSpec
from scanbot.config.estimators import ESTIMATOR_SPECS, EstimationSpec
from scanbot.config.fusion import FUSION_SPECS
from scanbot.config.perception import ReconstructionSpec, SegmentationSpec
from scanbot.config.presets import PRESET_NAMES
from scanbot.config.rosbag import RosbagSpec
from scanbot.config.schema import (
    SpecError,
    SpecTable,
    at_least,
    nonempty,
    one_of,
    param,
    spec_table,
    to_plain,
)
from scanbot.config.sensors import EncoderSpec, NoiseSpec
from scanbot.config.world import (
    CameraSpec,
    ClutterSpec,
    LightingSpec,
    ObjectSpec,
    RobotSpec,
    TableSpec,
    TrajectorySpec,
)
from scanbot.io import digest

SCAN_SECTIONS = (
    "seed",
    "device_seed",
    "objects",
    "clutter",
    "table",
    "lighting",
    "camera",
    "noise",
    "encoders",
    "trajectory",
    "robot",
)
CALIBRATION_SECTIONS = ("seed", "device_seed", "table", "lighting", "camera", "noise", "encoders", "robot")


@dataclass(frozen=True)
class Scenario:
    name: str = param("default", nonempty)
    # the values applied before the scenario's own keys (scanbot/config/presets.py)
    preset: str = param("ideal", one_of(*PRESET_NAMES))
    seed: int = param(0, at_least(0))  # what changes between trials: noise, jitter, vibration
    device_seed: int = param(0, at_least(0))  # the cell's fixed errors, the same in every trial
    objects: tuple[ObjectSpec, ...] = param((ObjectSpec(),), nonempty)  # the first is the target
    clutter: ClutterSpec = ClutterSpec()  # distractors dropped around the target
    table: TableSpec = TableSpec()
    lighting: LightingSpec = LightingSpec()
    camera: CameraSpec = CameraSpec()
    noise: NoiseSpec = NoiseSpec()
    encoders: EncoderSpec = EncoderSpec()
    trajectory: TrajectorySpec = TrajectorySpec()
    robot: RobotSpec = RobotSpec()
    calibration: CalibrationSpec = CalibrationSpec()
    segmentation: SegmentationSpec = SegmentationSpec()
    reconstruction: ReconstructionSpec = ReconstructionSpec()
    estimation: EstimationSpec = EstimationSpec()
    estimators: SpecTable = spec_table(ESTIMATOR_SPECS)
    fusion: SpecTable = spec_table(FUSION_SPECS)
    rosbag: RosbagSpec = RosbagSpec()  # how a recorded bag is read (run --scan BAG)

    def check(self) -> None:
        t, c = self.trajectory, self.camera
        if t.duration_s * c.rate_hz < t.frames - 1:
            raise SpecError(
                "trajectory.frames",
                f"({t.frames}) cannot be captured at {c.rate_hz} Hz in {t.duration_s} s: raise "
                "'trajectory.duration_s' or 'camera.rate_hz'",
            )
        single = self.estimation.single_frame
        if single is not None and single >= t.frames:
            raise SpecError(
                "estimation.single_frame", f"must be a frame index below {t.frames}, got {single}"
            )

    @property
    def target(self) -> ObjectSpec:
        """The object the scan is about: the first in ``objects``."""
        return self.objects[0]

    def to_dict(self) -> dict:
        return to_plain(self)

    def fingerprint(self) -> str:
        """Hash of the full resolved scenario: equal fingerprints mean identical runs."""
        return digest(self.to_dict())

    def replace(self, **changes: Any) -> Scenario:
        return dataclasses.replace(self, **changes)

    def scan_fingerprint(self) -> str:
        """Hash of what a scan depends on (not calibration, segmentation or estimation)."""
        d = self.to_dict()
        # no clutter (no distractors, no bin) hashes as before the section existed: scans made
        # then stay valid
        empty = not self.clutter.count and self.clutter.bin_size_xy_m is None
        return digest({k: d[k] for k in SCAN_SECTIONS if k != "clutter" or not empty})

    def calibration_fingerprint(self) -> str:
        """Hash of what a hand-eye calibration depends on (not the objects or the scan path)."""
        d = self.to_dict()
        blob = {k: d[k] for k in CALIBRATION_SECTIONS}
        blob["calibration"] = {
            k: v for k, v in d["calibration"].items() if k not in ("use_truth", "inject_error")
        }
        return digest(blob)
