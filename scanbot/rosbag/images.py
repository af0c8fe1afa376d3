"""Images in and out of ROS messages: colour as rgb8 (or bgr8, mono8, JPEG/PNG compressed),
depth as 16UC1 / mono16 in millimetres or 32FC1 in metres (REP 118), raw or compressedDepth
(image_transport's PNG behind a 12-byte header). Decoding uses rosbags-image and OpenCV; only the
compressedDepth header, which neither reads, is unpacked here."""

from __future__ import annotations

import struct

import cv2
import numpy as np

from scanbot.errors import BagError
from scanbot.lazy import lazy_module

rosbags_image = lazy_module("rosbags.image")

COLOUR_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8", "mono8")
DEPTH_ENCODINGS = ("16UC1", "mono16", "32FC1")
# compressed_depth_image_transport's ConfigHeader: int32 compression format, float32
# depthQuantA, float32 depthQuantB; then the PNG
DEPTH_HEADER = struct.Struct("<iff")


def colour_rgb(msg, topic: str) -> np.ndarray:
    """An image message's colour as (h, w, 3) uint8 RGB."""
    if hasattr(msg, "format"):  # CompressedImage: JPEG or PNG, as the driver's transport wrote it
        fmt = msg.format.lower()
        if not any(k in fmt for k in ("jpeg", "jpg", "png")):
            raise BagError(f"{topic}: compressed format {msg.format!r} is not JPEG or PNG")
        bgr = cv2.imdecode(np.asarray(msg.data, np.uint8), cv2.IMREAD_COLOR)
        if bgr is None:
            raise BagError(f"{topic}: a compressed colour image does not decode ({msg.format!r})")
        return np.ascontiguousarray(bgr[..., ::-1])
    if msg.encoding not in COLOUR_ENCODINGS:
        raise BagError(
            f"{topic}: colour encoding {msg.encoding!r} is not supported; use one of {', '.join(COLOUR_ENCODINGS)}"
        )
    return np.ascontiguousarray(rosbags_image.message_to_cvimage(msg, "rgb8"))


def depth_m(msg, topic: str) -> np.ndarray:
    """A depth message as (h, w) float32 metres, 0 where the sensor has no depth."""
    if hasattr(msg, "format"):
        return _compressed_depth(msg, topic)
    if msg.encoding not in DEPTH_ENCODINGS:
        raise BagError(
            f"{topic}: depth encoding {msg.encoding!r} is not supported; use 16UC1 (mm) or 32FC1 (m)"
        )
    raw = rosbags_image.message_to_cvimage(msg)
    return _metres(raw, msg.encoding)


def _metres(raw: np.ndarray, encoding: str) -> np.ndarray:
    if encoding == "32FC1":
        depth = raw.astype(np.float32, copy=True)
        depth[~np.isfinite(depth)] = 0.0  # drivers mark "no depth" with NaN
        return depth
    return raw.astype(np.float32) * np.float32(0.001)


def _compressed_depth(msg, topic: str) -> np.ndarray:
    fmt = msg.format.replace(" ", "")
    encoding = fmt.split(";")[0]
    if "compressedDepth" not in fmt or encoding not in ("16UC1", "32FC1"):
        raise BagError(
            f"{topic}: compressed depth format {msg.format!r} is not compressedDepth of 16UC1 or 32FC1"
        )
    if "rvl" in fmt.lower():
        raise BagError(f"{topic}: compressedDepth RVL is not supported; record it with png compression")
    data = bytes(msg.data)
    if len(data) <= DEPTH_HEADER.size:
        raise BagError(f"{topic}: a compressedDepth message is empty")
    _, quant_a, quant_b = DEPTH_HEADER.unpack_from(data)
    raw = cv2.imdecode(np.frombuffer(data, np.uint8, offset=DEPTH_HEADER.size), cv2.IMREAD_UNCHANGED)
    if raw is None or raw.dtype != np.uint16:
        raise BagError(f"{topic}: a compressedDepth image does not decode as 16-bit PNG")
    if encoding == "16UC1":
        return _metres(raw, encoding)
    # 32FC1 travels as quantized inverse depth: value = A / depth + B (0: no depth)
    valid = raw != 0
    depth = np.zeros(raw.shape, np.float32)
    depth[valid] = np.float32(quant_a) / (raw[valid].astype(np.float32) - np.float32(quant_b))
    return depth


def instance_ids(msg) -> np.ndarray:
    """A mono16 mask message (the simulator's truth) as (h, w) uint16 instance ids."""
    return np.asarray(rosbags_image.message_to_cvimage(msg)).astype(np.uint16)
