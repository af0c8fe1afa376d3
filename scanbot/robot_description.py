"""The UR5 description from example-robot-data, prepared for each consumer.

example-robot-data ships the URDF and meshes under the cmeel prefix in site-packages, with no
Python loader. Its visual meshes are COLLADA (.dae), which neither MuJoCo nor Rerun reads, so every
consumer here uses the collision STLs. MuJoCo does not resolve ``package://`` (absolute paths are
written in); Rerun resolves it through AMENT_PREFIX_PATH (pointed at the cmeel prefix).

The base frame of scanbot is the URDF's ``base_link`` (``world_joint`` is the identity); ``tool``
is ``tool0``.
"""

from __future__ import annotations

import re
import sysconfig
from functools import lru_cache
from pathlib import Path

from scanbot.errors import ScanbotError

PACKAGE_URL = "package://example-robot-data/robots/ur_description/"
JOINT_NAMES = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
BASE_LINK = "base_link"
TOOL_LINK = "tool0"


@lru_cache(maxsize=1)
def cmeel_prefix() -> Path:
    """The cmeel prefix folder (holds share/example-robot-data)."""
    candidates = [Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix"]
    try:
        import cmeel

        candidates.insert(0, Path(cmeel.__file__).resolve().parent.parent / "cmeel.prefix")
    except ImportError:
        pass
    for prefix in candidates:
        if (prefix / "share" / "example-robot-data").is_dir():
            return prefix
    raise ScanbotError(
        "example-robot-data is not installed (no share/example-robot-data under the cmeel prefix): "
        "run 'make setup' or 'pip install example-robot-data'"
    )


def ur_description_dir() -> Path:
    return cmeel_prefix() / "share" / "example-robot-data" / "robots" / "ur_description"


def urdf_path() -> Path:
    return ur_description_dir() / "urdf" / "ur5_robot.urdf"


def _strip(text: str, tag: str) -> str:
    return re.sub(rf"<{tag}[\s>].*?</{tag}>", "", text, flags=re.S)


@lru_cache(maxsize=1)
def urdf_text_for_simulation() -> str:
    """URDF for MuJoCo and Pinocchio: visuals and ROS-only tags removed, collision STLs with
    absolute paths, and MuJoCo compiler options that keep ``tool0`` as a body (fusestatic off)."""
    text = urdf_path().read_text()
    for tag in ("visual", "gazebo", "transmission"):
        text = _strip(text, tag)
    text = text.replace(PACKAGE_URL, str(ur_description_dir()) + "/")
    options = '<mujoco><compiler fusestatic="false" discardvisual="false" strippath="false"/></mujoco>'
    return re.sub(r"(<robot\b[^>]*>)", r"\1" + options, text, count=1)


# the arm's grey: the STLs carry no colour, and the viewer draws uncoloured meshes white, which
# under its light reads as a flat silhouette
ARM_MATERIAL = '<material name="scanbot_arm"><color rgba="0.62 0.65 0.7 1"/></material>'


def urdf_text_for_rerun() -> str:
    """URDF for Rerun's loader: visuals point at the collision STLs, ``package://`` kept, each
    visual in the arm's grey."""
    text = urdf_path().read_text()
    text = re.sub(r"meshes/ur5/visual/(\w+)\.dae", r"meshes/ur5/collision/\1.stl", text)
    text = text.replace("</visual>", f"  {ARM_MATERIAL}\n    </visual>")
    return _strip(_strip(text, "gazebo"), "transmission")
