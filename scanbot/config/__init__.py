"""Scenarios: every parameter of a run in one validated spec tree (see schema.py for the rules).

The specs sit in modules by pipeline stage (world, sensors, calibration, perception, estimators,
fusion); scenario.py composes them, loading.py reads and writes YAML and applies ``--set``.
"""

from scanbot.config.calibration import HANDEYE_METHODS, BoardSpec, CalibrationSpec
from scanbot.config.estimators import ESTIMATOR_SPECS, EstimationSpec, IcpSpec, Line2DSpec, PCASpec, PPFSpec
from scanbot.config.fusion import FUSION_SPECS, HMMSpec, MPAPESpec, ParticleSpec, RansacSpec
from scanbot.config.loading import (
    leaf_keys,
    load_scenario,
    parse_setting,
    parse_value,
    scenario_from_dict,
    to_yaml,
    with_setting,
)
from scanbot.config.perception import ReconstructionSpec, SegmentationSpec
from scanbot.config.scenario import Scenario
from scanbot.config.schema import SpecError, SpecTable
from scanbot.config.sensors import DepthNoiseSpec, EncoderSpec, NoiseSpec, RgbNoiseSpec
from scanbot.config.world import (
    CameraSpec,
    ClutterSpec,
    ObjectSpec,
    PoseSpec,
    RobotSpec,
    TableSpec,
    TrajectorySpec,
)

__all__ = [
    "ESTIMATOR_SPECS",
    "FUSION_SPECS",
    "HANDEYE_METHODS",
    "BoardSpec",
    "CalibrationSpec",
    "CameraSpec",
    "ClutterSpec",
    "DepthNoiseSpec",
    "EncoderSpec",
    "EstimationSpec",
    "HMMSpec",
    "IcpSpec",
    "SpecError",
    "Line2DSpec",
    "MPAPESpec",
    "NoiseSpec",
    "ObjectSpec",
    "PCASpec",
    "PPFSpec",
    "ParticleSpec",
    "PoseSpec",
    "RansacSpec",
    "ReconstructionSpec",
    "RgbNoiseSpec",
    "RobotSpec",
    "Scenario",
    "SegmentationSpec",
    "SpecTable",
    "TableSpec",
    "TrajectorySpec",
    "leaf_keys",
    "load_scenario",
    "parse_setting",
    "parse_value",
    "scenario_from_dict",
    "to_yaml",
    "with_setting",
]
