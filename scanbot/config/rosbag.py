"""How a recorded ROS 2 bag (or MCAP file) is read as a scan (``run --scan BAG``): which topic
holds what, and how the streams are paired (docs/rosbag.md)."""

from __future__ import annotations

from dataclasses import dataclass

from scanbot.config.schema import Rule, non_negative, nonempty, param, positive

# a ROS 2 topic name is absolute here (a bag stores them so); empty: search the drivers' names
topic = Rule(
    lambda v: v == "" or (v.startswith("/") and " " not in v),
    "be empty or a topic name like /camera/color/image_raw",
)


@dataclass(frozen=True)
class RosbagSpec:
    """Topics left empty are found among the common drivers' names (scanbot.rosbag.topics):
    realsense2_camera, openni2_camera / openni_launch, ros2_control's joint_state_broadcaster.

    Each colour image is paired with the depth image nearest in time (at most
    ``max_depth_offset_s`` away) and with the joint states interpolated at its stamp minus
    ``joint_latency_s`` (how much later the joint states are stamped than the image of the same
    instant: the cell's measured delay; 0 when both are stamped at capture). An image whose
    neighbouring joint states are more than ``max_joint_gap_s`` apart is refused."""

    colour_topic: str = param("", topic)
    depth_topic: str = param("", topic)
    camera_info_topic: str = param("", topic)
    joint_states_topic: str = param("", topic)
    tf_static_topic: str = param("/tf_static", topic)
    tool_frame: str = param("tool0", nonempty)  # the flange frame of the hand-eye transform on /tf_static
    joint_latency_s: float = param(0.0, non_negative)
    # under half a 30 Hz frame period, so that an image is never paired with its neighbour's depth
    max_depth_offset_s: float = param(0.01, positive)
    max_joint_gap_s: float = param(0.05, positive)
