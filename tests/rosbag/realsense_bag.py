"""A bag as a real cell records it, built with rosbags alone (not with scanbot's exporter): the
realsense2_camera ROS 2 topics with JPEG-compressed colour and 32FC1 depth, the joint states of
ros2_control at 125 Hz with a tf prefix, the hand-eye calibration and the driver's own frames on
/tf_static, and no ground truth. Its content comes from a scanbot scan folder."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from scipy.spatial.transform import Rotation

JOINTS = [
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
]
T0_NS = 1_700_000_000_000_000_000


def _stamp(store, ns: int, frame_id: str):
    t = store.types
    return t["std_msgs/msg/Header"](
        stamp=t["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9), frame_id=frame_id
    )


def _tf(store, parent: str, child: str, T: np.ndarray, ns: int):
    t = store.types
    x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
    return t["geometry_msgs/msg/TransformStamped"](
        header=_stamp(store, ns, parent),
        child_frame_id=child,
        transform=t["geometry_msgs/msg/Transform"](
            translation=t["geometry_msgs/msg/Vector3"](x=T[0, 3], y=T[1, 3], z=T[2, 3]),
            rotation=t["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
        ),
    )


def write_realsense_bag(
    scan_dir: Path,
    T_tool_cam: np.ndarray,
    out: Path,
    *,
    joint_rate_hz: float = 125.0,
    joint_names: list[str] | None = None,
    depth_delay_s: float = 0.0,
    joint_gap: tuple[float, float] | None = None,
    depth_encoding: str = "32FC1",
    drop_topics: tuple[str, ...] = (),
    storage: StoragePlugin = StoragePlugin.MCAP,
    colour_codec: str = "jpeg",
) -> Path:
    """``joint_gap``: (from, to) seconds of the scan with no joint states; ``depth_delay_s``:
    depth stamped this much after its colour image; ``drop_topics``: left out."""
    store = get_typestore(Stores.ROS2_HUMBLE)
    t = store.types
    meta = json.loads((Path(scan_dir) / "scan.json").read_text())
    frames = meta["frames"]
    intr = meta["intrinsics"]
    K = np.array([[intr["fx"], 0, intr["cx"]], [0, intr["fy"], intr["cy"]], [0, 0, 1.0]])
    times = np.array([f["time_s"] for f in frames])
    q = np.array([f["joints_rad"] for f in frames])
    names = joint_names or [f"ur_{j}" for j in JOINTS]  # ur_robot_driver with tf_prefix "ur_"
    ns = lambda s: T0_NS + int(round(s * 1e9))  # noqa: E731
    with Writer(out, version=9, storage_plugin=storage) as w:
        conns = {}

        def put(topic, msgtype, stamp, msg):
            if topic in drop_topics:
                return
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=store)
            w.write(conns[topic], stamp, store.serialize_cdr(msg, msgtype))

        # the cell's calibration tool0 -> camera_link, then the driver's camera_link -> optical
        T_link_optical = np.eye(4)
        T_link_optical[:3, :3] = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)
        T_link_optical[:3, 3] = [0.0, 0.015, 0.0]
        T_tool_link = T_tool_cam @ np.linalg.inv(T_link_optical)
        tf = t["tf2_msgs/msg/TFMessage"](transforms=[
            _tf(store, "ur_tool0", "camera_link", T_tool_link, ns(0)),
            _tf(store, "camera_link", "camera_color_optical_frame", T_link_optical, ns(0)),
        ])  # fmt: skip
        put("/tf_static", "tf2_msgs/msg/TFMessage", ns(0), tf)
        # the joint stream: the controller's, as the scan recorded it (at 125 Hz, each sample
        # stamped on arrival); resampled at ``joint_rate_hz`` when another rate is asked for
        stream = np.concatenate([np.asarray(f.get("joint_stream", [])).reshape(-1, 7) for f in frames])
        if joint_rate_hz != 125.0 or len(stream) < 2:
            ticks = np.arange(times[0] - 0.05, times[-1] + 0.05, 1.0 / joint_rate_hz)
            source_t, source_q = (stream[:, 0], stream[:, 1:]) if len(stream) > 1 else (times, q)
            stream = np.column_stack([ticks, *[np.interp(ticks, source_t, source_q[:, j]) for j in range(6)]])
        # the recording goes on a little after the last image: the arm holds its last reading
        after = np.arange(1, 7) / joint_rate_hz + stream[-1, 0]
        stream = np.vstack([stream, np.column_stack([after, np.repeat(stream[-1:, 1:], len(after), 0)])])
        for tick, *position in stream:
            if joint_gap and joint_gap[0] <= tick <= joint_gap[1]:
                continue
            position = np.asarray(position)
            msg = t["sensor_msgs/msg/JointState"](header=_stamp(store, ns(tick), ""), name=names, position=position,
                                                   velocity=np.zeros(6), effort=np.zeros(6))  # fmt: skip
            put("/joint_states", "sensor_msgs/msg/JointState", ns(tick), msg)
        roi = t["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        for f in frames:
            stamp = ns(f["time_s"])
            bgr = cv2.imread(str(Path(scan_dir) / f["rgb"]), cv2.IMREAD_COLOR)
            units = cv2.imread(str(Path(scan_dir) / f["depth"]), cv2.IMREAD_UNCHANGED)
            depth = units.astype(np.float32) * np.float32(meta["depth_scale_m"])
            info = t["sensor_msgs/msg/CameraInfo"](
                header=_stamp(store, stamp, "camera_color_optical_frame"), height=intr["height"], width=intr["width"],
                distortion_model="plumb_bob", d=np.zeros(5), k=K.ravel(), r=np.eye(3).ravel(),
                p=np.hstack([K, np.zeros((3, 1))]).ravel(), binning_x=0, binning_y=0, roi=roi,
            )  # fmt: skip
            put("/camera/camera/color/camera_info", "sensor_msgs/msg/CameraInfo", stamp, info)
            if colour_codec == "jpeg":
                ok, encoded = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, 95])
            else:
                ok, encoded = cv2.imencode(".png", bgr)
            colour = t["sensor_msgs/msg/CompressedImage"](header=_stamp(store, stamp, "camera_color_optical_frame"),
                                                          format=f"rgb8; {colour_codec} compressed bgr8",
                                                          data=np.frombuffer(encoded.tobytes(), np.uint8))  # fmt: skip
            put("/camera/camera/color/image_raw/compressed", "sensor_msgs/msg/CompressedImage", stamp, colour)
            d_stamp = ns(f["time_s"] + depth_delay_s)
            if depth_encoding == "32FC1":
                data, step = depth.astype("<f4"), intr["width"] * 4
            else:
                data, step = np.rint(depth * 1000).astype("<u2"), intr["width"] * 2
            image = t["sensor_msgs/msg/Image"](header=_stamp(store, d_stamp, "camera_color_optical_frame"),
                                               height=intr["height"], width=intr["width"], encoding=depth_encoding,
                                               is_bigendian=0, step=step,
                                               data=np.frombuffer(data.tobytes(), np.uint8))  # fmt: skip
            put("/camera/camera/aligned_depth_to_color/image_raw", "sensor_msgs/msg/Image", d_stamp, image)
    return out
