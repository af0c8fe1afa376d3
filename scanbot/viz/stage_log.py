"""What each stage logs into an open recording (scanbot.viz.rerun_log.RerunLog); stages call
these only when a recording is open."""

from __future__ import annotations

import numpy as np

from scanbot.kinematics import ur5
from scanbot.models import get_model, load_mesh
from scanbot.sim.world import TABLE_THICKNESS_M
from scanbot.viz.rerun_log import RerunLog


def log_scan_scene(rlog: RerunLog, world, scenario) -> None:
    """The robot, the camera model, the table and the objects at their true poses."""
    rlog.log_robot()
    rlog.log_camera_model(world.intrinsics, world.T_tool_cam)
    rlog.log_table(scenario.table.center_xy_m, scenario.table.size_xy_m, TABLE_THICKNESS_M)
    for obj, spec in zip(world.objects, scenario.objects, strict=True):
        rlog.log_object(obj.instance_id, obj.info.name, load_mesh(obj.info), obj.T_base_obj, spec.rgb)


def log_scan_frame(rlog: RerunLog, world, frame, T_tool_cam: np.ndarray) -> None:
    """One captured frame; the clouds go where the robot believes the camera is:
    FK(encoders) . T_tool_cam."""
    T_base_cam = ur5().fk(frame.joints_rad) @ T_tool_cam
    on_target = frame.mask == world.target.instance_id
    context = np.zeros_like(on_target)
    context[::4, ::4] = True  # the surroundings, sparsely
    rlog.log_frame(
        index=frame.index,
        time_s=frame.time_s,
        joints_rad=frame.joints_rad,
        T_base_cam_gt=frame.T_base_cam_gt,
        rgb=frame.rgb,
        depth_m=frame.depth_m,
        mask=frame.mask,
        target_points_cam=world.intrinsics.depth_to_points(frame.depth_m, on_target),
        context_points_cam=world.intrinsics.depth_to_points(frame.depth_m, context & ~on_target),
        T_base_cam=T_base_cam,
    )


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


def log_reconstruction_scene(rlog: RerunLog, scan, table_spec) -> None:
    """The table and the scan's objects at their true poses, beside the reconstruction."""
    rlog.log_table(table_spec.center_xy_m, table_spec.size_xy_m, TABLE_THICKNESS_M)
    for o in scan.meta["objects"]:
        info = get_model(o["model"])
        rlog.log_object(
            o["instance_id"], info.name, load_mesh(info), np.asarray(o["T_base_obj_gt"]), (0.8, 0.8, 0.8)
        )


def log_estimates(rlog: RerunLog, name: str, entries: dict, mesh) -> None:
    """The model at every estimate of an estimator (single, multi)."""
    for mode in ("single", "multi"):
        T = entries[mode].get("T_base_obj")
        if T is not None:
            rlog.log_estimate(name, mode, mesh, np.asarray(T))


def log_view_estimate(rlog: RerunLog, name: str, view, estimate) -> None:
    """A view's image with the 2D boxes an image estimator matched (its ``trace``)."""
    boxes = estimate.trace.get("boxes_xywh")
    if boxes is not None:
        rlog.log_view_boxes(name, view.index, view.rgb, boxes, estimate.trace.get("labels", []))
