"""scanbot: simulated eye-in-hand scans and multi-view object pose estimation."""

import os

# Headless offscreen rendering. MuJoCo reads this when it is first imported, so it is set here,
# before any scanbot module imports mujoco.
os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"
