"""LINE-2D pose estimation per frame (Hinterstoisser et al., PAMI 2012), with 6-DoF pose recovery
from the matched template (line2d_library.py) and the frame's depth.

Per frame: match, then for the best matches: rotation from the template (corrected for the
object's position off the optical axis), the bounding-box centre from the match's 2D position and
the frame's depth under the template mask, and the model origin from the centre (any origin
works); optionally ICP on the frame's segmented cloud. Scores are
the similarities / 100. The multi-view estimate is the RANSAC fusion of every frame's estimates
(the paper's §2.2): ``multi_view = "ransac"``.
Parameters: the scenario's ``estimators.line2d`` (scanbot.config.Line2DSpec).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import cv2
import numpy as np

from scanbot.config import Line2DSpec
from scanbot.estimators.base import Estimate, Estimator, register
from scanbot.estimators.line2d_library import CLASS_ID, TemplateLibrary, load_or_build_library
from scanbot.estimators.line2d_occlusion import FrameImages, judge, matcher_floor, relocalised
from scanbot.estimators.refine import select_on_cloud
from scanbot.geometry.camera import Intrinsics
from scanbot.geometry.se3 import make_T
from scanbot.perception.views import View


def _ray_rotation(ray: np.ndarray) -> np.ndarray:
    """Smallest rotation taking the optical axis onto ``ray`` (the object seen off-axis is seen
    from a direction turned by it)."""
    z = np.array([0.0, 0.0, 1.0])
    r = ray / np.linalg.norm(ray)
    axis = np.cross(z, r)
    s, c = np.linalg.norm(axis), float(z @ r)
    if s < 1e-12:
        return np.eye(3)
    k = axis / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * K + (1 - c) * K @ K


@dataclass
class FrameMatch:
    template: int
    x: int
    y: int
    similarity: float
    T_cam_obj: np.ndarray
    hidden_fraction: float = 0.0  # of the template's features, hidden by something in front and scored so


def _surface_depth(lib: TemplateLibrary, t: int, x: int, y: int, depth_m: np.ndarray) -> float | None:
    """The median depth under template ``t``'s mask at (x, y), or None where fewer than 10 of
    its pixels have depth."""
    mask = lib.masks[t]
    h, w = mask.shape
    region = depth_m[y : y + h, x : x + w]
    sub = mask[: region.shape[0], : region.shape[1]]
    valid = region[sub & (region > 0)]
    return float(np.median(valid)) if valid.size >= 10 else None


def _ranked(lib: TemplateLibrary, matches, quantized, depth_m, spec: Line2DSpec) -> list[tuple]:
    """(similarity, template, x, y, surface depth or None, hidden fraction) of every match that
    passes the threshold, its hidden features scored as line2d_occlusion.py says, best first;
    ties in template, row, column order (OpenCV leaves their order undefined)."""
    if not matches:
        return []
    t = np.array([m.template_id for m in matches])
    x = np.array([m.x for m in matches])
    y = np.array([m.y for m in matches])
    raw = np.array([m.similarity for m in matches], float)
    similarity, hidden = raw, np.zeros(len(t))
    if spec.max_occluded_fraction > 0:
        frame = FrameImages(depth_m, quantized, lib.detector.getT(0))
        judged = judge(lib.occlusion, frame, t, x, y, raw, spec.max_occluded_fraction)
        similarity, hidden = judged.similarity, judged.hidden_fraction
    keep = similarity >= spec.similarity_threshold
    out = []
    for i in np.flatnonzero(keep):
        ti, xi, yi = int(t[i]), int(x[i]), int(y[i])
        if hidden[i] > 0:  # placed where its features fit best, on the surface the visible ones see
            xi, yi, s, h, surface = relocalised(lib.occlusion, frame, ti, xi, yi, spec.max_occluded_fraction)
            out.append((s, ti, xi, yi, surface, h))
        else:
            out.append((float(similarity[i]), ti, xi, yi, None, 0.0))
    out.sort(key=lambda s: (-s[0], s[1], s[3], s[2]))
    return out


def match_frame(
    lib: TemplateLibrary, rgb: np.ndarray, depth_m: np.ndarray, intr: Intrinsics, spec: Line2DSpec
) -> list[FrameMatch]:
    """The best matches of one frame (up to ``matches_per_frame``), features that something in
    front hides scored as line2d_occlusion.py says, with poses in the camera frame; matches
    without depth under their mask are dropped."""
    bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)  # the channels swapped, as rgb[..., ::-1], in 2 % of the time
    floor = matcher_floor(spec.similarity_threshold, spec.max_occluded_fraction)
    matches, quantized = lib.detector.match([bgr], floor, [CLASS_ID])
    out: list[FrameMatch] = []
    K_inv = np.linalg.inv(intr.K)
    for similarity, t, x, y, seen_surface, hidden in _ranked(lib, matches, quantized[0], depth_m, spec):
        if len(out) >= spec.matches_per_frame:
            break
        # partly hidden: the median of what stays visible is not the whole surface's, the
        # surface samples place it (line2d_occlusion.py)
        surface = _surface_depth(lib, t, x, y, depth_m) if seen_surface is None else seen_surface
        if surface is None:
            continue
        z = surface + float(lib.anchor_depth_offset_m[t])  # the centre's depth
        u, v = x + lib.anchor_px[t, 0], y + lib.anchor_px[t, 1]
        ray = K_inv @ np.array([u, v, 1.0])
        R = _ray_rotation(ray) @ lib.R_cam_obj[t]
        # the centre lies on the ray; the model origin is where the model frame puts it
        T_cam_obj = make_T(R, ray * z - R @ lib.anchor_obj)
        out.append(FrameMatch(t, x, y, similarity, T_cam_obj, hidden))
    return out


@register
class Line2DEstimator(Estimator):
    name = "line2d"
    spec_class = Line2DSpec
    views = "frames"
    multi_view = "ransac"
    gil_bound = False  # OpenCV's matcher, which releases the GIL, is nearly all of its time

    def __init__(self, spec: Line2DSpec, *, model, context) -> None:
        super().__init__(spec, model=model, context=context)
        distances = tuple(spec.distances_m or (context.standoff_m,))
        self.library = load_or_build_library(
            model.info, context.intrinsics, spec, distances, progress=context.progress
        )

    def estimate_view(self, view: View) -> Estimate:
        t0 = time.perf_counter()
        spec = self.spec
        matches = match_frame(self.library, view.rgb, view.depth_m, view.intrinsics, spec)
        trace = {
            "boxes_xywh": [
                [m.x, m.y, *(int(v) for v in self.library.boxes[m.template][2:])] for m in matches
            ],
            "labels": [
                f"{m.similarity:.1f} %" + (f" ({m.hidden_fraction:.0%} hidden)" if m.hidden_fraction else "")
                for m in matches
            ],
        }
        candidates = [(view.T_base_cam @ m.T_cam_obj, m.similarity / 100.0) for m in matches]
        if not candidates:
            reason = f"no template matched above {spec.similarity_threshold:.0f} % similarity"
            return Estimate([], time.perf_counter() - t0, reason, trace=trace)
        if spec.icp.enabled and view.cloud is not None:
            cloud = view.cloud
            refined, evidence = select_on_cloud([T for T, _ in candidates], cloud, self.model, spec.icp)
            # the similarities stay in rank order: the best fit after ICP gets the top one
            candidates = [(r.T_base_obj, s) for r, (_, s) in zip(refined, candidates, strict=False)]
            coarse = [r.T_base_obj_coarse for r in refined]
            return Estimate(
                candidates, time.perf_counter() - t0, trace=trace, coarse=coarse, details=evidence
            )
        return Estimate(candidates, time.perf_counter() - t0, trace=trace)

    def entry_extras(self) -> dict:
        return {"templates": len(self.library), "template_build_s": self.library.build_s}
