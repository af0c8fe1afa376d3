"""What each stage logs into an open recording (scanbot.viz.rerun_log.RerunLog); stages call
these only when a recording is open."""

from __future__ import annotations

import numpy as np

from scanbot.geometry.se3 import transform_points
from scanbot.models import get_model, load_mesh
from scanbot.sim.clutter import bin_walls, footprint_centre_xy
from scanbot.sim.world import TABLE_THICKNESS_M
from scanbot.viz.rerun_log import RerunLog


def log_scene(
    rlog: RerunLog,
    *,
    intrinsics,
    T_tool_cam: np.ndarray | None,
    objects: list[dict],
    table_spec,
    colors,
    models_dir=None,
    target_id: int = 1,
    clutter=None,
) -> None:
    """The robot, the camera model (hung at the hand-eye transform ``T_tool_cam`` the recording
    shows as believed), the table and the objects at their true poses. ``objects``: scan.json's
    entries (model, instance_id, T_base_obj_gt); ``colors``: an RGB per object; ``target_id``: the
    target's instance id (blue in the masks, the other objects grey); ``clutter``: the
    scenario's clutter section, whose bin is drawn around the target. Without
    ``T_tool_cam`` (a BOP scene: no robot, no table) the camera is placed per frame at the pose
    the scene states."""
    if T_tool_cam is not None:
        rlog.log_robot()
        rlog.log_table(table_spec.center_xy_m, table_spec.size_xy_m, TABLE_THICKNESS_M)
    rlog.log_camera_model(intrinsics, T_tool_cam, {o["instance_id"]: o["model"] for o in objects}, target_id)
    for o, rgb in zip(objects, colors, strict=True):
        if o["T_base_obj_gt"] is None:  # a recording without ground truth: where it is is the question
            continue
        info = get_model(o["model"], models_dir)
        rlog.log_object(o["instance_id"], info.name, load_mesh(info), np.asarray(o["T_base_obj_gt"]), rgb)
    target = next((o for o in objects if o["instance_id"] == target_id), None)
    if clutter is not None and clutter.bin_size_xy_m is not None and target and target["T_base_obj_gt"]:
        vertices = transform_points(
            np.asarray(target["T_base_obj_gt"]), load_mesh(get_model(target["model"], models_dir)).vertices
        )
        rlog.log_bin(bin_walls(clutter, footprint_centre_xy(vertices)), clutter.bin_rgb)


def scene_colours(scenario, count: int) -> list[tuple[float, float, float]]:
    """The colour of each of a scan's ``count`` objects: the scenario's objects', then the
    clutter's for its distractors."""
    own = [o.rgb for o in scenario.objects]
    return [own[k] if k < len(own) else scenario.clutter.rgb for k in range(count)]


def log_recorded_scan(rlog: RerunLog, scan, scenario, T_tool_cam: np.ndarray) -> None:
    """A scan made earlier (on disk: scanbot's or a BOP scene): its scene and every frame, as if
    it were captured now."""
    objects = scan.meta["objects"]
    own = scan.has_robot  # a BOP scene's objects are not the scenario's
    log_scene(
        rlog,
        intrinsics=scan.intrinsics,
        T_tool_cam=T_tool_cam if own else None,
        objects=objects,
        table_spec=scenario.table,
        colors=scene_colours(scenario, len(objects)) if own else [(0.88, 0.88, 0.85)] * len(objects),
        models_dir=scan.models_dir,
        target_id=scan.meta["target_instance_id"],
        clutter=scenario.clutter if own else None,
    )
    for i in range(len(scan.frames)):
        frame = scan.load_frame(i)
        rlog.log_scan_frame(frame, keyframe=frame.is_keyframe)


def log_calibration(rlog: RerunLog, board_spec, camera_spec, result) -> None:
    """The board (at its true pose) and every calibration view."""
    world_T_board = None
    for v in result.views:
        if v.skipped is None:
            world_T_board = v.T_base_tool @ result.T_tool_cam_true @ v.T_cam_board
            break
    rlog.log_board(board_spec, world_T_board)
    for v in result.views:
        rlog.log_calibration_view(v, camera_spec, result.T_tool_cam)
