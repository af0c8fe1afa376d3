"""Occlusion-aware LINE-2D similarity: a template's features that something in front of the
object hides score as unknown (half), instead of counting as features the image lacks.

OpenCV's matcher scores a template by all its features (gradients on the silhouette): a part a
neighbour hides a third of scores two thirds at best, below any threshold that keeps false
matches out, although what is visible fits exactly. Here the matcher runs at a lower floor
(matcher_floor) and every match is judged against the frame's depth (docs/line2d.md):

1. The surface it matched: the median of the measured depths at the template's 32 interior
   surface pixels less the median of their depths relative to the template's surface, again
   without the pixels in front of the object's nearest point (an occluder's).
2. A feature is hidden when even the farthest depth within T x T pixels of it lies more than
   ``OCCLUSION_MARGIN_M`` in front of the object's nearest point as the match places it. A
   feature where the depth is farther, or absent, is visible, matched or not: the object is
   missing there, or the match is off. (Against the nearest point, not the template's depth at
   the feature: a template a few degrees off, or a wrong one, would find the object's own nearer
   surface in front of its features and be excused for them.)
3. Every feature scores as OpenCV scores it (the response of section 2.4 of Hinterstoisser et
   al., PAMI 2012, on the orientations spread over T x T pixels), a hidden one at least
   HIDDEN_SCORE; at most ``max_occluded_fraction`` of a match's features are excused (with more
   hidden, OpenCV's score stands), and a partly hidden match is moved within T pixels to where
   it scores best.

A match none of whose features is hidden keeps OpenCV's similarity. Every match of a frame is
judged at once (arrays of matches x features).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

# in front of the object's nearest point by more than this: hidden. Above the sensor's depth
# noise at the scan's range (a few mm, docs/realism.md) and the error of a match's surface
# depth, below the size of a part that can stand in front
OCCLUSION_MARGIN_M = 0.01
# what a hidden feature scores at least, of OpenCV's 4 for a perfect one: half, as what it would
# show is unknown. Not the visible features alone, which would let a wrong pose hide the
# features that tell it from the true one behind a neighbour and lose nothing; not what it
# matches (OpenCV's), which fails the true pose under a neighbour
HIDDEN_SCORE = 2.0
SURFACE_SAMPLES = 32  # mask pixels per template that place its surface in the frame's depth
SAMPLE_INSET_PX = (10, 6, 3, 0)  # how far inside the silhouette they lie: the most that leaves enough


@dataclass
class OcclusionTables:
    """Per template (N of them), padded to the most features any has (F): what the judgement
    needs. Pixels are relative to the template's box; depths relative to the median depth of
    the template's visible surface."""

    features: np.ndarray  # (N, F, 3) int: x, y, orientation label [0, 8); label -1 pads
    samples: np.ndarray  # (N, S, 2) int: x, y of mask pixels spread over its interior
    sample_depth_m: np.ndarray  # (N, S)
    near_m: np.ndarray  # (N,) the visible surface's nearest point (<= 0)

    KEYS = ("features", "samples", "sample_depth_m", "near_m")

    @classmethod
    def stack(cls, rows: list[tuple]) -> OcclusionTables:
        """From template_row()s."""
        F = max((len(r[0]) for r in rows), default=0)
        n = len(rows)
        features = np.full((n, F, 3), -1, np.int16)
        for i, (f, *_) in enumerate(rows):
            features[i, : len(f)] = f
        samples = np.array([r[1] for r in rows], np.int16).reshape(n, SURFACE_SAMPLES, 2)
        sample_depth = np.array([r[2] for r in rows], np.float32).reshape(n, SURFACE_SAMPLES)
        return cls(features, samples, sample_depth, np.array([r[3] for r in rows], np.float32))

    def arrays(self) -> dict[str, np.ndarray]:
        return {f"occlusion_{k}": getattr(self, k) for k in self.KEYS}

    @classmethod
    def from_arrays(cls, z) -> OcclusionTables:
        return cls(*(z[f"occlusion_{k}"] for k in cls.KEYS))

    def __len__(self) -> int:
        return len(self.features)


def template_row(features: np.ndarray, depth_m: np.ndarray, mask: np.ndarray, box) -> tuple:
    """One template's entry for OcclusionTables.stack: its full-resolution features (F, 3) as
    OpenCV stored them (relative to its box), the rendered depth and mask of its source image."""
    x, y, w, h = box
    surface = depth_m[mask & (depth_m > 0)]
    median = float(np.median(surface))
    inside = mask[y : y + h, x : x + w] & (depth_m[y : y + h, x : x + w] > 0)
    # well inside the silhouette, so that a match a few pixels off (the spreading tolerates
    # T = 5) still finds its samples on the object, not on what lies beside or behind it
    for margin_px in SAMPLE_INSET_PX:
        core = cv2.erode(inside.astype(np.uint8), np.ones((2 * margin_px + 1,) * 2, np.uint8)) > 0
        if core.sum() >= 2 * SURFACE_SAMPLES:
            break
    py, px = np.nonzero(core)
    if len(px) == 0:  # nothing to place it by: its surface is unknown, it hides nothing
        nothing = np.zeros((SURFACE_SAMPLES, 2), int), np.full(SURFACE_SAMPLES, np.nan)
        return features, *nothing, float(surface.min()) - median
    pick = np.linspace(0, len(px) - 1, SURFACE_SAMPLES).round().astype(int)  # spread in raster order
    samples = np.stack([px[pick], py[pick]], axis=1)
    sample_depth = depth_m[y + py[pick], x + px[pick]] - median
    return features, samples, sample_depth, float(surface.min()) - median


def spread(quantized: np.ndarray, T: int) -> np.ndarray:
    """OpenCV's spreading (section 2.3): each pixel ORs the orientation bits of the T x T pixels
    below and to its right."""
    h, w = quantized.shape
    out = np.zeros_like(quantized)
    for r in range(T):
        for c in range(T):
            out[: h - r, : w - c] |= quantized[r:, c:]
    return out


def _similarity_lut() -> np.ndarray:
    labels = np.arange(8)[:, None]
    bits = np.arange(256)[None, :]
    best = np.zeros((8, 256), np.int64)
    for j in range(8):
        d = np.minimum(np.abs(labels - j), 8 - np.abs(labels - j))
        best = np.maximum(best, np.where((bits >> j) & 1, 4 - d, 0))
    return best


# OpenCV's SIMILARITY_LUT, by label (8) and spread orientation bits (256)
_LUT = _similarity_lut()


def feature_scores(labels: np.ndarray, bits: np.ndarray) -> np.ndarray:
    """OpenCV's SIMILARITY_LUT: a feature of orientation label i [0, 8) against a pixel's spread
    orientation bits scores 4 minus the circular distance to the nearest orientation set, at
    least 0 (orientations modulo 180 degrees in 8 bins). Padding labels (-1) score 0."""
    labels = np.asarray(labels)
    return np.where(labels >= 0, _LUT[np.maximum(labels, 0), np.asarray(bits, np.int64)], 0)


def _at(image: np.ndarray, x: np.ndarray, y: np.ndarray, fill=0):
    h, w = image.shape
    inside = (x >= 0) & (x < w) & (y >= 0) & (y < h)
    return np.where(inside, image[np.clip(y, 0, h - 1), np.clip(x, 0, w - 1)], fill)


class FrameImages:
    """What judging a frame's matches reads: its depth, the farthest depth within T x T pixels
    of each pixel, and the matcher's quantized orientations and their spread (the last two
    computed on first need)."""

    def __init__(self, depth_m: np.ndarray, quantized: np.ndarray, T: int) -> None:
        self.depth_m = depth_m
        self.quantized = quantized
        self.T = T
        self._farthest: np.ndarray | None = None
        self._spread: np.ndarray | None = None

    @property
    def farthest_m(self) -> np.ndarray:
        # a feature is hidden when even the farthest depth around it is in front: the object's
        # own nearer surface beside a crease of its silhouette is a pixel or two from a farther
        # one, an occluder covers the whole window
        if self._farthest is None:
            kernel = np.ones((self.T, self.T), np.uint8)
            self._farthest = cv2.dilate(self.depth_m.astype(np.float32), kernel)
        return self._farthest

    @property
    def spread_bits(self) -> np.ndarray:
        if self._spread is None:
            self._spread = spread(self.quantized, self.T)
        return self._spread


def _row_medians(z: np.ndarray) -> np.ndarray:
    """The median of each row's finite values (NaN for a row without any): np.nanmedian's
    result, without its per-call cost on many short rows."""
    s = np.sort(z, axis=1)  # NaN last
    k = np.isfinite(z).sum(axis=1)
    lo = np.take_along_axis(s, np.maximum((k - 1) // 2, 0)[:, None], axis=1)[:, 0]
    hi = np.take_along_axis(s, np.maximum(k // 2, 0)[:, None], axis=1)[:, 0]
    return np.where(k > 0, (lo + hi) / 2.0, np.nan)


def _surface(seen: np.ndarray, rel: np.ndarray, use: np.ndarray) -> np.ndarray:
    """Per match, the median of the samples' measured depths less the median of their depths
    relative to the template's surface (a difference of medians: a template seen a few degrees
    off its view puts each pixel's relative depth off by up to a centimetre, but shifts their
    distribution little). NaN with fewer than half the samples usable."""
    surface = _row_medians(np.where(use, seen, np.nan)) - _row_medians(np.where(use, rel, np.nan))
    surface[use.sum(axis=1) < SURFACE_SAMPLES // 2] = np.nan
    return surface


@dataclass
class Judged:
    """Matches of a frame, judged (M of them)."""

    surface_m: np.ndarray  # (M,) the matched surface's median depth, NaN without enough depth
    hidden: np.ndarray  # (M, F) bool
    hidden_fraction: np.ndarray  # (M,)
    similarity: np.ndarray  # (M,) percent: occluded_similarity where some are hidden, else OpenCV's


def judge(
    tables: OcclusionTables,
    frame: FrameImages,
    t: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    raw_similarity: np.ndarray,
    max_hidden: float,
) -> Judged:
    """Templates ``t`` matched at (x, y) (arrays of M) with OpenCV's similarities: those with up
    to ``max_hidden`` of their features hidden are scored by occluded_similarity, the others
    keep OpenCV's."""
    sx = x[:, None] + tables.samples[t, :, 0]
    sy = y[:, None] + tables.samples[t, :, 1]
    seen = _at(frame.depth_m, sx, sy).astype(float)
    rel = tables.sample_depth_m[t]
    near = tables.near_m[t][:, None]
    with np.errstate(invalid="ignore"):
        surface = _surface(seen, rel, seen > 0)
        # again without the samples in front of the object's nearest point: the occluder's
        surface = _surface(seen, rel, (seen > 0) & (seen >= surface[:, None] + near - OCCLUSION_MARGIN_M))
    F = tables.features[t]
    real = F[..., 2] >= 0
    at = _at(frame.farthest_m, x[:, None] + F[..., 0], y[:, None] + F[..., 1]).astype(float)
    with np.errstate(invalid="ignore"):  # NaN surfaces hide nothing
        hidden = real & (at > 0) & (at < surface[:, None] + near - OCCLUSION_MARGIN_M)
    fraction = hidden.sum(axis=1) / np.maximum(real.sum(axis=1), 1)
    # more hidden than that: too little left to judge by, OpenCV's score of all features stands
    hidden[fraction > max_hidden] = False
    fraction[fraction > max_hidden] = 0.0
    similarity = np.asarray(raw_similarity, float).copy()
    some = fraction > 0
    if some.any():
        similarity[some] = occluded_similarity(F[some], hidden[some], x[some], y[some], frame)
    return Judged(surface, hidden, fraction, similarity)


def relocalised(
    tables: OcclusionTables, frame: FrameImages, t: int, x: int, y: int, max_hidden: float
) -> tuple[int, int, float, float, float | None]:
    """A partly hidden match moved to where it scores best (occluded_similarity), within T pixels:
    OpenCV placed it by all its features, and the hidden side pulls it toward the occluder's
    edge. (x, y, similarity, hidden fraction, surface depth or None where nothing is hidden
    there); the nearest of equal scores."""
    d = np.arange(-frame.T, frame.T + 1)
    dx, dy = (a.ravel() for a in np.meshgrid(d, d))
    n = len(dx)
    judged = judge(tables, frame, np.full(n, t), x + dx, y + dy, np.zeros(n), max_hidden)
    similarity = judged.similarity  # scored where some are hidden; OpenCV's score elsewhere:
    none = judged.hidden_fraction == 0
    F = np.repeat(tables.features[t][None], int(none.sum()), axis=0)
    similarity[none] = occluded_similarity(F, judged.hidden[none], (x + dx)[none], (y + dy)[none], frame)
    similarity = np.where(np.isfinite(judged.surface_m), similarity, -1.0)
    i = int(np.lexsort((dx, dy, dx**2 + dy**2, -similarity))[0])
    return (
        int(x + dx[i]),
        int(y + dy[i]),
        float(similarity[i]),
        float(judged.hidden_fraction[i]),
        float(judged.surface_m[i]) if judged.hidden_fraction[i] > 0 else None,
    )


def occluded_similarity(
    F: np.ndarray, hidden: np.ndarray, x: np.ndarray, y: np.ndarray, frame: FrameImages
) -> np.ndarray:
    """Percent, per match (M), of its features' score at (x, y) in the spread orientations (F:
    (M, F, 3) padded with label -1), a hidden one (hidden: (M, F)) scoring at least
    HIDDEN_SCORE: OpenCV's similarity when nothing is hidden, never below it."""
    real = F[..., 2] >= 0
    # OpenCV reads the spread image T // 2 pixels up and left of the feature (its response maps
    # are centred on the spreading window)
    off = frame.T // 2
    bits = _at(frame.spread_bits, x[:, None] + F[..., 0] - off, y[:, None] + F[..., 1] - off)
    scores = feature_scores(F[..., 2], bits).astype(float)
    scores = np.where(hidden, np.maximum(scores, HIDDEN_SCORE), scores)
    return 100.0 * np.where(real, scores, 0.0).sum(axis=1) / (4.0 * np.maximum(real.sum(axis=1), 1))


def matcher_floor(similarity_threshold: float, max_occluded_fraction: float) -> float:
    """The lowest OpenCV similarity a match can have and still reach the threshold once up to
    ``max_occluded_fraction`` of its features score HIDDEN_SCORE (of 4) where they scored 0."""
    return similarity_threshold - 100.0 * max_occluded_fraction * HIDDEN_SCORE / 4.0
