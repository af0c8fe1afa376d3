"""A recorded ROS 2 bag (a rosbag2 folder with an MCAP or SQLite file, or a bare .mcap) read as a
scanbot scan, so that ``run`` / ``reconstruct --scan BAG`` process a real cell's recording.

Each colour image becomes a frame: paired with the nearest depth image, with the joint states
interpolated at its stamp (less the scenario's ``rosbag.joint_latency_s``), with the intrinsics of
the camera info and the hand-eye transform of /tf_static. The catalogue and the target come from
the scenario. The simulator's ground-truth topics, where the bag has them (a bag scanbot
exported), give the frames their truth; a real cell's bag has none, and its frames carry none.
Everything is checked before any frame is written: a missing topic, streams out of step, joint
names that are not the UR's, an encoding scanbot does not decode.
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scanbot import __version__
from scanbot.config import Scenario
from scanbot.errors import BagError
from scanbot.geometry.camera import Intrinsics
from scanbot.geometry.se3 import R_from_quat_wxyz, inv_T, make_T, rotation_angle
from scanbot.io import digest
from scanbot.lazy import lazy_module
from scanbot.progress import status
from scanbot.robot_description import JOINT_NAMES
from scanbot.rosbag import topics as tp
from scanbot.rosbag.images import colour_rgb, depth_m, instance_ids
from scanbot.rosbag.pairing import Pairing, pair
from scanbot.scan_io import DEPTH_SCALE_M, SCAN_FORMAT, ScanWriter
from scanbot.sim.scan import Frame, keyframe_indices

highlevel = lazy_module("rosbags.highlevel")

RECORDED = "recorded"  # scan.json's key for what the bag said: its path, topics, hand-eye


def is_rosbag(path: Path) -> bool:
    """A rosbag2 folder (metadata.yaml) or a bare MCAP / SQLite bag file."""
    path = Path(path)
    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    return path.is_file() and path.suffix in (".mcap", ".db3")


def recorded_handeye(meta: dict) -> dict:
    """A recorded scan's hand-eye transform (from the bag's /tf_static) as a calibration: its
    error against the truth where the bag has it."""
    T = np.asarray(meta[RECORDED]["T_tool_cam"])
    true = meta.get("T_tool_cam_true")
    error = None if true is None else inv_T(np.asarray(true)) @ T
    return {
        "T_tool_cam": T.tolist(),
        "T_tool_cam_true": T.tolist() if true is None else true,
        "method": "recorded",
        "fingerprint": digest({"recorded": T.tolist()}),
        "error_translation_mm": None if error is None else float(np.linalg.norm(error[:3, 3]) * 1000),
        "error_rotation_deg": None if error is None else float(np.degrees(rotation_angle(error[:3, :3]))),
    }


def _rosbag2_path(bag: Path, spare: Path) -> Path:
    """The path to hand rosbags: it takes any path ending in .bag for a ROS 1 file, so a rosbag2
    folder named so (out/default.bag) is passed by a link of another name in ``spare``."""
    if bag.is_dir() and bag.suffix == ".bag":
        link = spare / "rosbag2"
        link.symlink_to(bag.resolve(), target_is_directory=True)
        return link
    return bag


def _ns(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _T(q, p) -> np.ndarray:
    """A Quaternion and a Point / Vector3 message as a 4x4 transform."""
    return make_T(R_from_quat_wxyz(np.array([q.w, q.x, q.y, q.z])), np.array([p.x, p.y, p.z]))


@dataclass
class BagContents:
    """What the first pass over the bag found (everything but the images' pixels)."""

    topics: tp.TopicMap
    start_ns: int
    colour_ns: list[int] = field(default_factory=list)
    depth_ns: list[int] = field(default_factory=list)
    joint_ns: list[int] = field(default_factory=list)
    joint_q: list[np.ndarray] = field(default_factory=list)
    info: object = None
    colour_frame: str = ""
    static_tf: dict[str, tuple[str, np.ndarray]] = field(default_factory=dict)  # child -> (parent, T)
    truth: dict = field(default_factory=dict)
    truth_camera: dict[int, np.ndarray] = field(default_factory=dict)
    truth_objects: dict[int, list[np.ndarray]] = field(default_factory=dict)
    truth_joints: dict[int, np.ndarray] = field(default_factory=dict)


def _joint_order(names: list[str], topic: str) -> list[int]:
    """Where each of the UR's joints sits in a JointState (names may carry a tf prefix)."""
    order = []
    for joint in JOINT_NAMES:
        hits = [
            i for i, n in enumerate(names) if n == joint or n.endswith(f"_{joint}") or n.endswith(f"/{joint}")
        ]
        if len(hits) != 1:
            raise BagError(
                f"{topic}: joint names {names} are not the UR's ({', '.join(JOINT_NAMES)}, each once, a "
                "prefix allowed): record the arm's joint_state_broadcaster"
            )
        order.append(hits[0])
    return order


def survey(reader, spec) -> BagContents:
    """The first pass: topics, stamps, joint states, camera info, static transforms, truth."""
    topics = {c.topic: c.msgtype for c in reader.connections}
    tm = tp.resolve(spec, topics)
    found = BagContents(topics=tm, start_ns=int(reader.start_time))
    wanted = {tm.colour, tm.depth, tm.camera_info, tm.joint_states, tm.tf_static, tp.TRUTH_SCAN,
              tp.TRUTH_CAMERA, tp.TRUTH_OBJECTS, tp.TRUTH_JOINTS}  # fmt: skip
    conns = [c for c in reader.connections if c.topic in wanted]
    order = None
    for conn, _, raw in reader.messages(connections=conns):
        msg = reader.deserialize(raw, conn.msgtype)
        topic = conn.topic
        if topic == tm.colour:
            found.colour_ns.append(_ns(msg.header))
            found.colour_frame = found.colour_frame or msg.header.frame_id
        elif topic == tm.depth:
            found.depth_ns.append(_ns(msg.header))
        elif topic == tm.joint_states:
            order = order or _joint_order(list(msg.name), topic)
            if len(msg.position) < len(msg.name):
                raise BagError(
                    f"{topic}: a message has {len(msg.position)} positions for {len(msg.name)} names"
                )
            found.joint_ns.append(_ns(msg.header))
            found.joint_q.append(np.asarray(msg.position, float)[order])
        elif topic == tm.camera_info:
            found.info = found.info or msg
        elif topic == tm.tf_static:
            for t in msg.transforms:
                found.static_tf[t.child_frame_id] = (
                    t.header.frame_id,
                    _T(t.transform.rotation, t.transform.translation),
                )
        elif topic == tp.TRUTH_SCAN:
            found.truth = json.loads(msg.data)
        elif topic == tp.TRUTH_CAMERA:
            found.truth_camera[_ns(msg.header)] = _T(msg.pose.orientation, msg.pose.position)
        elif topic == tp.TRUTH_OBJECTS:
            found.truth_objects[_ns(msg.header)] = [_T(p.orientation, p.position) for p in msg.poses]
        elif topic == tp.TRUTH_JOINTS:
            found.truth_joints[_ns(msg.header)] = np.asarray(msg.position, float)[
                _joint_order(list(msg.name), topic)
            ]
    for role, stamps in (
        ("colour", found.colour_ns),
        ("depth", found.depth_ns),
        ("joint states", found.joint_ns),
    ):
        if not stamps:
            raise BagError(f"the bag's {role} topic has no messages")
    if found.info is None:
        raise BagError(f"{tm.camera_info} has no messages: the intrinsics come from the camera info")
    # the joint stream in time order (a bag stores by arrival); equal stamps keep the last
    by_time = dict(sorted(zip(found.joint_ns, range(len(found.joint_ns)), strict=True)))
    found.joint_ns = list(by_time)
    found.joint_q = [found.joint_q[i] for i in by_time.values()]
    return found


def hand_eye(found: BagContents, tool_frame: str) -> np.ndarray | None:
    """T_tool_cam from /tf_static: the chain of static transforms from the colour image's frame
    up to the tool frame (the cell's calibration, then the driver's own camera frames)."""
    frame, T = found.colour_frame or tp.CAMERA_FRAME, np.eye(4)
    for _ in range(32):
        if frame == tool_frame or frame.endswith((f"/{tool_frame}", f"_{tool_frame}")):  # a tf prefix
            return T
        if frame not in found.static_tf:
            return None
        parent, T_parent_frame = found.static_tf[frame]
        T, frame = T_parent_frame @ T, parent
    return None


def intrinsics_of(info, topic: str) -> Intrinsics:
    K = np.asarray(info.k, float).reshape(3, 3)
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise BagError(f"{topic}: the camera info's K has no focal length (is the camera calibrated?)")
    return Intrinsics(
        int(info.width), int(info.height), float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])
    )


def import_rosbag(bag: Path, scenario: Scenario, out_dir: Path) -> tuple[Path, list[str]]:
    """Read ``bag`` into the scanbot scan ``out_dir`` (replaced; nothing is left there when it
    fails). Returns the folder and notes."""
    bag = Path(bag)
    spec = scenario.rosbag
    notes: list[str] = []
    alias = tempfile.TemporaryDirectory(prefix="scanbot-bag-")
    try:
        reader = highlevel.AnyReader([_rosbag2_path(bag, Path(alias.name))])
        reader.open()
    except Exception as exc:  # rosbags raises its own errors for a file that is no bag
        alias.cleanup()
        raise BagError(f"{bag} does not open as a ROS 2 bag ({type(exc).__name__}: {exc})") from None
    try:
        status(f"rosbag: reading {bag.name}")
        found = survey(reader, spec)
        pairing = pair(found, spec)
        T_tool_cam = hand_eye(found, spec.tool_frame)
        if T_tool_cam is None:
            raise BagError(
                f"{found.topics.tf_static or spec.tf_static_topic}: no static transform chain from "
                f"'{spec.tool_frame}' to the images' frame '{found.colour_frame}': record the hand-eye "
                "calibration there (docs/rosbag.md) or name the flange with rosbag.tool_frame"
            )
        intr = intrinsics_of(found.info, found.topics.camera_info)
        if np.any(np.abs(np.asarray(found.info.d, float)) > 1e-9):
            notes.append(
                f"{found.topics.camera_info} states lens distortion; scanbot uses the images as recorded (pinhole)"
            )
        if pairing.dropped:
            notes.append(
                f"{pairing.dropped} colour image(s) outside the joint or depth streams' span dropped"
            )
        truth = _truth(found, pairing, scenario)
        n = len(pairing.colour_ns)
        keyframes = keyframe_indices(n, min(scenario.trajectory.keyframes, n))
        header = _header(bag, scenario, found, intr, T_tool_cam, truth, keyframes)
        _write_frames(reader, found, pairing, truth, header, keyframes, out_dir, intr)
    finally:
        reader.close()
        alias.cleanup()
    if truth is None:
        notes.append(
            "the bag has no ground truth (a real cell's recording): results carry estimates, no errors"
        )
    notes.append(f"scan read from the bag {bag.name}: {n} frames, {len(keyframes)} keyframes -> {out_dir}")
    return out_dir, notes


def _truth(found: BagContents, pairing: Pairing, scenario: Scenario) -> dict | None:
    """Per frame the simulator's truth, when the bag has all of it (scanbot's truth topics)."""
    if not (found.truth and found.truth_camera and found.truth_objects):
        return None
    try:
        cameras = [found.truth_camera[ns] for ns in pairing.colour_ns]
        objects = [found.truth_objects[ns] for ns in pairing.colour_ns]
    except KeyError:
        raise BagError(
            f"{tp.TRUTH_CAMERA} / {tp.TRUTH_OBJECTS}: not every image has its truth (stamped as the image)"
        ) from None
    models = found.truth.get("models", [])
    ours = [o.model for o in scenario.objects]
    if models and models != ours:
        raise BagError(
            f"the bag's truth is of the objects {models}, the scenario's are {ours}: run it with the "
            "scenario it was exported from"
        )
    return {"cameras": cameras, "objects": objects, "joints": [found.truth_joints.get(ns) for ns in pairing.colour_ns],
            "meta": found.truth}  # fmt: skip


def _header(bag, scenario, found, intr, T_tool_cam, truth, keyframes) -> dict:
    meta = truth["meta"] if truth else {}
    first_objects = truth["objects"][0] if truth else [None] * len(scenario.objects)
    return {
        "format": SCAN_FORMAT,
        "scanbot_version": __version__,
        "scenario": meta.get("scenario") or scenario.name,
        "seed": meta.get("seed", scenario.seed),
        "intrinsics": intr.to_dict(),
        "depth_scale_m": DEPTH_SCALE_M,
        "T_tool_cam_true": meta.get("T_tool_cam_true"),
        "joint_names": list(JOINT_NAMES),
        "objects": [
            {
                "instance_id": i + 1,
                "model": o.model,
                "T_base_obj_gt": None if T is None else np.asarray(T).tolist(),
            }
            for i, (o, T) in enumerate(zip(scenario.objects, first_objects, strict=False))
        ],
        "target_instance_id": 1,
        "keyframes": keyframes,
        "fingerprint": digest(
            {"bag": bag.name, "stamps": [found.start_ns, len(found.colour_ns)], "T": T_tool_cam.tolist()}
        ),
        RECORDED: {
            "bag": str(bag),
            "topics": dict(vars(found.topics)),
            "T_tool_cam": T_tool_cam.tolist(),
            "has_truth": truth is not None,
        },
    }


def _write_frames(reader, found, pairing, truth, header, keyframes, out_dir, intr) -> None:
    """The second pass: decode the paired images and write the scan."""
    tm = found.topics
    colour_at = {ns: i for i, ns in enumerate(pairing.colour_ns)}
    depth_for: dict[int, list[int]] = {}  # a depth image's stamp -> the frames it pairs with
    for i, j in enumerate(pairing.depth_index):
        depth_for.setdefault(found.depth_ns[j], []).append(i)
    conns = [c for c in reader.connections if c.topic in (tm.colour, tm.depth, tp.TRUTH_MASK)]
    colour: dict[int, np.ndarray] = {}
    depth: dict[int, np.ndarray] = {}
    masks: dict[int, np.ndarray] = {}
    keys = set(keyframes)
    written = 0
    with ScanWriter(out_dir, header=header, require_target=truth is not None) as writer:
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            ns = _ns(msg.header)
            if conn.topic == tm.colour and ns in colour_at:
                colour[colour_at[ns]] = colour_rgb(msg, conn.topic)
            elif conn.topic == tm.depth and ns in depth_for:
                decoded = depth_m(msg, conn.topic)  # once, for every frame it pairs with
                depth.update({i: decoded for i in depth_for[ns]})
            elif conn.topic == tp.TRUTH_MASK and truth is not None and ns in colour_at:
                masks[colour_at[ns]] = instance_ids(msg)
            while written in colour and written in depth and (truth is None or written in masks):
                writer.add(_frame(written, pairing, found, truth, colour.pop(written), depth.pop(written),
                                  masks.pop(written, None), written in keys, intr))  # fmt: skip
                written += 1
        if written < len(pairing.colour_ns):
            raise BagError(
                f"only {written} of {len(pairing.colour_ns)} frames have both images (and truth) in the bag"
            )
        writer.commit()


def _frame(i, pairing, found, truth, rgb, depth, mask, is_key, intr) -> Frame:
    if rgb.shape[:2] != (intr.height, intr.width) or depth.shape != (intr.height, intr.width):
        raise BagError(
            f"frame {i}: colour {rgb.shape[1]}x{rgb.shape[0]} and depth {depth.shape[1]}x{depth.shape[0]} "
            f"images do not match the camera info's {intr.width}x{intr.height}: record depth aligned to colour"
        )
    ns = pairing.colour_ns[i]
    return Frame(
        index=i,
        time_s=(ns - found.start_ns) / 1e9,
        rgb=rgb,
        depth_m=depth,
        mask=np.zeros(depth.shape, np.uint16) if mask is None else mask,
        joints_rad=pairing.joints_rad[i],
        joints_true_rad=None if truth is None else truth["joints"][i],
        T_base_cam_gt=None if truth is None else truth["cameras"][i],
        T_base_obj_gt=[] if truth is None else truth["objects"][i],
        is_keyframe=is_key,
    )
