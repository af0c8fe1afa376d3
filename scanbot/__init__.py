"""scanbot: simulated eye-in-hand scans and multi-view object pose estimation."""

import atexit
import gc
import os

# Headless offscreen rendering. MuJoCo reads this when it is first imported, so it is set here,
# before any scanbot module imports mujoco.
os.environ.setdefault("MUJOCO_GL", "egl")

# At exit, the cyclic garbage collector walks every object a process made (about 150,000: numpy,
# scipy, Open3D, Rerun) once more: 0.4-0.8 s after the results are written, in the main process
# and in the worker process (estimation.processes), which the main process waits for. Freezing
# them skips that walk (the OS frees the memory); atexit handlers registered later, such as
# Rerun's flush, run before this one.
atexit.register(gc.freeze)

__version__ = "0.1.0"
