"""Robot side of the scan: stepping the physics under the servos, and what the encoders report.

The encoders carry the misalignment sources the paper names (its §2.1): noise and quantization of
the joint readings, a latency between image time and encoder time (PC-controller communication
delay), and vibration of the camera relative to the flange.
"""

from __future__ import annotations

import bisect

import mujoco
import numpy as np

from scanbot.config import EncoderSpec
from scanbot.geometry.camera import convert_camera_axes
from scanbot.geometry.se3 import make_T, quat_wxyz_from_R, so3_exp
from scanbot.sim.world import World


class RobotSim:
    """Steps MuJoCo while the position servos track q_ref(t); logs the true joint angles at every
    physics step so that stale (latency-shifted) readings can be served."""

    def __init__(self, world: World, q_start: np.ndarray) -> None:
        self.world = world
        self.model = world.model
        self.data = mujoco.MjData(self.model)
        self.data.qpos[world.qpos_adr] = q_start  # initial state, before any stepping
        self.data.ctrl[:] = q_start
        mujoco.mj_forward(self.model, self.data)
        self._t_log: list[float] = [0.0]
        self._q_log: list[np.ndarray] = [self.q_true()]

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    def q_true(self) -> np.ndarray:
        return self.data.qpos[self.world.qpos_adr].copy()

    def step_until(self, t_s: float, q_ref) -> None:
        """Advance physics to time t_s, commanding ctrl = q_ref(time) at each step."""
        dt = self.model.opt.timestep
        while self.data.time + 0.5 * dt < t_s:
            self.data.ctrl[:] = q_ref(self.data.time)
            mujoco.mj_step(self.model, self.data)
            self._t_log.append(float(self.data.time))
            self._q_log.append(self.q_true())

    def forward(self) -> None:
        """Recompute positions (after the camera mount was moved) for rendering."""
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)

    def q_at(self, t_s: float) -> np.ndarray:
        """True joint angles at time t_s (linear interpolation of the physics log)."""
        t_s = min(max(t_s, self._t_log[0]), self._t_log[-1])
        i = bisect.bisect_left(self._t_log, t_s)
        if i == 0:
            return self._q_log[0].copy()
        t0, t1 = self._t_log[i - 1], self._t_log[i]
        a = 0.0 if t1 == t0 else (t_s - t0) / (t1 - t0)
        return (1 - a) * self._q_log[i - 1] + a * self._q_log[i]

    def T_base_cam_true(self) -> np.ndarray:
        """Ground-truth camera pose (OpenCV axes), vibration included."""
        c = self.world.camera_id
        T_base_mjcam = make_T(self.data.cam_xmat[c].reshape(3, 3), self.data.cam_xpos[c])
        return convert_camera_axes(T_base_mjcam)


class Encoders:
    """Joint readings as the robot controller reports them alongside an image taken at t.
    ``joint_offsets_rad`` are the kinematic model's zero errors (the device's, fixed)."""

    def __init__(
        self, spec: EncoderSpec, rng: np.random.Generator, joint_offsets_rad: np.ndarray | None = None
    ) -> None:
        self.spec = spec
        self.rng = rng
        self.offsets = joint_offsets_rad

    def read(self, robot: RobotSim, t_image_s: float) -> np.ndarray:
        """The reading reported with an image taken at ``t_image_s``: a sample as old as the
        latency (and its jitter)."""
        s = self.spec
        age = s.latency_s if s.latency else 0.0
        if s.latency_jitter_s > 0:  # the latest controller sample is up to one cycle old
            age += self.rng.uniform(0.0, s.latency_jitter_s)
        return self.sample(robot, t_image_s - age)

    def stream(self, robot: RobotSim, after_s: float, until_s: float) -> np.ndarray:
        """The controller's stream between two images: its samples at the ticks of ``rate_hz``
        whose arrival (the tick plus the latency) falls in (after_s, until_s], as rows
        (arrival time s, six joint readings rad)."""
        s = self.spec
        delay = s.latency_s if s.latency else 0.0
        first = 0 if not np.isfinite(after_s) else max(0, int(np.floor((after_s - delay) * s.rate_hz)) + 1)
        last = int(np.floor((until_s - delay) * s.rate_hz))
        ticks = [k / s.rate_hz for k in range(first, last + 1)]
        rows = [np.concatenate([[tick + delay], self.sample(robot, tick)]) for tick in ticks]
        return np.array(rows).reshape(-1, 7)

    def sample(self, robot: RobotSim, t_sample_s: float) -> np.ndarray:
        """What the encoders read at ``t_sample_s``: the true angles, the joint zeros' errors,
        noise and quantization."""
        s = self.spec
        q = robot.q_at(t_sample_s)
        if self.offsets is not None:
            q = q + self.offsets
        if s.noise and s.noise_std_rad > 0:
            q = q + self.rng.normal(0.0, s.noise_std_rad, q.shape)
        if s.quantization and s.resolution_rad > 0:
            q = np.round(q / s.resolution_rad) * s.resolution_rad
        return q


class CameraVibration:
    """What moves the camera unseen by the encoders, applied to the MuJoCo camera's pose on
    tool0: vibration on its mount (per axis a sum of sinusoids at the given frequencies with
    seeded phases) and the arm's repeatability error (an offset of the tool drawn afresh every
    ``stop_period_s``, about a waypoint's spacing, and interpolated between; 3 sigma per axis =
    ``repeatability_m``)."""

    def __init__(
        self,
        spec: EncoderSpec,
        world: World,
        rng: np.random.Generator,
        *,
        stop_period_s: float = 1.0,
        horizon_s: float = 0.0,
    ) -> None:
        self.vibrating = spec.vibration and (
            spec.vibration_amplitude_m > 0 or spec.vibration_amplitude_deg > 0
        )
        self.enabled = self.vibrating or spec.repeatability_m > 0
        self.world = world
        self.freqs = np.asarray(spec.vibration_frequencies_hz)
        n = len(self.freqs)
        # amplitude split over the frequencies so the peak is about the configured amplitude
        self.amp_m = spec.vibration_amplitude_m / np.sqrt(n)
        self.amp_rad = np.radians(spec.vibration_amplitude_deg) / np.sqrt(n)
        self.phases = rng.uniform(0.0, 2 * np.pi, size=(6, n))
        self.period_s = stop_period_s
        self.stops_m = None
        if spec.repeatability_m > 0:  # drawn after the phases: vibration alone stays as it was
            n_stops = int(np.ceil(horizon_s / stop_period_s)) + 2
            self.stops_m = rng.normal(0.0, spec.repeatability_m / 3.0, size=(n_stops, 3))

    def offset(self, t_s: float) -> np.ndarray:
        """Perturbation T_cam_cam', shape (4, 4), at time t_s (the repeatability offset is a
        translation of the tool, expressed here in the camera frame: only its size matters)."""
        rot, trans = np.zeros(3), np.zeros(3)
        if self.vibrating:
            waves = np.sin(2 * np.pi * self.freqs * t_s + self.phases).sum(axis=1)
            rot, trans = self.amp_rad * waves[3:], self.amp_m * waves[:3]
        if self.stops_m is not None:
            k = min(max(t_s / self.period_s, 0.0), len(self.stops_m) - 1.000001)
            i, a = int(k), k - int(k)
            trans = trans + (1 - a) * self.stops_m[i] + a * self.stops_m[i + 1]
        return make_T(so3_exp(rot), trans)

    def apply(self, model: mujoco.MjModel, t_s: float) -> None:
        if not self.enabled:
            return
        T_tool_cam = self.world.T_tool_cam @ self.offset(t_s)
        T = convert_camera_axes(T_tool_cam)
        cid = self.world.camera_id
        model.cam_pos[cid] = T[:3, 3]
        model.cam_quat[cid] = quat_wxyz_from_R(T[:3, :3])
