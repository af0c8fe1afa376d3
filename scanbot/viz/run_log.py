"""What a run's recording shows of the estimation, so that it answers "why is this estimate
wrong?" without results.json:

- per view, on its frame: each estimator's candidates in 3D (the best as axes, all labelled with
  their scores), its best estimate's outline over the believed camera's image, LINE-2D's matched
  boxes, the colour segmentation the point-cloud estimators consumed, the view's errors as
  scalars, and a warning with the reason when a view gives no estimate;
- per fusion strategy: RANSAC's votes per frame (inliers green, outliers red), the particle
  filter's particles per step, the HMM's chosen sector per frame;
- the final estimates: one entity per estimator and mode (single, multi, each strategy), the
  model drawn green when it succeeds and red when not, labelled with its errors; the multi-view
  estimate's and the truth's outlines over every frame;
- the results table as a markdown document, and every no-estimate reason in the log.
"""

from __future__ import annotations

import numpy as np

from scanbot.evaluation.metrics import pose_errors
from scanbot.geometry.se3 import inv_T
from scanbot.viz.framing import Framing, place_labels
from scanbot.viz.hypotheses_log import RIVAL_TEXT, hypotheses_markdown, log_rival
from scanbot.viz.outline import EdgeModel, outline_px
from scanbot.viz.rerun_log import BASE_FRAME, IMAGE, RerunLog, rr, transform

COLORS = [(255, 140, 40), (60, 140, 255), (230, 60, 200), (40, 200, 200), (200, 200, 60), (150, 100, 255)]
SUCCESS, FAILURE, TRUTH = (40, 200, 80), (230, 50, 50), (255, 255, 255)
UNJUDGED = (120, 170, 255)  # an estimate of a recording without ground truth
FAILURE_TEXT = (255, 135, 135)  # the failure's red, light enough to read on the label's dark box
TOP_CANDIDATES = 3  # labelled in 3D; the others show their score on hover
SCORES_PER_LABEL = 3
SAME_SPOT = 0.05  # candidates this close (x the diameter) share a label: a pose's symmetric forms


def estimator_color(names: list[str], name: str) -> tuple[int, int, int]:
    return COLORS[names.index(name) % len(COLORS)]


def lighter(color: tuple[int, int, int]) -> tuple[int, int, int]:
    """A label's text colour: the estimator's, halfway to white, readable on the dark label box."""
    return tuple(int(c + (255 - c) * 0.55) for c in color)


def log_estimation(
    rlog: RerunLog,
    *,
    seen: dict,
    results: dict,
    fused: dict,
    views,
    truth,
    mesh,
    estimator_views: dict[str, str],
    framing: Framing,
) -> None:
    """Everything the estimation stage found, on the frames it found it (see the module).
    ``framing``: where the 3D views look from (the labels are placed not to cover each other)."""
    edges = EdgeModel.of(mesh)
    names = list(results)
    K = truth.K
    keyframes = sorted({i for n in names if estimator_views[n] == "keyframes" for i in seen[n]})
    for i in keyframes:  # the segmentation the point-cloud estimators saw
        rlog.log_segmentation(i, views.view(i).mask)
    last = max((i for n in names for i in seen[n]), default=0)
    for name in names:
        labels = _log_final(rlog, name, results[name], mesh, framing, last)
        _log_views(rlog, name, seen[name], truth, edges, K, estimator_color(names, name), framing, labels)
        for strategy, result in fused[name]["fusion"].items():
            _log_fusion(rlog, name, strategy, result, fused[name]["views"])
        doc = estimates_markdown(name, results[name], truth.model.info.diameter_m)
        rlog.log(f"estimates/{name}", rr.TextDocument(doc, media_type="text/markdown"), static=True)
    _log_scene_labels(rlog, results, framing)
    _log_final_outlines(rlog, results, seen, truth, edges, K, names)
    rlog.log("summary", rr.TextDocument(summary_markdown(results), media_type="text/markdown"), static=True)
    rlog.rec.reset_time()


def _log_views(
    rlog: RerunLog, name: str, seen: dict, truth, edges: EdgeModel, K: np.ndarray, color, framing: Framing,
    taken: list[tuple[np.ndarray, str]],
) -> None:  # fmt: skip
    """Per view: the outline, the candidates (the top few labelled clear of ``taken``, the tab's
    static labels), the best estimate's axes and the view's errors."""
    for i, (est, _, T_base_cam) in seen.items():
        rlog.at(i)
        overlay = f"{IMAGE}/overlay/{name}"
        boxes = est.trace.get("boxes_xywh")
        if boxes is not None:
            rlog.log(
                f"{overlay}/boxes",
                rr.CoordinateFrame("camera_image"),
                rr.Boxes2D(
                    array=boxes or np.zeros((0, 4)),
                    array_format=rr.Box2DFormat.XYWH,
                    labels=est.trace.get("labels", []),
                    colors=[color] * len(boxes),
                ),  # fmt: skip
            )
        if est.best is None:
            rlog.log(f"{overlay}/view", rr.Clear(recursive=False))
            rlog.log(f"world/views/{name}", rr.Clear(recursive=True))
            rlog.text(f"{name}, frame {i}: no estimate: {est.no_estimate_reason}", level="WARN", frame=i)
            continue
        segments = outline_px(edges, inv_T(T_base_cam) @ est.best, K)
        rlog.log(
            f"{overlay}/view",
            rr.CoordinateFrame("camera_image"),
            rr.LineStrips2D(
                segments, colors=color, radii=0.8, labels=[f"{name} (this view)"], show_labels=False
            ),
        )
        origins = np.array([T[:3, 3] for T, _ in est.candidates])
        rlog.log(
            f"world/views/{name}/candidates",
            rr.CoordinateFrame(BASE_FRAME),
            rr.Points3D(
                origins, radii=0.002, colors=color, labels=[f"{name} {s:.2f}" for _, s in est.candidates],
                show_labels=False,
            ),
        )  # fmt: skip
        spots, texts = top_candidate_labels(est.candidates, truth.model.info.diameter_m)
        rlog.log(
            f"world/views/{name}/top",
            rr.CoordinateFrame(BASE_FRAME),
            rr.Points3D(place_labels(framing.object_eye, spots, texts, taken=taken), radii=0.0005,
                        colors=lighter(color), labels=texts),
        )  # fmt: skip
        R = est.best[:3, :3]
        rlog.log(
            f"world/views/{name}/best",
            rr.CoordinateFrame(BASE_FRAME),
            rr.Arrows3D(
                origins=np.repeat(est.best[None, :3, 3], 3, 0),
                vectors=R.T * 0.03,
                colors=[(230, 50, 50), (50, 200, 50), (50, 100, 230)],
            ),  # fmt: skip
        )
        rlog.log(f"metrics/{name}/score", rr.Scalars(est.candidates[0][1]))
        if "icp_fitness" in est.details:  # the point-cloud estimators' refinement
            rlog.log(f"metrics/{name}/icp_fitness", rr.Scalars(float(est.details["icp_fitness"])))
        if truth.T_base_obj is None:  # a recording without ground truth: no errors
            continue
        err = pose_errors(est.best, truth.T_base_obj, points_obj=truth.model.vertices, symmetries=truth.symmetries,
                          diameter_m=truth.model.info.diameter_m)  # fmt: skip
        rlog.log(f"metrics/{name}/rot_err_deg", rr.Scalars(err.rot_err_deg))
        rlog.log(f"metrics/{name}/trans_err_mm", rr.Scalars(err.trans_err_mm))


def _log_fusion(rlog: RerunLog, name: str, strategy: str, result, view_estimates) -> None:
    path = f"world/fusion/{name}/{strategy}"
    with_estimates = [v for v in view_estimates if v.candidates]
    if strategy == "ransac" and with_estimates:
        inliers, k = set(result.inliers), 0
        for v in with_estimates:  # the flattened candidates, in the order RANSAC saw them
            flags = [(k + j) in inliers for j in range(len(v.candidates))]
            k += len(v.candidates)
            rlog.at(v.index)
            rlog.log(f"{path}/votes", rr.CoordinateFrame(BASE_FRAME),
                     rr.Points3D([T[:3, 3] for T, _ in v.candidates], radii=0.0025,
                                 colors=[SUCCESS if f else FAILURE for f in flags]))  # fmt: skip
    for index, positions in result.trace.get("particles", []):
        rlog.at(index)
        rlog.log(
            f"{path}/particles",
            rr.CoordinateFrame(BASE_FRAME),
            rr.Points3D(positions, radii=0.0008, colors=(180, 180, 255)),
        )
        spread = float(np.sqrt(((positions - positions.mean(0)) ** 2).sum(1).mean())) * 1000
        rlog.log(f"metrics/{name}/{strategy}_spread_mm", rr.Scalars(spread))
    path_states = result.details.get("state_path")
    if path_states is not None and len(path_states) == len(with_estimates):
        for v, state in zip(with_estimates, path_states, strict=True):
            rlog.at(v.index)
            rlog.log(f"metrics/{name}/{strategy}_state", rr.Scalars(float(state)))
    last = with_estimates[-1].index if with_estimates else 0
    if result.T_base_obj is None:
        rlog.text(f"{name} + {strategy}: no estimate: {result.no_estimate_reason}", level="WARN", frame=last)
    else:
        rlog.at(last)
        rlog.log(f"metrics/{name}/{strategy}_confidence", rr.Scalars(result.confidence))


def _modes(entries: dict) -> dict:
    flat = {k: v for k, v in entries.items() if k != "fusion"}
    flat.update(entries.get("fusion", {}))
    return flat


def _log_final(rlog: RerunLog, name: str, entries: dict, mesh, framing: Framing, last_frame: int) -> list:
    """One estimator's final estimates: each model green or red, a log line each, and a label in
    its tab for each failure (at the failed pose, raised clear of the other labels; the numbers
    of all are in the tab's table) and for each ambiguous estimate's rival (amber). Returns the
    labels placed, (anchor, text)."""
    labelled = []
    for mode, e in _modes(entries).items():
        path = f"world/estimates/{name}/{mode}"
        if e["T_base_obj"] is None:
            rlog.text(
                f"{name} {mode}: no estimate: {e['no_estimate_reason']}", level="WARN", frame=last_frame
            )
            continue
        frame = f"estimate_{name}_{mode}"
        ok = bool(e["success"])
        T = np.asarray(e["T_base_obj"])
        color = SUCCESS if ok else FAILURE if e["success"] is False else UNJUDGED
        rlog.log(path, transform(T, BASE_FRAME, frame), static=True)
        rlog.log(
            f"{path}/mesh",
            rr.CoordinateFrame(frame),
            rr.Mesh3D(
                vertex_positions=mesh.vertices,
                triangle_indices=mesh.faces,
                vertex_normals=mesh.vertex_normals,
                albedo_factor=[c / 255 for c in color] + [0.45],
            ),  # fmt: skip
            static=True,
        )
        rival = log_rival(rlog, name, mode, e, mesh, last_frame)
        if rival is not None:
            text = f"{mode} rival: as good, {e['details']['rival']['rotation_to_chosen_deg']:.0f} deg away"
            labelled.append((f"{mode}_rival", text, _centre(rival, mesh), RIVAL_TEXT))
        if e["success"] is None:
            rlog.text(f"{name} {mode}: an estimate (no ground truth to judge it)", frame=last_frame)
            continue
        label = (
            f"{name} {mode}: {e['rot_err_deg']:.2f} deg, {e['trans_err_mm']:.2f} mm {'ok' if ok else 'FAIL'}"
        )
        rlog.text(f"{label} (ADD-S {e['add_s_mm']:.2f} mm, MSSD {e['mssd_mm']:.2f} mm)",
                  level="INFO" if ok else "WARN", frame=last_frame)  # fmt: skip
        if not ok:
            text = f"{mode} FAIL {e['rot_err_deg']:.1f} deg {e['trans_err_mm']:.1f} mm"
            labelled.append((mode, text, _centre(T, mesh), FAILURE_TEXT))
    texts = [t for _, t, _, _ in labelled]
    spots = place_labels(framing.object_eye, [c for _, _, c, _ in labelled], texts)
    for (mode, text, _, text_color), spot in zip(labelled, spots, strict=True):
        rlog.log(f"world/labels/{name}/{mode}", rr.CoordinateFrame(BASE_FRAME),
                 rr.Points3D([spot], labels=[text], colors=[text_color], radii=0.001), static=True)  # fmt: skip
    return list(zip(spots, texts, strict=True))


def _log_scene_labels(rlog: RerunLog, results: dict, framing: Framing) -> None:
    """In the scene view, a label for each failed multi-view estimate."""
    failed = [(n, e["multi"]) for n, e in results.items()
              if e["multi"]["T_base_obj"] is not None and e["multi"]["success"] is False]  # fmt: skip
    texts = [f"{n} multi FAIL {e['rot_err_deg']:.1f} deg" for n, e in failed]
    spots = place_labels(framing.scene_eye, [np.asarray(e["T_base_obj"])[:3, 3] for _, e in failed], texts)
    for (n, _), text, spot in zip(failed, texts, spots, strict=True):
        rlog.log(f"world/labels/scene/{n}", rr.CoordinateFrame(BASE_FRAME),
                 rr.Points3D([spot], labels=[text], colors=[FAILURE_TEXT], radii=0.002), static=True)  # fmt: skip


def _centre(T_base_obj: np.ndarray, mesh) -> np.ndarray:
    lo, hi = mesh.vertices.min(0), mesh.vertices.max(0)
    return T_base_obj[:3, :3] @ ((lo + hi) / 2) + T_base_obj[:3, 3]


def top_candidate_labels(candidates: list, diameter_m: float) -> tuple[list[np.ndarray], list[str]]:
    """The labels of a view's best few candidate positions (candidates within SAME_SPOT of the
    diameter, such as a pose's symmetric forms, share one: "0.99 / 1.00")."""
    groups: list[tuple[np.ndarray, list[float]]] = []
    for T, score in candidates:
        for origin, scores in groups:
            if np.linalg.norm(origin - T[:3, 3]) < SAME_SPOT * diameter_m:
                scores.append(score)
                break
        else:
            if len(groups) == TOP_CANDIDATES:
                continue
            groups.append((np.asarray(T[:3, 3], float), [score]))

    def text(scores: list[float]) -> str:
        more = len(scores) - SCORES_PER_LABEL
        return " / ".join(f"{s:.2f}" for s in scores[:SCORES_PER_LABEL]) + (f" (+{more})" if more > 0 else "")

    return [o for o, _ in groups], [text(scores) for _, scores in groups]


def _log_final_outlines(rlog: RerunLog, results: dict, seen: dict, truth, edges, K, names: list[str]) -> None:
    """The truth's and each multi-view estimate's outline over every frame's image."""
    cameras = {}
    for name in names:
        for i, (_, _, T_base_cam) in seen[name].items():
            cameras.setdefault(i, T_base_cam)
    for i, T_base_cam in sorted(cameras.items()):
        rlog.at(i)
        T_cam_base = inv_T(T_base_cam)
        if truth.T_base_obj is not None:
            truth_px = outline_px(edges, T_cam_base @ truth.T_base_obj, K)
            rlog.log(f"{IMAGE}/overlay/truth", rr.CoordinateFrame("camera_image"),
                     rr.LineStrips2D(truth_px, colors=TRUTH, radii=0.5, labels=["truth"], show_labels=False))  # fmt: skip
        for name in names:
            multi = results[name]["multi"]
            if multi["T_base_obj"] is None:
                continue
            px = outline_px(edges, T_cam_base @ np.asarray(multi["T_base_obj"]), K)
            color = SUCCESS if multi["success"] else FAILURE if multi["success"] is False else UNJUDGED
            rlog.log(f"{IMAGE}/overlay/{name}/multi", rr.CoordinateFrame("camera_image"),
                     rr.LineStrips2D(px, colors=color, radii=0.6, labels=[f"{name} multi"], show_labels=False))  # fmt: skip


def estimates_markdown(name: str, entries: dict, diameter_m: float) -> str:
    """An estimator's tab beside its 3D view: each estimate's errors, and what the 3D view draws."""
    rows = ["| mode | rot (deg) | trans (mm) | MSSD (mm) | |", "|---|---|---|---|---|"]
    modes = _modes(entries)
    for mode, e in modes.items():
        if e["T_base_obj"] is None:
            rows.append(f"| {mode} | no estimate | | | **no** |")
        elif e["success"] is None:
            rows.append(f"| {mode} | - | - | - | no truth |")
        else:
            ok = "ok" if e["success"] else "**FAIL**"
            rows.append(
                f"| {mode} | {e['rot_err_deg']:.2f} | {e['trans_err_mm']:.2f} | {e['mssd_mm']:.2f} | {ok} |"
            )
    good = sum(bool(e["T_base_obj"] is not None and e["success"]) for e in modes.values())
    judged = any(e["success"] is not None for e in modes.values())
    verdict = (
        f"{good} of {len(modes)} estimates succeed" if judged else f"{len(modes)} estimates, no ground truth"
    )
    return (
        f"### {name}: {verdict}\n\n"
        + "\n".join(rows)
        + "\n\n"
        + hypotheses_markdown(entries.get("multi") or {})
        + f"Success: MSSD < {100 * diameter_m:.1f} mm (0.1 x the diameter). In 3D: each estimate's "
        "model, green when it succeeds, red (and labelled) when not, over the truth; this frame's "
        f"candidates as points (the best {TOP_CANDIDATES} labelled with their scores) and its best "
        "estimate as axes; RANSAC's votes (green inliers, red outliers) and the particles.\n"
    )


def summary_markdown(results: dict) -> str:
    """The run's results table in markdown (the TextDocument of the recording)."""
    lines = [
        "| estimator | mode | rot err (deg) | trans err (mm) | ADD-S (mm) | MSSD (mm) | success |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, entries in results.items():
        for mode, e in _modes(entries).items():
            if e["T_base_obj"] is None:
                lines.append(f"| {name} | {mode} | no estimate: {e['no_estimate_reason']} | | | | no |")
                continue
            if e["success"] is None:
                lines.append(f"| {name} | {mode} | - | - | - | - | no ground truth |")
                continue
            lines.append(
                f"| {name} | {mode} | {e['rot_err_deg']:.3f} | {e['trans_err_mm']:.3f} | {e['add_s_mm']:.3f} | "
                f"{e['mssd_mm']:.3f} | {'yes' if e['success'] else '**no**'} |"
            )
    return "# Results of this run\n\n" + "\n".join(lines) + "\n"
