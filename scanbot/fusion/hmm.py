"""HMM over viewpoint sectors (paper 002, eq. 1-7), and its ablation with constant transitions.

Hidden states: sectors of the viewpoint from which the camera sees the object (azimuth x
elevation bins of the camera position in the object frame). Initial probabilities by the sectors'
aperture (eq. 1). Transitions from the measured camera motion between frames, the encoders
playing the IMU's part: the change of the camera's heading and tilt (eq. 3) shifts the back-
projected interval of each state (eq. 5), and a_ij = |L_j ∩ R_i| / |L_j| (eq. 6), per angle, the
two angles multiplied; rows are normalised. Emissions (eq. 7): the best estimate score in each
sector of the frame (for line2d, the best template score there). Viterbi gives the most probable
sector sequence and so one estimate per frame, the best in its state's sector; the pose is their
median (medoid rotation, median translation, modulo the symmetries): the object does not move. ``constant=True`` is
the paper's "mHMM" ablation (all transitions equal), which measures what the motion information
adds.
"""

from __future__ import annotations

import numpy as np

from scanbot.config import HMMSpec
from scanbot.fusion.base import FusionResult, FusionStrategy, ViewEstimates, register
from scanbot.geometry.se3 import inv_T
from scanbot.geometry.symmetry import median_pose

EMISSION_FLOOR = 1e-3  # a sector with no estimate is unlikely, not impossible
# a transition the camera motion rules out is all but impossible (27.6 nats, four frames of the
# strongest evidence against the emission floor); a floor rather than 0 keeps the path from
# hanging on whether a standing camera moved by 0 or by 1e-14 degrees
TRANSITION_FLOOR = 1e-12


def interval_overlap(a0: float, a1: float, b0: float, b1: float) -> float:
    return max(0.0, min(a1, b1) - max(a0, b0))


def circular_overlap(a0: float, a1: float, b0: float, b1: float, period: float = 360.0) -> float:
    """Length of [a0, a1) ∩ [b0, b1) on a circle of the given period (degrees)."""
    return sum(interval_overlap(a0, a1, b0 + k * period, b1 + k * period) for k in (-1, 0, 1))


def transition_1d(edges: np.ndarray, delta: float, *, circular: bool) -> np.ndarray:
    """Eq. (4)-(6) for one angle: a_ij = |L_j ∩ R_i| / |L_j| with R_i = [e_i, e_i+1) and
    L_j = [e_j - delta, e_j+1 - delta); rows normalised (a row with no overlap stays put)."""
    n = len(edges) - 1
    A = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            L0, L1 = edges[j] - delta, edges[j + 1] - delta
            overlap = (
                circular_overlap(edges[i], edges[i + 1], L0, L1)
                if circular
                else interval_overlap(edges[i], edges[i + 1], L0, L1)
            )
            A[i, j] = overlap / (L1 - L0)
    rows = A.sum(1, keepdims=True)
    A = np.where(rows > 0, A / np.maximum(rows, 1e-12), np.eye(n))
    return A


def viterbi(log_pi: np.ndarray, log_A: list[np.ndarray], log_B: np.ndarray) -> tuple[list[int], float]:
    """Most probable state sequence. log_pi (N,), log_A: T-1 matrices (N, N), log_B (T, N)."""
    T, N = log_B.shape
    delta = log_pi + log_B[0]
    back = np.zeros((T, N), dtype=int)
    for t in range(1, T):
        scores = delta[:, None] + log_A[t - 1]
        back[t] = np.argmax(scores, axis=0)
        delta = scores[back[t], np.arange(N)] + log_B[t]
    path = [int(np.argmax(delta))]
    for t in range(T - 1, 0, -1):
        path.append(int(back[t, path[-1]]))
    return path[::-1], float(delta.max())


def heading_and_tilt_deg(T_base_cam: np.ndarray) -> tuple[float, float]:
    """Azimuth of the camera's optical axis about the vertical, and its elevation, degrees. An
    eye-in-hand camera orbiting an object while looking at it turns its heading by the same angle
    as its viewpoint moves around the object."""
    z = T_base_cam[:3, 2]
    return float(np.degrees(np.arctan2(z[1], z[0]))), float(np.degrees(np.arcsin(np.clip(-z[2], -1, 1))))


@register
class HMMFusion(FusionStrategy):
    name = "hmm"
    spec_class = HMMSpec
    constant = False

    def __init__(self, spec: HMMSpec) -> None:
        super().__init__(spec)
        self.az_edges = np.linspace(-180.0, 180.0, spec.azimuth_bins + 1)
        self.el_edges = np.linspace(0.0, 90.0, spec.elevation_bins + 1)

    @property
    def n_states(self) -> int:
        return (len(self.az_edges) - 1) * (len(self.el_edges) - 1)

    def sector(
        self, T_base_obj: np.ndarray, T_base_cam: np.ndarray, centre_obj: np.ndarray | None = None
    ) -> int:
        """The state of a view: the camera position in the object frame, seen from the object's
        bounding-box centre, as azimuth x elevation."""
        c = (inv_T(T_base_obj) @ T_base_cam)[:3, 3]
        if centre_obj is not None:
            c = c - centre_obj
        # LINE-2D's templates look from icosphere vertices, which lie on the bin edges (azimuth
        # 90, -180): rounded to 1e-9 degrees (and 180 taken as -180), such a pose falls in the same
        # bin whatever rounding error it carries (a BOP round trip's 1e-16 moved six of them)
        az = (round(float(np.degrees(np.arctan2(c[1], c[0]))), 9) + 180.0) % 360.0 - 180.0
        el = round(float(np.degrees(np.arcsin(np.clip(c[2] / max(np.linalg.norm(c), 1e-12), -1, 1)))), 9)
        i = min(np.searchsorted(self.az_edges, az, side="right") - 1, len(self.az_edges) - 2)
        j = min(max(np.searchsorted(self.el_edges, el, side="right") - 1, 0), len(self.el_edges) - 2)
        return int(i * (len(self.el_edges) - 1) + j)

    def transition(self, T_prev_cam: np.ndarray, T_cam: np.ndarray) -> np.ndarray:
        """Eq. (3)-(6) from the measured camera motion (or constant, for mHMM)."""
        n = self.n_states
        if self.constant:
            return np.full((n, n), 1.0 / n)
        h0, e0 = heading_and_tilt_deg(T_prev_cam)
        h1, e1 = heading_and_tilt_deg(T_cam)
        d_az = (h1 - h0 + 180.0) % 360.0 - 180.0
        A_az = transition_1d(self.az_edges, d_az, circular=True)
        A_el = transition_1d(self.el_edges, e1 - e0, circular=False)
        return np.kron(A_az, A_el)  # state index = az * n_el + el

    def _fuse(
        self,
        views: list[ViewEstimates],
        *,
        symmetries: list[np.ndarray],
        diameter_m: float,
        centre_obj: np.ndarray,
        seed: int,
    ) -> FusionResult:
        n = self.n_states
        B = np.full((len(views), n), EMISSION_FLOOR)
        best_in: list[dict[int, tuple[np.ndarray, float]]] = []
        for t, v in enumerate(views):
            per = {}
            for T, s in v.candidates:
                k = self.sector(T, v.T_base_cam, centre_obj)
                if s > B[t, k]:
                    B[t, k] = s
                    per[k] = (T, s)
            best_in.append(per)
        log_pi = np.log(np.full(n, 1.0 / n))  # eq. (1): equal apertures
        log_A = [
            np.log(np.maximum(self.transition(a.T_base_cam, b.T_base_cam), TRANSITION_FLOOR))
            for a, b in zip(views, views[1:], strict=False)
        ]
        path, log_p = viterbi(log_pi, log_A, np.log(B))
        # the Viterbi path selects one estimate per frame (paper 002: "the poses selected for each
        # query"); the object does not move, so all of them estimate one pose: their median.
        # Taking the latest alone hands the result to whatever the last frames saw (on the elbow
        # the arm's last four frames repeat a template 71 degrees off)
        chosen = [(t, *best_in[t][path[t]]) for t in range(len(views)) if path[t] in best_in[t]]
        if not chosen:
            return FusionResult(
                None, 0.0, "the Viterbi path visits no sector with an estimate", details={"state_path": path}
            )
        T = median_pose([T for _, T, _ in chosen], symmetries)
        score = float(np.mean([s for _, _, s in chosen]))
        details = {
            "state_path": path,
            "frames_selected": [views[t].index for t, _, _ in chosen],
            "log_prob": log_p,
        }
        return FusionResult(T, score, details=details)


@register
class ConstantHMMFusion(HMMFusion):
    """The paper's mHMM ablation: constant transition probabilities."""

    name = "mhmm"
    constant = True
