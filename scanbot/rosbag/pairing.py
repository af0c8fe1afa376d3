"""Each colour image of a bag paired with its depth image and its joint reading
(docs/rosbag.md: the tolerances, and what is refused)."""

from __future__ import annotations

from bisect import bisect_left, bisect_right
from dataclasses import dataclass

import numpy as np

from scanbot.errors import BagError


@dataclass
class Pairing:
    colour_ns: list[int]
    depth_index: list[int]
    joints_rad: list[np.ndarray]
    dropped: int


def pair(found, spec) -> Pairing:
    """Each colour image's depth image and joint reading (``found``: read.BagContents); images
    outside the span of the joint stream (the recording's edges) are dropped, a gap beyond the
    tolerances is refused."""
    latency_ns = int(round(spec.joint_latency_s * 1e9))
    depth = sorted(range(len(found.depth_ns)), key=lambda i: found.depth_ns[i])
    depth_ns = [found.depth_ns[i] for i in depth]
    js = found.joint_ns
    kept, depth_index, joints, dropped = [], [], [], 0
    for ns in sorted(found.colour_ns):
        t = ns - latency_ns
        if (
            t < js[0]
            or t > js[-1]
            or ns < depth_ns[0] - spec.max_depth_offset_s * 1e9
            or ns > depth_ns[-1] + spec.max_depth_offset_s * 1e9
        ):
            dropped += 1
            continue
        k = bisect_left(depth_ns, ns)
        near = min((j for j in (k - 1, k) if 0 <= j < len(depth_ns)), key=lambda j: abs(depth_ns[j] - ns))
        offset_s = abs(depth_ns[near] - ns) / 1e9
        if offset_s > spec.max_depth_offset_s:
            raise BagError(
                f"colour and depth are out of step: the image at {(ns - found.start_ns) / 1e9:.3f} s has its "
                f"nearest depth image {offset_s * 1000:.1f} ms away, beyond rosbag.max_depth_offset_s "
                f"({spec.max_depth_offset_s * 1000:.0f} ms): record depth aligned to colour at the same rate"
            )
        i = bisect_right(js, t) - 1
        if js[i] == t:
            q = found.joint_q[i]
        else:
            gap_s = (js[i + 1] - js[i]) / 1e9
            if gap_s > spec.max_joint_gap_s:
                raise BagError(
                    f"the joint states have a gap of {gap_s * 1000:.0f} ms around the image at "
                    f"{(ns - found.start_ns) / 1e9:.3f} s, beyond rosbag.max_joint_gap_s "
                    f"({spec.max_joint_gap_s * 1000:.0f} ms): the arm's pose there is unknown"
                )
            a = (t - js[i]) / (js[i + 1] - js[i])
            q = (1.0 - a) * found.joint_q[i] + a * found.joint_q[i + 1]
        kept.append(ns)
        depth_index.append(depth[near])
        joints.append(q)
    if not kept:
        raise BagError("no colour image lies within the joint states' time span: the streams do not overlap")
    return Pairing(kept, depth_index, joints, dropped)
