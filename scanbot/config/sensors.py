"""Specs of what the sensors get wrong: structured-light depth and RGB noise (scanbot/sim/noise.py)
and the encoder and mount errors the paper names (scanbot/sim/robot.py)."""

from __future__ import annotations

from dataclasses import dataclass

from scanbot.config.schema import non_negative, nonempty, param, positive, probability, within


@dataclass(frozen=True)
class DepthNoiseSpec:
    """Structured-light depth noise; each part can be switched off (see scanbot/sim/noise.py)."""

    axial: bool = True
    axial_scale: float = param(1.0, non_negative)
    lateral: bool = True
    quantization: bool = True
    baseline_m: float = param(0.075, positive)
    subpixel: float = param(0.125, positive)
    edge_dropout: bool = True
    edge_jump_m: float = param(0.02, positive)
    grazing_dropout: bool = True
    grazing_angle_deg: float = param(78.0, within(0, 90, open_lo=True, open_hi=True))
    random_dropout: float = param(0.0, within(0, 1, open_hi=True))
    # the device's fixed low-frequency depth distortion: RMS in metres at 1 m, growing as z^2
    # (a disparity error); its pattern is drawn from the scenario's device_seed
    distortion_m: float = param(0.0, non_negative)
    # share of the pixels at a depth jump that return a depth between the two surfaces (flying
    # pixels) instead of none
    flying_pixels: float = param(0.0, probability)


@dataclass(frozen=True)
class RgbNoiseSpec:
    enabled: bool = True
    sigma: float = param(2.0, non_negative)  # 8-bit levels


@dataclass(frozen=True)
class NoiseSpec:
    depth: DepthNoiseSpec = DepthNoiseSpec()
    rgb: RgbNoiseSpec = RgbNoiseSpec()


@dataclass(frozen=True)
class EncoderSpec:
    """The three misalignment sources the paper names, each switchable.

    Encoder readings lag the image by ``latency_s`` (PC-controller communication delay), carry
    Gaussian noise and are quantized to ``resolution_rad``; the camera vibrates on its mount.
    What the ``realistic`` preset adds (docs/realism.md): the reading's age varies by up to
    ``latency_jitter_s`` per frame (controller cycle against camera frame timing), the joint zeros
    of the kinematic model are off by a fixed ``joint_offset_std_deg`` per joint (drawn from the
    device_seed), and the tool misses each waypoint by an unmeasured offset up to
    ``repeatability_m`` (3 sigma per axis).

    Besides the reading reported with each image, the controller streams its joint readings at
    ``rate_hz`` (a UR's RTDE and ROS driver: 125 Hz on the CB3 series, 500 Hz on the e-Series),
    each received ``latency_s`` after it was taken; ``scanbot export-rosbag`` writes that stream
    as the bag's joint states.
    """

    noise: bool = True
    noise_std_rad: float = param(2.0e-5, non_negative)
    quantization: bool = True
    resolution_rad: float = param(3.835e-5, non_negative)  # 2*pi / 2**17 counts per turn
    latency: bool = True
    latency_s: float = param(0.008, non_negative)
    latency_jitter_s: float = param(0.0, non_negative)
    rate_hz: float = param(125.0, positive)
    joint_offset_std_deg: float = param(0.0, non_negative)
    repeatability_m: float = param(0.0, non_negative)
    vibration: bool = True
    vibration_amplitude_m: float = param(2.0e-4, non_negative)
    vibration_amplitude_deg: float = param(0.03, non_negative)
    vibration_frequencies_hz: tuple[float, ...] = param((7.0, 11.0, 17.0), nonempty, positive)
