"""Presets: named sets of scenario values applied before a scenario's own keys, which override
them (``preset: realistic`` in a file, or ``--set preset=realistic``).

``ideal`` is scanbot's default simulator: the sensor noise of scanbot/sim/noise.py and the
encoder errors the paper names, with none of the cell's fixed errors. ``realistic`` adds what a
real eye-in-hand cell with a UR5 and an ASUS Xtion suffers; every value and its source is in
docs/realism.md, and none is tuned per object or to the paper's Table 2.
"""

from __future__ import annotations

import copy
from typing import Any

PRESETS: dict[str, dict[str, Any]] = {
    "ideal": {},
    "realistic": {
        "noise": {
            "depth": {
                # fixed low-frequency disparity distortion (Smisek et al. 2011, Herrera et al. 2012)
                "distortion_m": 0.002,
                # mixed depths at occluding edges instead of holes only
                "flying_pixels": 0.3,
            },
        },
        "encoders": {
            # UR CB3 real-time interface: a joint sample every 8 ms, so its age varies by 8 ms
            "latency_jitter_s": 0.008,
            # joint zero offsets of an uncalibrated UR kinematic model
            "joint_offset_std_deg": 0.05,
            # UR5 datasheet: pose repeatability +-0.1 mm
            "repeatability_m": 0.0001,
        },
        # a typical checkerboard calibration of the Xtion's colour camera
        "camera": {"focal_error_rel": 0.003, "principal_error_px": 2.0},
        # a mid-grey table, nearer the PVC's colour than the ideal's dark one (the paper's colour
        # segmentation needs "obvious color contrast"), and glossy PVC (tighter highlights)
        "table": {"rgb": [0.3, 0.3, 0.3]},
        "lighting": {"object_shininess": 0.8},
    },
}
PRESET_NAMES = tuple(PRESETS)

# The realistic preset's error sources, each the keys it sets (scripts/docs/error_budget.py switches
# them on one at a time; every key of the preset belongs to exactly one source).
REALISTIC_SOURCES: dict[str, tuple[str, ...]] = {
    "depth distortion": ("noise.depth.distortion_m",),
    "flying pixels": ("noise.depth.flying_pixels",),
    "encoder timing jitter": ("encoders.latency_jitter_s",),
    "joint offsets": ("encoders.joint_offset_std_deg",),
    "repeatability": ("encoders.repeatability_m",),
    "intrinsics error": ("camera.focal_error_rel", "camera.principal_error_px"),
    "lighting and table": ("table.rgb", "lighting.object_shininess"),
}


def preset_value(name: str, key: str) -> Any:
    """The value preset ``name`` gives the dotted ``key``."""
    node: Any = PRESETS[name]
    for part in key.split("."):
        node = node[part]
    return node


def merge(base: Any, over: Any) -> Any:
    """``over`` laid onto ``base``: mappings merge key by key, anything else is replaced."""
    if isinstance(base, dict) and isinstance(over, dict):
        out = copy.deepcopy(base)
        for key, value in over.items():
            out[key] = merge(base.get(key), value) if key in base else copy.deepcopy(value)
        return out
    return copy.deepcopy(over)


def difference(data: Any, base: Any) -> Any:
    """The parts of ``data`` that differ from ``base`` (mappings compared key by key, lists and
    values whole); an empty dict when nothing differs."""
    if isinstance(data, dict) and isinstance(base, dict):
        out = {}
        for key, value in data.items():
            if key not in base:
                out[key] = copy.deepcopy(value)
            elif isinstance(value, dict) and isinstance(base[key], dict):
                sub = difference(value, base[key])
                if sub:
                    out[key] = sub
            elif value != base[key]:
                out[key] = copy.deepcopy(value)
        return out
    return copy.deepcopy(data)
