"""Sensor noise of a structured-light RGB-D camera (Kinect v1 / ASUS Xtion class).

Sources:
- Axial noise: C. V. Nguyen, S. Izadi, D. Lovell, "Modeling Kinect Sensor Noise for Improved 3D
  Reconstruction and Tracking", 3DIMPVT 2012, eq. (4): sigma_z(z, theta) = 0.0012 + 0.0019 (z - 0.4)^2
  + 0.0001 / sqrt(z) * theta^2 / (pi/2 - theta)^2 metres (z in metres, theta the incidence angle).
- Lateral noise: same paper, eq. (3): sigma_L(theta) = 0.8 + 0.035 theta / (pi/2 - theta) pixels.
- Disparity quantization: K. Khoshelham, S. O. Elberink, "Accuracy and Resolution of Kinect Depth
  Data", Sensors 2012: depth is z = f b / d with the disparity d quantized to 1/8 pixel, so the
  depth step grows as z^2 / (f b) / 8.
- Missing pixels at depth discontinuities and grazing angles, and the working range: the projector
  pattern is occluded or too distorted there (Khoshelham & Elberink, §3; Nguyen et al., §4).
- The realistic preset's additions (docs/realism.md): a fixed low-frequency distortion of the
  disparity, so a depth error growing as z^2 in a pattern fixed per device (Smisek et al. 2011;
  Herrera et al. 2012), and flying pixels: some pixels at an occluding edge return a depth between
  the two surfaces instead of none.
"""

from __future__ import annotations

import sys

import cv2
import numpy as np
from scipy.special import ndtri

from scanbot.config import CameraSpec, DepthNoiseSpec, RgbNoiseSpec
from scanbot.geometry.camera import Intrinsics


def nguyen_axial_sigma_m(z_m: np.ndarray, theta_rad: np.ndarray | float = 0.0) -> np.ndarray:
    """Nguyen et al. 2012 eq. (4), metres."""
    theta = np.minimum(np.asarray(theta_rad, dtype=np.float32), np.float32(np.radians(89.0)))
    z = np.maximum(np.asarray(z_m, dtype=np.float32), np.float32(1e-6))
    a = theta / (np.float32(np.pi / 2) - theta)
    return (
        np.float32(0.0012)
        + np.float32(0.0019) * (z - np.float32(0.4)) ** 2
        + np.float32(1e-4) / np.sqrt(z) * a * a
    )


def nguyen_lateral_sigma_px(theta_rad: np.ndarray) -> np.ndarray:
    """Nguyen et al. 2012 eq. (3), pixels."""
    theta = np.minimum(np.asarray(theta_rad, dtype=np.float32), np.float32(np.radians(89.0)))
    return np.float32(0.8) + np.float32(0.035) * theta / (np.float32(np.pi / 2) - theta)


def incidence_angle_rad(depth_m: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Angle between each pixel's viewing ray and the surface normal, from depth gradients.

    For P = z (x, y, 1) with x = (u - cx) / fx, y = (v - cy) / fy, the normal dP/du x dP/dv is
    parallel to (-gu, -gv, gu x + gv y + z) with gu = fx dz/du, gv = fy dz/dv, and its dot product
    with the ray (x, y, 1) is z, so cos(theta) = z / (|n| |ray|). pi/2 where there is no depth.
    """
    z = depth_m.astype(np.float32)
    # in place where it can be (300 k pixels a frame), each value computed as written in the
    # docstring's order: gu = fx * 0.5 (z[u+1] - z[u-1]), nz = (gu x + gv y) + z, ...
    gu = np.zeros_like(z)
    gv = np.zeros_like(z)
    np.subtract(z[:, 2:], z[:, :-2], out=gu[:, 1:-1])
    gu[:, 1:-1] *= np.float32(0.5)
    np.subtract(z[2:], z[:-2], out=gv[1:-1])
    gv[1:-1] *= np.float32(0.5)
    gu[:, 0], gu[:, -1] = gu[:, 1], gu[:, -2]
    gv[0], gv[-1] = gv[1], gv[-2]
    x, y, ray_norm = _ray_terms(intr)
    gu *= np.float32(intr.fx)
    gv *= np.float32(intr.fy)
    nz = gu * x
    nz += gv * y
    nz += z
    n_norm = gu * gu
    n_norm += gv * gv
    nz *= nz
    n_norm += nz
    np.sqrt(n_norm, out=n_norm)
    n_norm *= ray_norm
    with np.errstate(divide="ignore", invalid="ignore"):
        cos = np.divide(z, n_norm, out=n_norm)
    np.nan_to_num(cos, copy=False, nan=0.0)
    np.clip(cos, 0.0, 1.0, out=cos)
    theta = np.arccos(cos, out=cos)
    theta[z <= 0] = np.float32(np.pi / 2)
    return theta


_RAY_CACHE: dict[Intrinsics, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def _ray_terms(intr: Intrinsics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normalised image coordinates x (1, W), y (H, 1) and |(x, y, 1)| (H, W), float32, cached."""
    if intr not in _RAY_CACHE:
        x = ((np.arange(intr.width) - intr.cx) / intr.fx).astype(np.float32)[None, :]
        y = ((np.arange(intr.height) - intr.cy) / intr.fy).astype(np.float32)[:, None]
        _RAY_CACHE[intr] = (x, y, np.sqrt(x * x + y * y + 1).astype(np.float32))
    return _RAY_CACHE[intr]


# Inverse-CDF table of the standard normal at 2^16 equally likely levels: indexing it with uniform
# 16-bit integers draws N(0, 1) (tails cut at 4.3 sigma, variance 0.9997) several times faster
# than Generator.standard_normal, which matters at 0.3-0.9 M samples per frame. np.take gathers
# the same values as fancy indexing a third faster (0.5 against 0.8 ms for 0.3 M).
_NORMAL_LUT = ndtri((np.arange(65536) + 0.5) / 65536).astype(np.float32)


def uniform_u16(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """``rng.integers(0, 65536, size=shape, dtype=np.uint16)``: the same draws, leaving the
    same generator state, in half the time (0.9 against 1.9 ms for 0.9 M). numpy draws full-range
    uint16 as the bit generator's 32-bit outputs split in two, low half first, and PCG64 makes
    those from its 64-bit outputs the same way, so with no 32-bit half held over from an earlier
    draw (``has_uint32``) and a multiple of four draws, they are the raw outputs seen as uint16."""
    n = int(np.prod(shape))
    bits = rng.bit_generator
    if (
        n % 4 == 0
        and type(bits) is np.random.PCG64
        and sys.byteorder == "little"
        and not bits.state["has_uint32"]
    ):
        return bits.random_raw(n // 4).view(np.uint16).reshape(shape)
    return rng.integers(0, 65536, size=shape, dtype=np.uint16)


def standard_normal_fast(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Draws of N(0, 1), float32, from ``rng`` through the inverse-CDF table."""
    return np.take(_NORMAL_LUT, uniform_u16(rng, shape))


def apply_depth_noise(
    depth_m: np.ndarray,
    *,
    intr: Intrinsics,
    camera: CameraSpec,
    spec: DepthNoiseSpec,
    rng: np.random.Generator,
    distortion: np.ndarray | None = None,
) -> np.ndarray:
    """Noisy depth, shape (H, W) float32 metres, 0 = no measurement; ``depth_m`` is not changed.
    ``distortion`` is the device's unit-RMS pattern (scanbot/sim/device.py), scaled by
    ``spec.distortion_m`` at 1 m.

    Order: axial noise on the true surface, lateral jitter of where pixels sample it, the
    device's distortion, disparity quantization, then the dropouts (or flying pixels) and the
    working range.
    """
    clean = np.asarray(depth_m, dtype=np.float32)
    valid = clean > 0
    need_theta = spec.axial or spec.lateral or spec.grazing_dropout
    theta = incidence_angle_rad(clean, intr) if need_theta else None
    out = clean.copy()

    if spec.axial and spec.axial_scale > 0:
        sigma = nguyen_axial_sigma_m(clean, theta)
        sigma *= np.float32(spec.axial_scale)
        sigma *= standard_normal_fast(rng, clean.shape)
        out += sigma
        out[~valid] = 0.0

    if spec.lateral:
        # Jitter where each pixel samples the scene (nearest neighbour): ragged edges, and small
        # depth changes on slanted surfaces.
        sigma_px = nguyen_lateral_sigma_px(theta)
        h, w = clean.shape
        map_x = standard_normal_fast(rng, (h, w))
        map_x *= sigma_px
        map_x += np.arange(w, dtype=np.float32)[None, :]
        map_y = standard_normal_fast(rng, (h, w))
        map_y *= sigma_px
        map_y += np.arange(h, dtype=np.float32)[:, None]
        out = cv2.remap(out, map_x, map_y, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
        if spec.grazing_dropout:
            theta = cv2.remap(theta, map_x, map_y, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)

    if distortion is not None and spec.distortion_m > 0:
        out += np.float32(spec.distortion_m) * out * out * distortion  # 0 stays 0: no measurement

    if spec.quantization:
        fb = np.float32(intr.fx * spec.baseline_m)  # pixel * metre
        step = np.float32(spec.subpixel)
        measured = out > 0
        disparity = np.divide(fb, out, out=np.zeros_like(out), where=measured)
        np.rint(disparity / step, out=disparity)
        disparity *= step
        out = np.divide(fb, disparity, out=np.zeros_like(out), where=disparity > 0)

    drop = np.zeros(out.shape, dtype=bool)
    if spec.edge_dropout:
        # A pixel next to a jump in the true depth loses the projector pattern (shadowing).
        kernel = np.ones((3, 3), np.uint8)
        lo = cv2.erode(np.where(valid, clean, np.float32(1e3)), kernel)
        hi = cv2.dilate(clean, kernel)
        edge = (hi - lo) > np.float32(spec.edge_jump_m)
        if spec.flying_pixels > 0:
            # a pixel straddling the edge mixes the two surfaces' returns: a depth in between
            between = (
                edge & (lo < np.float32(1e3)) & (rng.random(out.shape, dtype=np.float32) < spec.flying_pixels)
            )
            mix = rng.random(out.shape, dtype=np.float32)
            out[between] = lo[between] + mix[between] * (hi[between] - lo[between])
            edge &= ~between
        drop |= edge
    if spec.grazing_dropout:
        drop |= theta > np.float32(np.radians(spec.grazing_angle_deg))
    if spec.random_dropout > 0:
        drop |= rng.random(out.shape, dtype=np.float32) < spec.random_dropout
    drop |= (out < camera.min_range_m) | (out > camera.max_range_m)
    out[drop] = 0.0
    return out


def apply_rgb_noise(rgb: np.ndarray, *, spec: RgbNoiseSpec, rng: np.random.Generator) -> np.ndarray:
    """Additive Gaussian sensor noise (sigma in 8-bit levels), clipped to uint8."""
    if not spec.enabled or spec.sigma <= 0:
        return rgb
    # rgb is integer, so round(rgb + n) = rgb + round(n): draw rounded noise from an integer table
    # and add it with saturation.
    table = np.rint(_NORMAL_LUT * np.float32(spec.sigma)).astype(np.int16)
    noise = np.take(table, uniform_u16(rng, rgb.shape))
    return cv2.add(rgb, noise, dtype=cv2.CV_8U)
