"""The render yardstick that speed targets are stated against (../shared/tools/render_yardstick.py,
re-implemented so that the benchmarks run on their own): a plain mujoco.Renderer RGB pass and
depth pass of example-robot-data's UR5 (collision meshes) plus a box and a lit floor, 640x480,
in ms per frame. Benchmarks measure it in the same run as the figure they compare with it.

    python scripts/bench/yardstick.py
"""

from __future__ import annotations

import os
import re
import sysconfig
import tempfile
import time

os.environ.setdefault("MUJOCO_GL", "egl")


def yardstick_ms(frames: int = 30) -> float:
    """ms per frame of a mujoco.Renderer RGB + depth render of the UR5 and a box, 640x480."""
    import mujoco
    import numpy as np

    base = f"{sysconfig.get_paths()['purelib']}/cmeel.prefix/share/example-robot-data/robots/ur_description"
    urdf = open(f"{base}/urdf/ur5_robot.urdf").read()
    urdf = re.sub(
        r'filename="package://[^"]*/(\w+)\.(dae|stl)"',
        lambda m: f'filename="{base}/meshes/ur5/collision/{m.group(1)}.stl"',
        urdf,
    )
    m = mujoco.MjModel.from_xml_string(urdf)
    with tempfile.TemporaryDirectory() as tmp:
        mujoco.mj_saveLastXML(f"{tmp}/ur5.xml", m)
        xml = open(f"{tmp}/ur5.xml").read()
    xml = xml.replace(
        "<worldbody>",
        '<worldbody><light pos="0 0 3" dir="0 0 -1"/><geom type="plane" size="2 2 .1" pos="0 0 -0.01"/>'
        '<geom type="box" size=".05 .03 .02" pos=".5 .2 .02" rgba="0 0 1 1"/>'
        '<camera name="c" pos="0.5 0.2 0.6" xyaxes="1 0 0 0 1 0" fovy="45"/>',
    )
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    r = mujoco.Renderer(m, 480, 640)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for _ in range(frames):
        d.qpos[:] = rng.uniform(-0.3, 0.3, 6)
        mujoco.mj_forward(m, d)
        r.disable_depth_rendering()
        r.update_scene(d, "c")
        r.render()
        r.enable_depth_rendering()
        r.update_scene(d, "c")
        r.render()
    r.close()
    return (time.perf_counter() - t0) / frames * 1000


if __name__ == "__main__":
    print(f"{yardstick_ms():.1f}")
