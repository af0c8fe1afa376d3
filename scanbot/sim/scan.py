"""The scan: settle at the first view, sweep the arc under the servos, and capture frames at the
camera rate while the arm moves. Each frame records what a real eye-in-hand robot records (rgb,
depth, timestamp, encoder readings) plus the ground truth it never has (mask, camera and object
poses, true joint angles)."""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from scanbot.config import Scenario
from scanbot.kinematics import ur5
from scanbot.sim.camera import RGBDRenderer
from scanbot.sim.device import device_of
from scanbot.sim.noise import apply_depth_noise, apply_rgb_noise
from scanbot.sim.robot import CameraVibration, Encoders, RobotSim
from scanbot.sim.trajectory import JointTrajectory, plan_scan
from scanbot.sim.world import World, build_world


@dataclass
class Frame:
    """One captured frame. Images follow DESIGN.md; poses are 4x4 float64."""

    index: int
    time_s: float
    rgb: np.ndarray
    depth_m: np.ndarray
    mask: np.ndarray
    joints_rad: np.ndarray  # encoder readings reported with this image
    joints_true_rad: np.ndarray  # the arm's actual joint angles at image time
    T_base_cam_gt: np.ndarray
    T_base_obj_gt: list[np.ndarray]  # per object, in scenario order (instance id = index + 1)
    is_keyframe: bool
    # the camera pose a scan states itself (a BOP scene's cam_R_w2c/cam_t_w2c); None: the robot's
    # belief, FK(joints_rad) . T_tool_cam (believed_T_base_cam)
    T_base_cam_stated: np.ndarray | None = None
    # the controller's joint stream that arrived since the previous image, rows (arrival time s,
    # six readings rad) (scanbot.sim.robot.Encoders.stream); None where a scan has none
    joint_stream: np.ndarray | None = None
    target_instance_id: int = 1  # the target's id in ``mask`` (the scenario's first object: 1)
    # the target's pixels with nothing in front of it (BOP's visib_fract denominator); None
    # where not rendered (no other object could hide it)
    target_silhouette_px: int | None = None

    @property
    def truth_mask(self) -> np.ndarray:
        """The target's visible pixels by the scan's instance mask (segmentation.method: truth)."""
        return self.mask == self.target_instance_id


def believed_T_base_cam(frame: Frame, T_tool_cam: np.ndarray, kin=None) -> np.ndarray:
    """Where the pipeline believes the camera was: the scan's stated pose, else FK of the
    encoder readings composed with the hand-eye transform."""
    if frame.T_base_cam_stated is not None:
        return frame.T_base_cam_stated
    return (kin or ur5()).fk(frame.joints_rad) @ T_tool_cam


def keyframe_indices(n_frames: int, n_keyframes: int) -> list[int]:
    """Evenly spaced frame indices over the scan, first and last included."""
    return sorted({int(round(x)) for x in np.linspace(0, n_frames - 1, n_keyframes)})


def frame_times_s(scenario: Scenario, trajectory: JointTrajectory) -> np.ndarray:
    """Capture times, seconds from the start of the motion, centred on the trajectory."""
    t = scenario.trajectory
    period = 1.0 / scenario.camera.rate_hz
    span = (t.frames - 1) * period
    start = max(0.0, (trajectory.duration_s - span) / 2)
    return scenario.trajectory.settle_s + start + period * np.arange(t.frames)


class Scanner:
    """Runs one scan of a scenario; iterate ``frames()`` to receive frames as they are captured."""

    def __init__(self, scenario: Scenario, *, world: World | None = None) -> None:
        self.scenario = scenario
        self.world = world or build_world(scenario)
        self.kin = ur5()
        self.trajectory = plan_scan(
            self.kin,
            scenario.trajectory,
            target_base=self.world.target.centre_base,
            T_tool_cam=self.world.T_tool_cam,
            q_seed=np.asarray(scenario.robot.ik_seed_rad),
        )
        self.times_s = frame_times_s(scenario, self.trajectory)
        self.keyframes = keyframe_indices(scenario.trajectory.frames, scenario.trajectory.keyframes)
        self.device = device_of(scenario, self.world.intrinsics)

    def frames(self) -> Iterator[Frame]:
        """Capture the scan. Sensor noise of frame i is added on a worker thread while frame i+1
        renders; the worker handles frames in order, so the noise streams stay deterministic."""
        s = self.scenario
        # the stream's generator is spawned fifth, so that the first four draw as they always did
        rng_enc, rng_vib, rng_depth, rng_rgb, rng_stream = np.random.default_rng(s.seed).spawn(5)
        traj = self.trajectory
        settle = s.trajectory.settle_s

        def q_ref(t: float) -> np.ndarray:
            return traj(t - settle)

        device = self.device

        def add_noise(frame: Frame) -> Frame:
            frame.rgb = apply_rgb_noise(frame.rgb, spec=s.noise.rgb, rng=rng_rgb)
            frame.depth_m = apply_depth_noise(
                frame.depth_m,
                intr=self.world.intrinsics,
                camera=s.camera,
                spec=s.noise.depth,
                rng=rng_depth,
                distortion=device.distortion_pattern,
            )
            return frame

        robot = RobotSim(self.world, traj(0.0))
        offsets = device.joint_offsets_rad if s.encoders.joint_offset_std_deg > 0 else None
        encoders = Encoders(s.encoders, rng_enc, offsets)
        streamed = Encoders(s.encoders, rng_stream, offsets)
        vibration = CameraVibration(
            s.encoders,
            self.world,
            rng_vib,
            stop_period_s=traj.duration_s / max(1, s.trajectory.waypoints - 1),
            horizon_s=float(self.times_s[-1]) + 1.0,
        )
        renderer = RGBDRenderer(self.world)
        occluders = self.world.occluders  # only other objects or a bin make visib_fract differ from 1
        keyframes = set(self.keyframes)
        T_base_obj = [o.T_base_obj.copy() for o in self.world.objects]
        pending: deque[Future] = deque()
        last_image_s = -np.inf
        try:
            with ThreadPoolExecutor(max_workers=1, thread_name_prefix="sensor-noise") as pool:
                for i, t_img in enumerate(self.times_s):
                    robot.step_until(float(t_img), q_ref)
                    vibration.apply(robot.model, robot.time_s)
                    robot.forward()
                    rgb, depth, mask = renderer.render(robot.data)
                    silhouette = renderer.target_silhouette_px(robot.data) if occluders else None
                    frame = Frame(
                        index=i,
                        time_s=robot.time_s,
                        rgb=rgb,
                        depth_m=depth,
                        mask=mask,
                        joints_rad=encoders.read(robot, robot.time_s),
                        joints_true_rad=robot.q_true(),
                        T_base_cam_gt=robot.T_base_cam_true(),
                        T_base_obj_gt=T_base_obj,
                        is_keyframe=i in keyframes,
                        joint_stream=streamed.stream(robot, last_image_s, robot.time_s),
                        target_silhouette_px=silhouette,
                    )
                    last_image_s = robot.time_s
                    pending.append(pool.submit(add_noise, frame))
                    if len(pending) > 1:
                        yield pending.popleft().result()
                while pending:
                    yield pending.popleft().result()
        finally:
            for future in pending:
                future.cancel()
            renderer.close()
