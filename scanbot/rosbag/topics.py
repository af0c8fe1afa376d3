"""The topics of a scan as a ROS 2 bag: the names scanbot writes, the names common drivers
publish (searched when the scenario names none), and the simulator's ground-truth topics, which a
real cell's bag simply lacks (docs/rosbag.md)."""

from __future__ import annotations

from dataclasses import dataclass

from scanbot.errors import BagError

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
JOINT_STATE = "sensor_msgs/msg/JointState"
TF = "tf2_msgs/msg/TFMessage"
POSE = "geometry_msgs/msg/PoseStamped"
POSE_ARRAY = "geometry_msgs/msg/PoseArray"
STRING = "std_msgs/msg/String"

# what the exporter writes: realsense2_camera's ROS 2 names (namespace and name "camera", depth
# aligned to colour) and ros2_control's joint states
COLOUR = "/camera/camera/color/image_raw"
COLOUR_INFO = "/camera/camera/color/camera_info"
DEPTH = "/camera/camera/aligned_depth_to_color/image_raw"
DEPTH_INFO = "/camera/camera/aligned_depth_to_color/camera_info"
JOINT_STATES = "/joint_states"
TF_STATIC = "/tf_static"
CAMERA_FRAME = "camera_color_optical_frame"
BASE_FRAME = "base_link"

# the simulator's ground truth, on topics of its own
TRUTH_CAMERA = "/scanbot/truth/camera_pose"  # PoseStamped, base_link <- camera (OpenCV axes)
TRUTH_OBJECTS = "/scanbot/truth/object_poses"  # PoseArray, base_link <- object, instance order
TRUTH_MASK = "/scanbot/truth/mask"  # Image mono16: instance id per pixel (0: none)
TRUTH_JOINTS = "/scanbot/truth/joint_states"  # JointState: the arm's true angles at image time
TRUTH_SCAN = "/scanbot/scan"  # String, JSON: models, target, keyframes, hand-eye truth

# searched in this order when the scenario's rosbag section names no topic; each compressed
# stream ("/compressed", "/compressedDepth") is tried after its raw one
COLOUR_CANDIDATES = (
    COLOUR,
    "/camera/color/image_raw",  # realsense2_camera before 4.54 (namespace only)
    "/camera/rgb/image_rect_color",  # openni
    "/camera/rgb/image_raw",
    "/camera/rgb/image_color",
)
DEPTH_CANDIDATES = (
    DEPTH,
    "/camera/aligned_depth_to_color/image_raw",
    "/camera/depth_registered/image_raw",  # openni, registered to colour
    "/camera/depth_registered/image_rect",
    "/camera/depth_registered/image",
)
JOINT_CANDIDATES = (JOINT_STATES, "/joint_state_broadcaster/joint_states")


@dataclass(frozen=True)
class TopicMap:
    colour: str
    depth: str
    camera_info: str
    joint_states: str
    tf_static: str


def _with_compressed(names: tuple[str, ...], suffix: str) -> list[str]:
    return [n for name in names for n in (name, f"{name}/{suffix}")]


def _pick(role: str, given: str, candidates: list[str], topics: dict[str, str], key: str) -> str:
    if given:
        if given not in topics:
            raise BagError(f"the bag has no topic {given!r} (rosbag.{key}); its topics: {_listing(topics)}")
        return given
    for name in candidates:
        if name in topics:
            return name
    raise BagError(
        f"the bag has no {role} topic of the known drivers ({', '.join(candidates[:4])}, ...): name "
        f"it with rosbag.{key} in the scenario or --set rosbag.{key}=TOPIC; its topics: {_listing(topics)}"
    )


def _listing(topics: dict[str, str]) -> str:
    return ", ".join(f"{t} ({m})" for t, m in sorted(topics.items())) or "none"


def resolve(spec, topics: dict[str, str]) -> TopicMap:
    """The bag's topics for each role (``topics``: name -> message type), from the scenario's
    ``rosbag`` section or else the common drivers' names; a missing one is refused, listing the
    bag's topics."""
    colour = _pick("colour image", spec.colour_topic, _with_compressed(COLOUR_CANDIDATES, "compressed"),
                   topics, "colour_topic")  # fmt: skip
    depth = _pick("depth image", spec.depth_topic, _with_compressed(DEPTH_CANDIDATES, "compressedDepth"),
                  topics, "depth_topic")  # fmt: skip
    base = colour.rsplit("/", 2 if colour.endswith("/compressed") else 1)[0]
    info = _pick("camera info", spec.camera_info_topic, [f"{base}/camera_info"], topics, "camera_info_topic")
    joints = _pick(
        "joint states", spec.joint_states_topic, list(JOINT_CANDIDATES), topics, "joint_states_topic"
    )
    for name, wanted in ((colour, (IMAGE, COMPRESSED)), (depth, (IMAGE, COMPRESSED)), (info, (CAMERA_INFO,)),
                         (joints, (JOINT_STATE,))):  # fmt: skip
        if topics[name] not in wanted:
            raise BagError(f"topic {name} carries {topics[name]}, expected {' or '.join(wanted)}")
    tf_static = spec.tf_static_topic if spec.tf_static_topic in topics else ""
    return TopicMap(colour, depth, info, joints, tf_static)
