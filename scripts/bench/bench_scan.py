"""Benchmark the scan simulator: MuJoCo render time vs the whole pipeline's time per frame.

    python scripts/bench/bench_scan.py [--scenario scenes/default.yaml] [--repeats 2]

Prints, per frame at the scenario's resolution: MuJoCo's own render time (RGB + depth, and the
segmentation pass for the mask), the sensor-noise time, and the whole pipeline (physics, render,
noise, encoders, PNG writing) as `scanbot scan` runs it. The target (issue 2): everything beyond
MuJoCo's own render time <= 30 % of it.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from scanbot.config import load_scenario  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from yardstick import yardstick_ms  # noqa: E402

from scanbot.sim.camera import RGBDRenderer  # noqa: E402
from scanbot.sim.noise import apply_depth_noise, apply_rgb_noise  # noqa: E402
from scanbot.sim.robot import RobotSim  # noqa: E402
from scanbot.sim.scan import Scanner  # noqa: E402
from scanbot.stages.scan import record_scan  # noqa: E402


def render_times(scanner: Scanner) -> dict[str, float]:
    """Median seconds per frame over the scan's poses: MuJoCo's own Renderer (RGB pass + depth
    pass, the issue's reference), scanbot's RGBDRenderer (rgb + depth + mask), and the noise."""
    world = scanner.world
    robot = RobotSim(world, scanner.trajectory(0.0))
    ours = RGBDRenderer(world)
    times = {"mujoco_rgb": [], "mujoco_depth": [], "ours": [], "noise": []}
    rng = np.random.default_rng(0)
    s = scanner.scenario
    poses = [scanner.trajectory(t) for t in np.linspace(0.0, scanner.trajectory.duration_s, 40)]
    reference = mujoco.Renderer(world.model, height=world.intrinsics.height, width=world.intrinsics.width)
    for q in poses:
        robot.data.qpos[world.qpos_adr] = q
        mujoco.mj_forward(world.model, robot.data)
        t0 = time.perf_counter()
        reference.update_scene(robot.data, camera=world.camera_id)
        reference.render()
        t1 = time.perf_counter()
        reference.enable_depth_rendering()
        reference.update_scene(robot.data, camera=world.camera_id)
        reference.render()
        reference.disable_depth_rendering()
        t2 = time.perf_counter()
        times["mujoco_rgb"].append(t1 - t0)
        times["mujoco_depth"].append(t2 - t1)
    reference.close()
    for q in poses:
        robot.data.qpos[world.qpos_adr] = q
        mujoco.mj_forward(world.model, robot.data)
        t0 = time.perf_counter()
        rgb, depth, _ = ours.render(robot.data)
        t1 = time.perf_counter()
        apply_depth_noise(depth, intr=world.intrinsics, camera=s.camera, spec=s.noise.depth, rng=rng)
        apply_rgb_noise(rgb, spec=s.noise.rgb, rng=rng)
        t2 = time.perf_counter()
        times["ours"].append(t1 - t0)
        times["noise"].append(t2 - t1)
    ours.close()
    return {k: statistics.median(v[5:]) for k, v in times.items()}  # skip warm-up


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=Path("scenes/default.yaml"))
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    scanner = Scanner(scenario)
    yard = [yardstick_ms()]
    rt = render_times(scanner)
    n = scenario.trajectory.frames
    walls = []
    for i in range(args.repeats):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            summary = record_scan(scenario, Path(tmp) / f"scan{i}", progress=False)
            walls.append(time.perf_counter() - t0)
        assert summary.frames == n
    yard.append(yardstick_ms())
    # record_scan also builds the world and plans the trajectory once; measure that apart
    t0 = time.perf_counter()
    Scanner(scenario)
    setup_s = time.perf_counter() - t0
    per_frame = (min(walls) - setup_s) / n
    render_ref = rt["mujoco_rgb"] + rt["mujoco_depth"]
    c = scenario.camera
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, MUJOCO_GL={os.environ.get('MUJOCO_GL')}")
    print(f"scenario {scenario.name}: {n} frames at {c.width}x{c.height}")
    print(
        f"mujoco.Renderer RGB + depth   {render_ref * 1e3:7.1f} ms/frame "
        f"({rt['mujoco_rgb'] * 1e3:.1f} + {rt['mujoco_depth'] * 1e3:.1f})"
    )
    print(f"scanbot render rgb+depth+mask {rt['ours'] * 1e3:7.1f} ms/frame")
    print(
        f"sensor noise (serial)         {rt['noise'] * 1e3:7.1f} ms/frame (overlapped with rendering in the scan)"
    )
    print(f"world + IK planning           {setup_s * 1e3:7.1f} ms once")
    print(
        f"whole pipeline                {per_frame * 1e3:7.1f} ms/frame "
        "(physics, render, mask, noise, encoders, PNG writing)"
    )
    beyond = per_frame - render_ref
    print(
        f"beyond MuJoCo's RGB + depth render of this scene: {beyond * 1e3:.1f} ms = "
        f"{beyond / render_ref * 100:.1f} % of it"
    )
    y = statistics.median(yard) / 1e3
    print(
        f"the yardstick (render_yardstick.py): {y * 1e3:.1f} ms/frame; the whole pipeline is "
        f"{per_frame / y * 100:.0f} % of it (beyond it: {(per_frame - y) / y * 100:.0f} %, target <= 30 %)"
    )


if __name__ == "__main__":
    main()
