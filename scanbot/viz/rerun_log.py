"""Rerun recording of a scan, in named transform frames.

The robot comes from Rerun's URDF loader (meshes resolved through AMENT_PREFIX_PATH) and is
animated by the encoder readings, so ``tool0`` is where the robot *believes* the flange is; the
camera hangs off it at the hand-eye transform the pipeline uses. The simulator's ground-truth
camera is drawn beside it. Frames used: ``base_link`` (= scanbot's base), the URDF links,
``camera`` / ``camera_image`` (believed), ``camera_gt`` / ``camera_gt_image``, ``object_<i>``.

The recording is written to a temporary name and renamed when closed.
"""

from __future__ import annotations

import os
import tempfile
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from scanbot.geometry.camera import Intrinsics
from scanbot.geometry.se3 import transform_points
from scanbot.io import replace_path, temporary_path
from scanbot.lazy import lazy_module
from scanbot.robot_description import JOINT_NAMES, cmeel_prefix, urdf_text_for_rerun

rr = lazy_module("rerun")  # imported when a recording is opened

BASE_FRAME = "base_link"
DEPTH_UNITS_PER_M = 10000.0


def _transform(T_parent_child: np.ndarray, parent: str, child: str):
    return rr.Transform3D(
        translation=T_parent_child[:3, 3],
        mat3x3=T_parent_child[:3, :3],
        parent_frame=parent,
        child_frame=child,
    )


class RerunLog:
    """Writes one .rrd file; open it with ``optional_recording`` so that an exception leaves no
    file behind."""

    def __init__(self, path: Path, *, recording_name: str = "scanbot") -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = temporary_path(self.path)
        # a fresh id per recording: two runs of one scenario open side by side, not merged
        self.rec = rr.RecordingStream("scanbot", recording_id=str(uuid.uuid4()))
        self.rec.send_recording_name(recording_name)
        self.rec.save(str(self._tmp))
        self._revolute = []

    def close(self, *, keep: bool = True) -> None:
        self.rec.flush()
        self.rec.disconnect()
        if keep:
            replace_path(self._tmp, self.path)
        else:
            self._tmp.unlink(missing_ok=True)

    # -- static scene -------------------------------------------------------------------------

    def log_robot(self) -> None:
        """Load the UR5 with Rerun's URDF loader (collision STLs as visuals)."""
        prefix = str(cmeel_prefix())
        paths = os.environ.get("AMENT_PREFIX_PATH", "")
        if prefix not in paths.split(os.pathsep):
            os.environ["AMENT_PREFIX_PATH"] = os.pathsep.join(p for p in (prefix, paths) if p)
        with tempfile.TemporaryDirectory() as tmp:
            urdf = Path(tmp) / "ur5.urdf"
            urdf.write_text(urdf_text_for_rerun())
            self.rec.log_file_from_path(urdf, entity_path_prefix="world/robot", static=True)
            from rerun.urdf import UrdfTree

            tree = UrdfTree.from_file_path(urdf)
        joints = {j.name: j for j in tree.joints()}
        self._revolute = [joints[name] for name in JOINT_NAMES]

    def log_camera_model(self, intr: Intrinsics, T_tool_cam: np.ndarray) -> None:
        """The believed camera (on tool0 at T_tool_cam) and the GT camera, as pinhole frustums."""
        self.rec.log("world/camera", _transform(T_tool_cam, "tool0", "camera"), static=True)
        for name, parent, color in (
            ("camera", "camera", (255, 170, 0)),
            ("camera_gt", "camera_gt", (0, 200, 90)),
        ):
            self.rec.log(
                f"world/{name}/image",
                rr.Pinhole(
                    image_from_camera=intr.K,
                    resolution=[intr.width, intr.height],
                    camera_xyz=rr.ViewCoordinates.RDF,
                    parent_frame=parent,
                    child_frame=f"{parent}_image",
                    image_plane_distance=0.08,
                    color=color,
                ),
                static=True,
            )
        for sub in ("rgb", "depth", "mask"):
            self.rec.log(f"world/camera/image/{sub}", rr.CoordinateFrame("camera_image"), static=True)
        for sub in ("target", "context"):
            self.rec.log(f"world/cloud/{sub}", rr.CoordinateFrame(BASE_FRAME), static=True)

    def log_object(self, index: int, name: str, mesh, T_base_obj: np.ndarray, rgb: tuple) -> None:
        """Ground-truth object mesh (vertices in metres, model frame) at T_base_obj."""
        path = f"world/objects/{index}_{name}"
        self.rec.log(path, _transform(T_base_obj, BASE_FRAME, f"object_{index}"), static=True)
        self.rec.log(
            f"{path}/mesh",
            rr.CoordinateFrame(f"object_{index}"),
            rr.Mesh3D(
                vertex_positions=mesh.vertices,
                triangle_indices=mesh.faces,
                vertex_normals=mesh.vertex_normals,
                albedo_factor=[*rgb, 1.0],
            ),
            static=True,
        )

    def log_table(self, center_xy_m, size_xy_m, thickness_m: float) -> None:
        self.rec.log(
            "world/table",
            rr.CoordinateFrame(BASE_FRAME),
            rr.Boxes3D(
                centers=[[center_xy_m[0], center_xy_m[1], -thickness_m / 2]],
                half_sizes=[[size_xy_m[0] / 2, size_xy_m[1] / 2, thickness_m / 2]],
                colors=[(60, 64, 70)],
                fill_mode="solid",
            ),
            static=True,
        )

    # -- per frame ----------------------------------------------------------------------------

    def log_frame(
        self,
        *,
        index: int,
        time_s: float,
        joints_rad: np.ndarray,
        T_base_cam_gt: np.ndarray,
        rgb: np.ndarray,
        depth_m: np.ndarray,
        mask: np.ndarray,
        target_points_cam: np.ndarray,
        context_points_cam: np.ndarray,
        T_base_cam: np.ndarray,
    ) -> None:
        """One frame on the ``frame`` and ``scan_time`` timelines. The point clouds, shape (N, 3)
        in the camera frame, are drawn in the base frame through the believed pose T_base_cam."""
        self.rec.set_time("frame", sequence=index)
        self.rec.set_time("scan_time", duration=time_s)
        for joint, q in zip(self._revolute, joints_rad, strict=True):
            self.rec.log("world/robot/joint_transforms", joint.compute_transform(float(q), clamp=False))
        self.rec.log("world/camera_gt", _transform(T_base_cam_gt, BASE_FRAME, "camera_gt"))
        # JPEG colour and 0.1 mm integer depth keep a 140-frame recording around 100 MB
        self.rec.log("world/camera/image/rgb", rr.Image(rgb).compress(jpeg_quality=90))
        depth_units = np.rint(depth_m * DEPTH_UNITS_PER_M).clip(0, 65535).astype(np.uint16)
        self.rec.log("world/camera/image/depth", rr.DepthImage(depth_units, meter=DEPTH_UNITS_PER_M))
        ids = mask.astype(np.uint8) if mask.max(initial=0) < 256 else mask
        self.rec.log("world/camera/image/mask", rr.SegmentationImage(ids))
        self.rec.log(
            "world/cloud/target",
            rr.Points3D(transform_points(T_base_cam, target_points_cam), radii=0.001, colors=(230, 120, 40)),
        )
        self.rec.log(
            "world/cloud/context",
            rr.Points3D(
                transform_points(T_base_cam, context_points_cam), radii=0.002, colors=(150, 150, 160)
            ),
        )

    # -- calibration --------------------------------------------------------------------------

    def log_board(self, board_spec, T_base_board: np.ndarray | None) -> None:
        """The ChArUco board as a textured quad at its pose (the true one when known)."""
        from scanbot.sim.world import BOARD_MARGIN_M, board_texture

        if T_base_board is None:
            return
        image = board_texture(board_spec)
        w = board_spec.squares_xy[0] * board_spec.square_m
        h = board_spec.squares_xy[1] * board_spec.square_m
        m = BOARD_MARGIN_M
        corners = np.array([[-m, -m, 0], [w + m, -m, 0], [w + m, h + m, 0], [-m, h + m, 0]], dtype=float)
        self.rec.log("world/board", _transform(T_base_board, BASE_FRAME, "board"), static=True)
        self.rec.log(
            "world/board/plate",
            rr.CoordinateFrame("board"),
            rr.Mesh3D(
                vertex_positions=corners,
                triangle_indices=[[0, 1, 2], [0, 2, 3]],
                vertex_texcoords=[[0, 0], [1, 0], [1, 1], [0, 1]],
                albedo_texture=np.repeat(image[..., None], 3, axis=2),
            ),
            static=True,
        )

    def log_calibration_view(self, view, camera_spec, T_tool_cam_est: np.ndarray) -> None:
        """One board view: the image with its detected corners, and the camera where the
        estimated hand-eye transform puts it (frustum) beside the true one."""
        self.rec.set_time("calibration_view", sequence=view.index)
        self.rec.log(
            "world/calibration/camera", _transform(view.T_base_tool @ T_tool_cam_est, BASE_FRAME, "calib_cam")
        )
        self.rec.log(
            "world/calibration/camera/image",
            rr.Pinhole(
                focal_length=camera_spec.fx,
                width=camera_spec.width,
                height=camera_spec.height,
                camera_xyz=rr.ViewCoordinates.RDF,
                parent_frame="calib_cam",
                child_frame="calib_cam_image",
                image_plane_distance=0.08,
            ),
        )
        self.rec.log(
            "world/calibration/camera/image/rgb",
            rr.CoordinateFrame("calib_cam_image"),
            rr.Image(view.rgb).compress(jpeg_quality=90),
        )
        if view.corners_px is not None:
            self.rec.log(
                "world/calibration/camera/image/corners",
                rr.CoordinateFrame("calib_cam_image"),
                rr.Points2D(
                    view.corners_px, radii=3.0, colors=(0, 220, 80), labels=[str(i) for i in view.corner_ids]
                ),
            )
        else:
            self.rec.log("world/calibration/camera/image/corners", rr.Clear(recursive=False))
        self.rec.log(
            "world/calibration/status",
            rr.TextLog(
                view.skipped or f"{len(view.corner_ids)} corners, rms {view.reprojection_rms_px:.3f} px"
            ),
        )

    # -- reconstruction -----------------------------------------------------------------------

    def log_reconstruction_step(self, step, model_points_base: np.ndarray) -> None:
        """Raw (FK only) and ICP-refined clouds of one keyframe, and the reconstruction so far."""
        self.rec.set_time("keyframe", sequence=step.index)
        for name, pts, color in (
            ("raw_fk", step.raw_points_base, (230, 60, 60)),
            ("refined", step.refined_points_base, (60, 200, 90)),
            ("model", model_points_base, (200, 200, 210)),
        ):
            self.rec.log(
                f"world/reconstruction/{name}",
                rr.CoordinateFrame(BASE_FRAME),
                rr.Points3D(pts, radii=0.0008, colors=color),
            )

    # -- estimates ----------------------------------------------------------------------------

    ESTIMATE_COLORS = {
        ("pca", "single"): (255, 150, 150),
        ("pca", "multi"): (220, 40, 40),
        ("ppf", "single"): (150, 180, 255),
        ("ppf", "multi"): (40, 90, 230),
        ("line2d", "single"): (255, 220, 120),
        ("line2d", "multi"): (230, 170, 0),
    }

    def log_estimate(self, name: str, mode: str, mesh, T_base_obj: np.ndarray) -> None:
        """The model drawn at an estimate, coloured by estimator and mode, labelled name/mode."""
        frame = f"estimate_{name}_{mode}"
        path = f"world/estimates/{name}/{mode}"
        color = self.ESTIMATE_COLORS.get((name, mode), (200, 120, 255))
        self.rec.log(path, _transform(T_base_obj, BASE_FRAME, frame), static=True)
        self.rec.log(
            f"{path}/mesh",
            rr.CoordinateFrame(frame),
            rr.Mesh3D(
                vertex_positions=mesh.vertices,
                triangle_indices=mesh.faces,
                vertex_normals=mesh.vertex_normals,
                albedo_factor=[c / 255 for c in color] + [0.6],
            ),
            static=True,
        )
        self.rec.log(
            f"{path}/label",
            rr.CoordinateFrame(frame),
            rr.Points3D([[0.0, 0.0, 0.0]], labels=[f"{name}/{mode}"], colors=[color], radii=0.002),
            static=True,
        )

    # -- LINE-2D ------------------------------------------------------------------------------

    def log_view_boxes(
        self, name: str, index: int, rgb: np.ndarray, boxes_xywh: list, labels: list[str]
    ) -> None:
        """A frame with the boxes an image estimator matched (best first, green), on ``frame``."""
        self.rec.set_time("frame", sequence=index)
        self.rec.log(f"{name}/image", rr.Image(rgb).compress(jpeg_quality=85))
        if boxes_xywh:
            self.rec.log(
                f"{name}/image/matches",
                rr.Boxes2D(
                    array=boxes_xywh,
                    array_format=rr.Box2DFormat.XYWH,
                    labels=labels,
                    colors=[(0, 230, 90)] + [(230, 200, 0)] * (len(boxes_xywh) - 1),
                ),
            )
        else:
            self.rec.log(f"{name}/image/matches", rr.Clear(recursive=False))


@contextmanager
def optional_recording(path: Path | None, command: str, scenario) -> Iterator[RerunLog | None]:
    """A RerunLog for ``path`` (None: no recording, and no cost), named after the command and the
    scenario. The file appears only when the block completes; on an exception it is discarded."""
    if path is None:
        yield None
        return
    rlog = RerunLog(path, recording_name=f"{command}-{scenario.name}-seed{scenario.seed}")
    try:
        yield rlog
    except BaseException:
        rlog.close(keep=False)
        raise
    rlog.close()
