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
from scanbot.viz.outline import EdgeModel, outline_px
from scanbot.viz.rerun_log import BASE_FRAME, IMAGE, RerunLog, rr, transform

COLORS = [(255, 140, 40), (60, 140, 255), (230, 60, 200), (40, 200, 200), (200, 200, 60), (150, 100, 255)]
SUCCESS, FAILURE, TRUTH = (40, 200, 80), (230, 50, 50), (255, 255, 255)


def estimator_color(names: list[str], name: str) -> tuple[int, int, int]:
    return COLORS[names.index(name) % len(COLORS)]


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
) -> None:
    """Everything the estimation stage found, on the frames it found it (see the module)."""
    edges = EdgeModel.of(mesh)
    names = list(results)
    K = truth.K
    keyframes = sorted({i for n in names if estimator_views[n] == "keyframes" for i in seen[n]})
    for i in keyframes:  # the segmentation the point-cloud estimators saw
        rlog.log_segmentation(i, views.view(i).mask)
    for name in names:
        _log_views(rlog, name, seen[name], truth, edges, K, estimator_color(names, name))
        for strategy, result in fused[name]["fusion"].items():
            _log_fusion(rlog, name, strategy, result, fused[name]["views"])
    last = max((i for n in names for i in seen[n]), default=0)
    _log_final(rlog, results, mesh, names, truth, last)
    _log_final_outlines(rlog, results, seen, truth, edges, K, names)
    rlog.log("summary", rr.TextDocument(summary_markdown(results), media_type="text/markdown"), static=True)
    rlog.rec.reset_time()


def _log_views(rlog: RerunLog, name: str, seen: dict, truth, edges: EdgeModel, K: np.ndarray, color) -> None:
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
                origins, radii=0.002, colors=color, labels=[f"{name} {s:.2f}" for _, s in est.candidates]
            ),
        )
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
        err = pose_errors(est.best, truth.T_base_obj, points_obj=truth.model.vertices, symmetries=truth.symmetries,
                          diameter_m=truth.model.info.diameter_m)  # fmt: skip
        rlog.log(f"metrics/{name}/rot_err_deg", rr.Scalars(err.rot_err_deg))
        rlog.log(f"metrics/{name}/trans_err_mm", rr.Scalars(err.trans_err_mm))
        rlog.log(f"metrics/{name}/score", rr.Scalars(est.candidates[0][1]))
        if "icp_fitness" in est.details:  # the point-cloud estimators' refinement
            rlog.log(f"metrics/{name}/icp_fitness", rr.Scalars(float(est.details["icp_fitness"])))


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


def _log_final(rlog: RerunLog, results: dict, mesh, names: list[str], truth, last_frame: int) -> None:
    """Each final estimate's model, green or red, its label in a column above the object (so that
    labels of estimates in the same place do not cover each other), and a log line."""
    centre = truth.T_base_obj[:3, :3] @ truth.model.info.centre_m + truth.T_base_obj[:3, 3]
    top = centre + np.array([0.0, 0.0, 0.6 * truth.model.info.diameter_m])
    for column, name in enumerate(names):  # one column of labels per estimator, a row per mode
        for row, (mode, e) in enumerate(_modes(results[name]).items()):
            path = f"world/estimates/{name}/{mode}"
            if e["T_base_obj"] is None:
                rlog.text(
                    f"{name} {mode}: no estimate: {e['no_estimate_reason']}", level="WARN", frame=last_frame
                )
                continue
            frame = f"estimate_{name}_{mode}"
            ok = bool(e["success"])
            color = SUCCESS if ok else FAILURE
            rlog.log(path, transform(np.asarray(e["T_base_obj"]), BASE_FRAME, frame), static=True)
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
            label = f"{name} {mode}: {e['rot_err_deg']:.2f} deg, {e['trans_err_mm']:.2f} mm {'ok' if ok else 'FAIL'}"
            spot = top + np.array([0.0, 0.09 * (column - (len(names) - 1) / 2), 0.02 * row])
            rlog.log(f"{path}/label", rr.CoordinateFrame(BASE_FRAME), rr.Points3D([spot], labels=[label], colors=[color], radii=0.0015), static=True)  # fmt: skip
            level = "INFO" if ok else "WARN"
            rlog.text(
                f"{label} (ADD-S {e['add_s_mm']:.2f} mm, MSSD {e['mssd_mm']:.2f} mm)",
                level=level,
                frame=last_frame,
            )


def _log_final_outlines(rlog: RerunLog, results: dict, seen: dict, truth, edges, K, names: list[str]) -> None:
    """The truth's and each multi-view estimate's outline over every frame's image."""
    cameras = {}
    for name in names:
        for i, (_, _, T_base_cam) in seen[name].items():
            cameras.setdefault(i, T_base_cam)
    for i, T_base_cam in sorted(cameras.items()):
        rlog.at(i)
        T_cam_base = inv_T(T_base_cam)
        truth_px = outline_px(edges, T_cam_base @ truth.T_base_obj, K)
        rlog.log(f"{IMAGE}/overlay/truth", rr.CoordinateFrame("camera_image"),
                 rr.LineStrips2D(truth_px, colors=TRUTH, radii=0.5, labels=["truth"], show_labels=False))  # fmt: skip
        for name in names:
            multi = results[name]["multi"]
            if multi["T_base_obj"] is None:
                continue
            px = outline_px(edges, T_cam_base @ np.asarray(multi["T_base_obj"]), K)
            color = SUCCESS if multi["success"] else FAILURE
            rlog.log(f"{IMAGE}/overlay/{name}/multi", rr.CoordinateFrame("camera_image"),
                     rr.LineStrips2D(px, colors=color, radii=0.6, labels=[f"{name} multi"], show_labels=False))  # fmt: skip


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
            lines.append(
                f"| {name} | {mode} | {e['rot_err_deg']:.3f} | {e['trans_err_mm']:.3f} | {e['add_s_mm']:.3f} | "
                f"{e['mssd_mm']:.3f} | {'yes' if e['success'] else '**no**'} |"
            )
    return "# Results of this run\n\n" + "\n".join(lines) + "\n"
