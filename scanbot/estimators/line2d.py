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


def match_frame(
    lib: TemplateLibrary, rgb: np.ndarray, depth_m: np.ndarray, intr: Intrinsics, spec: Line2DSpec
) -> list[FrameMatch]:
    """The best matches of one frame (up to ``matches_per_frame``, distinct templates), with
    poses in the camera frame; matches without depth under their mask are dropped."""
    bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)  # the channels swapped, as rgb[..., ::-1], in 2 % of the time
    matches, _ = lib.detector.match([bgr], spec.similarity_threshold, [CLASS_ID])
    out: list[FrameMatch] = []
    K_inv = np.linalg.inv(intr.K)
    for m in matches:
        if len(out) >= spec.matches_per_frame:
            break
        t = m.template_id
        x, y = int(m.x), int(m.y)
        mask = lib.masks[t]
        h, w = mask.shape
        region = depth_m[y : y + h, x : x + w]
        sub = mask[: region.shape[0], : region.shape[1]]
        valid = region[sub & (region > 0)]
        if valid.size < 10:
            continue
        z = float(np.median(valid)) + float(lib.anchor_depth_offset_m[t])  # the centre's depth
        u, v = x + lib.anchor_px[t, 0], y + lib.anchor_px[t, 1]
        ray = K_inv @ np.array([u, v, 1.0])
        R = _ray_rotation(ray) @ lib.R_cam_obj[t]
        # the centre lies on the ray; the model origin is where the model frame puts it
        out.append(FrameMatch(t, x, y, float(m.similarity), make_T(R, ray * z - R @ lib.anchor_obj)))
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
            "labels": [f"{m.similarity:.1f} %" for m in matches],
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
