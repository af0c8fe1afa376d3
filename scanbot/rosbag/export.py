"""``scanbot export-rosbag``: a scan (or a run's scan) as the ROS 2 bag a real cell records, so
that it plays into ROS tools, opens in Foxglove, and reads back with ``run --scan BAG``.

Topics (docs/rosbag.md): the colour image (rgb8), the depth aligned to it (32FC1 metres, or 16UC1
millimetres), both camera infos, the controller's joint stream at its rate, the hand-eye
transform on /tf_static, and the simulator's ground truth on /scanbot/... topics. Stamps: the
scan's clock from ``EPOCH_NS``; an image at its capture time, each joint sample when it reached
the PC (its tick plus the encoders' latency), the reading the simulator paired with an image
at that image's stamp.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from scanbot.errors import BagError
from scanbot.geometry.se3 import quat_wxyz_from_R
from scanbot.io import replace_path, temporary_path
from scanbot.lazy import lazy_module
from scanbot.robot_description import JOINT_NAMES
from scanbot.rosbag import topics as tp
from scanbot.scan_io import load_scan

rosbag2 = lazy_module("rosbags.rosbag2")
typesys = lazy_module("rosbags.typesys")

EPOCH_NS = 1_767_225_600_000_000_000  # 2026-01-01T00:00:00Z: the scan's time 0 in the bag
FORMATS = ("mcap", "sqlite3")
DEPTH_ENCODINGS = ("32FC1", "16UC1")


def typestore():
    return typesys.get_typestore(typesys.Stores.ROS2_HUMBLE)


def stamp_ns(time_s: float) -> int:
    return EPOCH_NS + int(round(time_s * 1e9))


class Messages:
    """Builds the messages of the bag with the ROS 2 Humble type definitions."""

    def __init__(self, store) -> None:
        self.store = store
        self.t = store.types

    def header(self, ns: int, frame_id: str):
        sec, nanosec = divmod(ns, 1_000_000_000)
        return self.t["std_msgs/msg/Header"](
            stamp=self.t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id=frame_id
        )

    def image(self, ns: int, frame_id: str, array: np.ndarray, encoding: str):
        array = np.ascontiguousarray(array)
        h, w = array.shape[:2]
        return self.t[tp.IMAGE](
            header=self.header(ns, frame_id), height=h, width=w, encoding=encoding, is_bigendian=0,
            step=array.strides[0], data=np.frombuffer(array.tobytes(), np.uint8),
        )  # fmt: skip

    def compressed(self, ns: int, frame_id: str, fmt: str, data: bytes):
        return self.t[tp.COMPRESSED](
            header=self.header(ns, frame_id), format=fmt, data=np.frombuffer(data, np.uint8)
        )

    def camera_info(self, ns: int, frame_id: str, intr: dict):
        K = np.array([[intr["fx"], 0, intr["cx"]], [0, intr["fy"], intr["cy"]], [0, 0, 1]], float)
        P = np.hstack([K, np.zeros((3, 1))])
        roi = self.t["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        return self.t[tp.CAMERA_INFO](
            header=self.header(ns, frame_id), height=intr["height"], width=intr["width"],
            distortion_model="plumb_bob", d=np.zeros(5), k=K.ravel(), r=np.eye(3).ravel(), p=P.ravel(),
            binning_x=0, binning_y=0, roi=roi,
        )  # fmt: skip

    def joint_state(self, ns: int, positions) -> object:
        return self.t[tp.JOINT_STATE](
            header=self.header(ns, ""), name=list(JOINT_NAMES), position=np.asarray(positions, float),
            velocity=np.zeros(0), effort=np.zeros(0),
        )  # fmt: skip

    def _parts(self, T: np.ndarray, vector: str) -> tuple:
        """T's translation as a ``vector`` message and its rotation as a Quaternion."""
        T = np.asarray(T)
        w, x, y, z = quat_wxyz_from_R(T[:3, :3])
        t = self.t[f"geometry_msgs/msg/{vector}"](x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3]))
        return t, self.t["geometry_msgs/msg/Quaternion"](x=float(x), y=float(y), z=float(z), w=float(w))

    def pose(self, T: np.ndarray):
        point, q = self._parts(T, "Point")
        return self.t["geometry_msgs/msg/Pose"](position=point, orientation=q)

    def transform(self, ns: int, parent: str, child: str, T: np.ndarray):
        vector, q = self._parts(T, "Vector3")
        tr = self.t["geometry_msgs/msg/Transform"](translation=vector, rotation=q)
        return self.t["geometry_msgs/msg/TransformStamped"](
            header=self.header(ns, parent), child_frame_id=child, transform=tr
        )


def scan_source(path: Path) -> tuple[Path, Path | None]:
    """(the scan folder, the run's handeye.json or None) of a run folder or a scan folder."""
    path = Path(path)
    if (path / "scan.json").is_file():
        return path, None
    if (path / "scan" / "scan.json").is_file():
        handeye = path / "calibration" / "handeye.json"
        return path / "scan", handeye if handeye.is_file() else None
    raise BagError(
        f"{path} is neither a scan (scan.json) nor a run folder (scan/scan.json): pass what 'scanbot scan' or 'scanbot run' wrote"
    )


def export_rosbag(source: Path, out: Path, *, fmt: str = "mcap", depth_encoding: str = "32FC1") -> dict:
    """Write the bag (a rosbag2 folder: metadata.yaml and one .mcap or .db3) at ``out``, all or
    nothing. Returns a summary: topics with their types and message counts, notes."""
    if fmt not in FORMATS:
        raise BagError(f"--format {fmt!r}: choose {' or '.join(FORMATS)}")
    if depth_encoding not in DEPTH_ENCODINGS:
        raise BagError(f"--depth {depth_encoding!r}: choose {' or '.join(DEPTH_ENCODINGS)}")
    out = Path(out)
    if out.exists() and not (out.is_dir() and (out / "metadata.yaml").is_file()):
        raise BagError(
            f"{out} exists and is no bag: the bag is written to a new folder, or replaces a bag (remove it or "
            "pick another --out)"
        )
    scan_dir, handeye_path = scan_source(source)
    scan = load_scan(scan_dir)
    if not scan.has_robot:
        raise BagError(f"{scan_dir} states its camera poses (a BOP scene): it has no joint states to export")
    handeye = json.loads(handeye_path.read_text()) if handeye_path else None
    notes = []
    if handeye is None:
        notes.append("no hand-eye calibration beside the scan (a run folder has one): /tf_static left out")
    # written inside a hidden folder beside it (the storage file takes the bag's name), moved
    # into place when complete: an error or Ctrl-C leaves nothing
    staging = temporary_path(out)
    staging.mkdir(parents=True)
    try:
        counts = _write(scan, handeye, staging / out.name, fmt, depth_encoding, notes)
        replace_path(staging / out.name, out)  # a bag there before: replaced whole
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return {"bag": str(out), "format": fmt, "topics": counts, "notes": notes}


def _write(scan, handeye, path: Path, fmt: str, depth_encoding: str, notes: list[str]) -> dict:
    store = typestore()
    m = Messages(store)
    plugin = rosbag2.StoragePlugin.MCAP if fmt == "mcap" else rosbag2.StoragePlugin.SQLITE3
    counts: dict[str, list] = {}
    writer = rosbag2.Writer(path, version=rosbag2.Writer.VERSION_LATEST, storage_plugin=plugin)
    with writer:
        conns = {}

        def write(topic: str, msgtype: str, ns: int, msg) -> None:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
                counts[topic] = [msgtype, 0]
            writer.write(conns[topic], ns, store.serialize_cdr(msg, msgtype))
            counts[topic][1] += 1

        meta = scan.meta
        static_ns = stamp_ns(0.0)
        if handeye is not None:
            tf = store.types[tp.TF](
                transforms=[
                    m.transform(static_ns, "tool0", tp.CAMERA_FRAME, np.asarray(handeye["T_tool_cam"]))
                ]
            )
            write(tp.TF_STATIC, tp.TF, static_ns, tf)
        truth = {
            "models": [o["model"] for o in meta["objects"]],
            "instance_ids": [o["instance_id"] for o in meta["objects"]],
            "target_instance_id": meta["target_instance_id"],
            "keyframes": meta["keyframes"],
            "T_tool_cam_true": meta.get("T_tool_cam_true"),
            "scenario": meta.get("scenario"),
            "seed": meta.get("seed"),
        }
        write(tp.TRUTH_SCAN, tp.STRING, static_ns, store.types[tp.STRING](data=json.dumps(truth)))
        streamed = 0
        # a controller sample stamped within a nanosecond of an image would be taken for the
        # reading paired with it: the paired reading wins
        image_ns = {stamp_ns(f["time_s"]) for f in meta["frames"]}
        for index, f in enumerate(meta["frames"]):
            frame = scan.load_frame(index)
            ns = stamp_ns(f["time_s"])
            # the controller's samples that arrived since the previous image, then the one it
            # reported with this image (stamped with it: the two arrived together)
            for row in frame.joint_stream if frame.joint_stream is not None else ():
                if stamp_ns(row[0]) < ns and stamp_ns(row[0]) not in image_ns:
                    write(
                        tp.JOINT_STATES,
                        tp.JOINT_STATE,
                        stamp_ns(row[0]),
                        m.joint_state(stamp_ns(row[0]), row[1:]),
                    )
                    streamed += 1
            write(tp.JOINT_STATES, tp.JOINT_STATE, ns, m.joint_state(ns, frame.joints_rad))
            write(tp.COLOUR_INFO, tp.CAMERA_INFO, ns, m.camera_info(ns, tp.CAMERA_FRAME, meta["intrinsics"]))
            write(tp.COLOUR, tp.IMAGE, ns, m.image(ns, tp.CAMERA_FRAME, frame.rgb, "rgb8"))
            write(tp.DEPTH_INFO, tp.CAMERA_INFO, ns, m.camera_info(ns, tp.CAMERA_FRAME, meta["intrinsics"]))
            if depth_encoding == "32FC1":
                write(
                    tp.DEPTH, tp.IMAGE, ns, m.image(ns, tp.CAMERA_FRAME, frame.depth_m.astype("<f4"), "32FC1")
                )
            else:
                mm = np.rint(frame.depth_m * 1000.0).clip(0, 65535).astype("<u2")
                write(tp.DEPTH, tp.IMAGE, ns, m.image(ns, tp.CAMERA_FRAME, mm, "16UC1"))
            write(
                tp.TRUTH_CAMERA,
                tp.POSE,
                ns,
                store.types[tp.POSE](header=m.header(ns, tp.BASE_FRAME), pose=m.pose(frame.T_base_cam_gt)),
            )
            poses = [m.pose(T) for T in frame.T_base_obj_gt]
            write(
                tp.TRUTH_OBJECTS,
                tp.POSE_ARRAY,
                ns,
                store.types[tp.POSE_ARRAY](header=m.header(ns, tp.BASE_FRAME), poses=poses),
            )
            write(
                tp.TRUTH_MASK, tp.IMAGE, ns, m.image(ns, tp.CAMERA_FRAME, frame.mask.astype("<u2"), "mono16")
            )
            if frame.joints_true_rad is not None:
                write(tp.TRUTH_JOINTS, tp.JOINT_STATE, ns, m.joint_state(ns, frame.joints_true_rad))
        if streamed == 0:
            notes.append(
                "the scan holds no controller stream (made by an older scanbot): /joint_states has only the readings paired with the images"
            )
    return {topic: {"type": t, "messages": n} for topic, (t, n) in counts.items()}
