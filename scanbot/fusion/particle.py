"""Particle-filter evidence fusion (papers 003 and 004, Lee et al.).

The object pose in the base frame is represented by k particles. The robot's motion is known
(encoders) and the object does not move in the base frame, so the prediction is a small diffusion.
The observation likelihood is eq. (7) of paper 004: four designated points transformed by the
particle pose and by each observed pose, the Mahalanobis distance with the matching-error
covariance S_j, weighted by the observation's similarity w_j:

    p(Z_t | O_i) = sum_j w_j exp(-0.5 sum_l (Ob_TP_l^j - St_TP_l^i)^T S_j^-1 (Ob_TP_l^j - St_TP_l^i))

Here the points are the bounding-box centre and three points half a diameter along the axes, and
S_j = sigma^2 / w_j I (a less similar match is less certain). After weighting, k - k_a particles
are resampled (systematic) and k_a are drawn from the current observations, so the filter does
not degenerate. The filter has converged when the particles' spread falls below the thresholds;
the frame count until then is reported (paper 004: about five).

The object stands still in the base frame, so a pose's evidence is the product of eq. (7) over
every frame so far, and the particles are weighed by that, not by the last frame's alone: with
the last frame's alone, the belief follows whichever pose its latest frames agree on (LINE-2D on
the elbow: one wrong pose 65-70 deg off wins the first frame and the last four, and the filter
ended there in 20 of 20 trials). An observation counts as its symmetric copy nearest the
belief, in which the particles are kept too, and one beyond the validation gate as at the gate.
"""

from __future__ import annotations

import numpy as np

from scanbot.config import ParticleSpec
from scanbot.fusion.base import FusionResult, FusionStrategy, ViewEstimates, register
from scanbot.fusion.means import chordal_mean, karcher_mean, weighted_translation_mean
from scanbot.geometry.se3 import (
    make_T,
    norms,
    project_to_so3,
    rotation_distances,
    so3_exp_batch,
    so3_log_batch,
)
from scanbot.geometry.symmetry import apply_symmetries, symmetric_traces

# validation gate: the chi-square 99.9 % quantile for 12 degrees of freedom (four points x three
# coordinates); an observation beyond it counts as at it, so a frame beyond it from every particle
# does not change the weights
GATE_M2 = 32.91


def _perturb(
    R: np.ndarray, t: np.ndarray, rng: np.random.Generator, sigma_t: float, sigma_r: float
) -> tuple[np.ndarray, np.ndarray]:
    """Each pose (rotations (n, 3, 3), translations (n, 3)) moved by a random rotation of
    sigma_r per axis (rad, in the pose's frame) and a random translation of sigma_t (m). Draws,
    per pose, three rotation then three translation normals."""
    z = rng.standard_normal((len(R), 6))
    return R @ so3_exp_batch(sigma_r * z[:, :3]), t + sigma_t * z[:, 3:]


def _stack(poses: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    T = np.asarray(poses, float).reshape(-1, 4, 4)
    return T[:, :3, :3].copy(), T[:, :3, 3].copy()


def _clear_lead(values: np.ndarray, margin: float) -> bool:
    """Whether the largest of each row of ``values`` (k, s) leads the next by more than margin."""
    if values.shape[1] < 2:
        return True
    if values.shape[1] == 2:  # a 2-fold symmetry, the common case
        return bool(np.all(np.abs(values[:, 0] - values[:, 1]) > margin))
    top2 = np.partition(values, -2, axis=1)[:, -2:]
    return bool(np.all(top2[:, 1] - top2[:, 0] > margin))


class SymmetryReference:
    """The rotation by which the particles and the observations of a symmetric object are taken
    as their nearest symmetric copy: the Karcher mean (eq. 6) of a subset of the particles.

    Only which copy is nearest depends on it, never a number. So the projection of the plain
    mean onto SO(3) (the chordal mean, eq. 10-11), x, stands in for it where a bound on the
    distance between the two shows every choice the same. The Karcher mean of rotations within
    rho < pi/2 of x lies in that convex ball, so rho is a bound (from the traces alone); and
    within |grad| / (rho cot rho) of x, grad being the mean of the logarithms at x (half the
    squared distance to each rotation has a Hessian of at least rho cot rho there: SO(3) has
    curvature 1/4), the bound computed where the first leaves a choice unclear. A choice whose
    lead is within twice the bound (an angle; sqrt(6) times it for a trace) is made with the
    Karcher mean, computed then, as is every later one. The choices are the Karcher mean's bit
    for bit; on the default run (the tee, a 2-fold symmetry) LINE-2D + particle needs the
    tighter bound in 8 of 139 steps and the Karcher mean in none, PPF + particle the Karcher
    mean in 8 of 14."""

    def __init__(self, R_exact: np.ndarray | None = None, R_set: np.ndarray | None = None) -> None:
        self._set = R_set
        self._tight = True
        if R_exact is not None:
            self.R, self.bound_rad = R_exact, 0.0
            return
        self.R = project_to_so3(R_set.sum(0))
        # first the coarse bound, rho itself (the mean lies in the ball), from the traces
        # tr(x^T R_i) alone; 1e-7 covers arccos's rounding near 0
        cos = (R_set.reshape(-1, 9) @ self.R.reshape(9) - 1) / 2
        rho = float(np.arccos(np.clip(cos.min(), -1.0, 1.0))) + 1e-7
        self.bound_rad, self._tight = (rho, False) if rho < np.pi / 2 - 1e-6 else (np.inf, True)

    def tighten(self) -> None:
        """The bound |grad| / (rho cot rho), from the logarithms at the stand-in."""
        logs = so3_log_batch(self.R.T @ self._set)
        rho = float(norms(logs).max())
        gradient = float(np.linalg.norm(logs.mean(0)))
        if rho < 1e-9:  # all one rotation: the means agree to rounding
            self.bound_rad = 1e-9
        elif rho < np.pi / 2 - 1e-6:
            self.bound_rad = gradient / (rho / np.tan(rho)) + 1e-9  # + the iteration's 1e-12 tolerance
        else:
            self.bound_rad = np.inf
        self._tight = True

    def _exact(self) -> None:
        self.R, self.bound_rad = karcher_mean(self._set), 0.0

    def _clear(self, traces: np.ndarray) -> bool:
        """Whether every row's largest trace leads by more than twice the stand-in's trace error
        (sqrt(6) x the bound); the bound tightened first where the coarse one leaves it unclear.
        With the Karcher mean itself every choice is clear."""
        if self.bound_rad == 0:
            return True
        if _clear_lead(traces, 2 * np.sqrt(6) * self.bound_rad + 1e-9):
            return True
        if not self._tight:
            self.tighten()
            return self._clear(traces)
        return False

    def align_all(self, R: np.ndarray, t: np.ndarray, S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """align_all_to_symmetric with the reference's rotation."""
        if len(S) == 1:
            return R, t
        traces = symmetric_traces(R, self.R, S)
        if not self._clear(traces):
            self._exact()
            traces = symmetric_traces(R, self.R, S)
        return apply_symmetries(R, t, S[np.argmax(traces, axis=1)])

    def align(self, T: np.ndarray, S: np.ndarray) -> np.ndarray:
        """align_to_symmetric with the reference's rotation (the nearest by eq. 3, the first of
        equal ones; with the stand-in, the largest trace, as clear)."""
        candidates = T @ S
        if self.bound_rad > 0:
            traces = symmetric_traces(candidates[:, :3, :3], self.R, np.eye(4)[None])[:, 0]
            if self._clear(traces[None]):
                return candidates[int(np.argmax(traces))]
            self._exact()
        return candidates[int(np.argmin(rotation_distances(self.R, candidates[:, :3, :3])))]


class FrameEvidence:
    """Every frame's observations so far, and the log of eq. (7)'s likelihood of each frame at a
    pose, summed over the frames. An observation of a symmetric object counts as its symmetric
    copy nearest the belief (the designated points are not symmetric; the particles are kept in
    that copy too), and one beyond the gate as at the gate: a frame that no pose explains says
    nothing about any."""

    def __init__(self, P_t: np.ndarray, symmetries: list[np.ndarray], sigma_m: float) -> None:
        self.P_t = P_t  # (3, 4) the designated points, model frame
        self.S = np.asarray(symmetries, float).reshape(-1, 4, 4)
        self.sigma = sigma_m
        # every frame's observations, in order: (N, 3, 3), (N, 3), (N,); and each frame's count
        self.R, self.t, self.weights = np.empty((0, 3, 3)), np.empty((0, 3)), np.empty(0)
        self.counts: list[int] = []
        self.last: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # the latest frame's

    def add(self, observations: list[tuple[np.ndarray, float]]) -> None:
        R, t = _stack([T for T, _ in observations])
        w = np.array([max(s, 1e-6) for _, s in observations])
        self.R, self.t = np.concatenate([self.R, R]), np.concatenate([self.t, t])
        self.weights = np.concatenate([self.weights, w])
        self.counts.append(len(w))
        self.last = (R, t, w)

    def log_likelihood(self, R: np.ndarray, t: np.ndarray, ref: SymmetryReference) -> np.ndarray:
        """The log evidence (k,) of every frame so far at each pose (rotations (k, 3, 3),
        translations (k, 3)), each observation as its symmetric copy nearest the reference."""
        R_obs, t_obs = ref.align_all(self.R, self.t, self.S)
        origin = t.mean(0)  # differences of squares stay exact to ~1e-12 m^2 near the object
        X = (R @ self.P_t + (t - origin)[:, :, None]).reshape(len(R), 12)
        B = (R_obs @ self.P_t + (t_obs - origin)[:, :, None]).reshape(len(R_obs), 12)
        w = self.weights
        # |X - B|^2 as |X|^2 + |B|^2 - 2 X.B, then the Mahalanobis term m2 = d2 w / sigma^2 at
        # most the gate: in place, the same operations in the same order
        m2 = (X**2).sum(1)[:, None] + (B**2).sum(1)[None] - 2 * (X @ B.T)
        np.maximum(m2, 0.0, out=m2)
        np.multiply(m2, w, out=m2)
        np.divide(m2, self.sigma**2, out=m2)
        np.minimum(m2, GATE_M2, out=m2)
        if len(w) == len(self.counts):  # one observation a frame: the log of each term directly
            return np.log(w).sum() - 0.5 * m2.sum(1)
        like = w * np.exp(-0.5 * m2)  # (k, N)
        starts = np.cumsum([0] + self.counts[:-1])
        return np.log(np.add.reduceat(like, starts, axis=1)).sum(1)


@register
class ParticleFusion(FusionStrategy):
    name = "particle"
    spec_class = ParticleSpec

    def __init__(self, spec: ParticleSpec) -> None:
        super().__init__(spec)
        self.k = spec.particles
        self.k_a = spec.from_observations
        self.diffusion_m, self.diffusion_rad = spec.diffusion_m, np.radians(spec.diffusion_deg)
        self.sigma = spec.observation_sigma_m
        self.converged_m, self.converged_rad = spec.converged_m, np.radians(spec.converged_deg)

    def _points(self, diameter_m: float, centre_obj: np.ndarray) -> np.ndarray:
        """The designated points: the bounding-box centre and half a diameter along each axis."""
        a = diameter_m / 2
        return np.array([[0, 0, 0], [a, 0, 0], [0, a, 0], [0, 0, a]], dtype=float) + centre_obj

    def _fuse(
        self,
        views: list[ViewEstimates],
        *,
        symmetries: list[np.ndarray],
        diameter_m: float,
        centre_obj: np.ndarray,
        seed: int,
    ) -> FusionResult:
        rng = np.random.default_rng(seed)
        P_t = self._points(diameter_m, centre_obj).T  # (3, 4)
        evidence = FrameEvidence(P_t, symmetries, self.sigma)
        first = views[0].candidates
        w0 = np.array([s for _, s in first], dtype=float) + 1e-9
        picks = rng.choice(len(first), size=self.k, p=w0 / w0.sum())
        R0, t0 = _stack([T for T, _ in first])
        R, t = _perturb(R0[picks], t0[picks], rng, 5 * self.diffusion_m, 5 * self.diffusion_rad)
        evidence.add(first)
        converged_at = None
        belief = (R, t)
        steps = []  # (frame index, particle positions after resampling), for the recording
        ref = SymmetryReference(first[0][0][:3, :3])
        for step, view in enumerate(views[1:], start=2):
            R, t = _perturb(R, t, rng, self.diffusion_m, self.diffusion_rad)  # prediction
            # the evidence cannot tell symmetric copies apart, and a mean over two is neither
            R, t = ref.align_all(R, t, evidence.S)
            if len(evidence.S) > 1:  # without symmetries no choice depends on the reference
                ref = SymmetryReference(R_set=R[:: max(1, self.k // 50)])
            obs = [(ref.align(T, evidence.S), s) for T, s in view.candidates]
            evidence.add(obs)
            # the object stands still: each particle is weighed by eq. (7) of every frame so far,
            # not of this frame alone, so that a run of wrong frames cannot take the belief
            log_e = evidence.log_likelihood(R, t, ref)
            weights = np.exp(log_e - log_e.max())
            weights /= weights.sum()
            # systematic resampling to k - k_a, plus k_a drawn from the observations
            positions = (rng.random() + np.arange(self.k - self.k_a)) / (self.k - self.k_a)
            idx = np.minimum(np.searchsorted(np.cumsum(weights), positions), self.k - 1)
            resampled = (R[idx], t[idx])
            steps.append((view.index, resampled[1]))
            if converged_at is None:  # the belief: the resampled particles, before the fresh draws
                spread_m, spread_rad = self._spread(*resampled)
                if spread_m <= self.converged_m and spread_rad <= self.converged_rad:
                    converged_at = step
            R_obs, t_obs, w = evidence.last  # this frame's
            draws = rng.choice(len(obs), size=self.k_a, p=w / w.sum())
            R_new, t_new = _perturb(R_obs[draws], t_obs[draws], rng, self.diffusion_m, self.diffusion_rad)
            R, t = np.concatenate([resampled[0], R_new]), np.concatenate([resampled[1], t_new])
            belief = resampled
        R_b, t_b = ref.align_all(*belief, evidence.S)
        mean = make_T(karcher_mean(R_b), weighted_translation_mean(t_b))
        spread_m, spread_rad = self._spread(R_b, t_b)
        close = np.mean(norms(t_b - mean[:3, 3]) < 2 * self.converged_m)
        return FusionResult(
            mean,
            float(close),
            details={
                "converged_after_frames": converged_at,
                "frames": len(views),
                "spread_mm": spread_m * 1000,
                "spread_deg": float(np.degrees(spread_rad)),
            },
            trace={"particles": steps},
        )

    def _spread(self, R: np.ndarray, t: np.ndarray) -> tuple[float, float]:
        """(RMS distance of the particle positions from their mean, mean rotation angle from the
        particles' mean rotation); the rotation part is compared after the translation part."""
        mean_R = chordal_mean(R[:: max(1, len(R) // 60)])
        spread_t = float(np.sqrt(((t - t.mean(0)) ** 2).sum(1).mean()))
        spread_r = float(np.mean(norms(so3_log_batch(np.swapaxes(R[::5], 1, 2) @ mean_R))))
        return spread_t, spread_r
