"""The Rerun recording: one self-contained file per command, on the ``frame`` timeline, in named
transform frames.

The robot comes from Rerun's URDF loader (meshes resolved through AMENT_PREFIX_PATH) and is
animated by the encoder readings, so ``tool0`` is where the robot *believes* the flange is; the
camera hangs off it at the hand-eye transform the pipeline uses (``camera``, orange); the
simulator's true camera is drawn beside it (``camera_gt``, green). Frames: ``base_link`` (=
scanbot's base), the URDF links, ``camera`` / ``camera_image``, ``camera_gt`` /
``camera_gt_image``, ``object_<i>``, one ``estimate_<name>_<mode>`` per final estimate.

Every temporal log sets its ``frame`` first (``at``), so that nothing carries another frame's
stamp; whatever holds for the whole run is static. The file is written to a temporary name and
renamed when closed; a unique recording id per run keeps two runs apart in the viewer.
"""

from __future__ import annotations

import os
import tempfile
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from scanbot import __version__
from scanbot.geometry.camera import Intrinsics
from scanbot.io import replace_path, temporary_path
from scanbot.lazy import lazy_module
from scanbot.robot_description import JOINT_NAMES, cmeel_prefix, urdf_text_for_rerun

rr = lazy_module("rerun")  # imported when a recording is opened

BASE_FRAME = "base_link"
DEPTH_UNITS_PER_M = 10000.0
IMAGE = "world/camera/image"  # the believed camera's image plane: rgb, depth, masks, overlays
BELIEVED_COLOR = (255, 170, 0)
TRUE_COLOR = (0, 200, 90)


def transform(T_parent_child: np.ndarray, parent: str, child: str):
    return rr.Transform3D(
        translation=T_parent_child[:3, 3],
        mat3x3=T_parent_child[:3, :3],
        parent_frame=parent,
        child_frame=child,
    )


class RerunLog:
    """Writes one .rrd file; open it with ``optional_recording`` so that an exception leaves no
    file behind. ``all_frames``: depth and masks on every frame, not only on the keyframes."""

    def __init__(
        self,
        path: Path,
        *,
        recording_name: str = "scanbot",
        properties: dict | None = None,
        all_frames: bool = False,
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = temporary_path(self.path)
        self.rec = rr.RecordingStream("scanbot", recording_id=str(uuid.uuid4()))
        self.rec.send_recording_name(recording_name)
        self.rec.save(str(self._tmp))
        self.rec.send_property("scanbot", rr.AnyValues(version=__version__, **(properties or {})))
        self.all_frames = all_frames
        self._revolute = []
        self._framed: set[str] = set()  # entities whose CoordinateFrame is logged (statically)

    def close(self, *, keep: bool = True) -> None:
        self.rec.flush()
        self.rec.disconnect()
        if keep:
            replace_path(self._tmp, self.path)
        else:
            self._tmp.unlink(missing_ok=True)

    def at(self, frame: int) -> None:
        """Stamp what follows with scan frame ``frame`` (and nothing else)."""
        self.rec.reset_time()
        self.rec.set_time("frame", sequence=int(frame))

    def log(self, path: str, *archetypes, static: bool = False) -> None:
        """Log at the current frame (or static). An entity's CoordinateFrame goes in statically,
        once: logged at one frame only, the entity would have no transform path at the others."""
        if not static:
            frames = [a for a in archetypes if isinstance(a, rr.CoordinateFrame)]
            if frames:
                if path not in self._framed:
                    self.rec.log(path, *frames, static=True)
                    self._framed.add(path)
                archetypes = tuple(a for a in archetypes if not isinstance(a, rr.CoordinateFrame))
        self.rec.log(path, *archetypes, static=static)

    def text(self, message: str, *, level: str = "INFO", frame: int | None = None) -> None:
        """A line of the run's log (TextLog): notes, warnings, no-estimate reasons, failures."""
        if frame is not None:
            self.at(frame)
        self.rec.log("log", rr.TextLog(message, level=level), static=frame is None)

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

    def log_camera_model(
        self,
        intr: Intrinsics,
        T_tool_cam: np.ndarray | None,
        object_names: dict[int, str],
        target_id: int = 1,
    ) -> None:
        """The believed camera (on tool0 at T_tool_cam; None: placed per frame at the pose the
        scan states) and the true one, as pinhole frustums, and the annotation contexts of the
        masks: object names, the target blue and every other object grey, a transparent
        background."""
        if T_tool_cam is not None:
            self.log("world/camera", transform(T_tool_cam, "tool0", "camera"), static=True)
        for name, color in (("camera", BELIEVED_COLOR), ("camera_gt", TRUE_COLOR)):
            self.log(
                f"world/{name}/image",
                rr.Pinhole(
                    image_from_camera=intr.K,
                    resolution=[intr.width, intr.height],
                    camera_xyz=rr.ViewCoordinates.RDF,
                    parent_frame=name,
                    child_frame=f"{name}_image",
                    image_plane_distance=0.08,
                    color=color,
                ),
                static=True,
            )
        background = rr.AnnotationInfo(id=0, label="background", color=(0, 0, 0, 0))
        objects = [
            rr.AnnotationInfo(id=i, label=n, color=(40, 130, 255) if i == target_id else (120, 120, 130))
            for i, n in object_names.items()
        ]
        self.log(
            f"{IMAGE}/mask",
            rr.CoordinateFrame("camera_image"),
            rr.AnnotationContext([background, *objects]),
            static=True,
        )
        segmented = rr.AnnotationInfo(id=1, label="segmented by colour", color=(255, 140, 0))
        self.log(f"{IMAGE}/segmentation", rr.CoordinateFrame("camera_image"), rr.AnnotationContext([background, segmented]), static=True)  # fmt: skip
        # the masks lie on the RGB, the boxes (default order 10) and outlines (20) on both
        self.log(f"{IMAGE}/rgb", rr.CoordinateFrame("camera_image"), rr.EncodedImage.from_fields(draw_order=-20.0), static=True)  # fmt: skip
        self.log(f"{IMAGE}/depth", rr.CoordinateFrame("camera_image"), rr.DepthImage.from_fields(draw_order=-20.0), static=True)  # fmt: skip

    def log_object(self, index: int, name: str, mesh, T_base_obj: np.ndarray, rgb: tuple) -> None:
        """Ground-truth object mesh (vertices in metres, model frame) at T_base_obj."""
        path = f"world/objects/{index}_{name}"
        self.log(path, transform(T_base_obj, BASE_FRAME, f"object_{index}"), static=True)
        self.log(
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
        self.log(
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

    def log_bin(self, walls: list[tuple[np.ndarray, np.ndarray]], rgb: tuple) -> None:
        """The bin's walls: (centre, half sizes) boxes in the base frame, metres."""
        if walls:
            self.log(
                "world/bin",
                rr.CoordinateFrame(BASE_FRAME),
                rr.Boxes3D(
                    centers=[c for c, _ in walls],
                    half_sizes=[h for _, h in walls],
                    colors=[tuple(round(255 * v) for v in rgb)],
                    fill_mode="solid",
                ),
                static=True,
            )

    # -- the scan, per frame -------------------------------------------------------------------

    def log_scan_frame(self, frame, *, keyframe: bool) -> None:
        """One frame: the robot at its encoder readings (or the camera at the pose the scan
        states), the true camera, the RGB image, and on keyframes (every frame with
        ``all_frames``) the depth and the ground-truth mask."""
        self.at(frame.index)
        self.rec.set_time("scan_time", duration=frame.time_s)
        if frame.T_base_cam_stated is not None:  # no robot: the camera where the scan says
            self.log("world/camera", transform(frame.T_base_cam_stated, BASE_FRAME, "camera"))
        else:
            for joint, q in zip(self._revolute, frame.joints_rad, strict=True):
                self.log("world/robot/joint_transforms", joint.compute_transform(float(q), clamp=False))
        if frame.T_base_cam_gt is not None:  # a recording without ground truth has no true camera
            self.log("world/camera_gt", transform(frame.T_base_cam_gt, BASE_FRAME, "camera_gt"))
        self.log(f"{IMAGE}/rgb", rr.Image(frame.rgb).compress(jpeg_quality=90))
        if keyframe or self.all_frames:
            depth_units = np.rint(frame.depth_m * DEPTH_UNITS_PER_M).clip(0, 65535).astype(np.uint16)
            self.log(f"{IMAGE}/depth", rr.DepthImage(depth_units, meter=DEPTH_UNITS_PER_M))
            ids = frame.mask.astype(np.uint8) if frame.mask.max(initial=0) < 256 else frame.mask
            self.log(f"{IMAGE}/mask", rr.SegmentationImage(ids, opacity=0.5, draw_order=-10.0))

    def log_segmentation(self, index: int, mask: np.ndarray | None) -> None:
        """The segmentation (segmentation.method) an estimator consumed for frame ``index``, eroded
        as the reconstruction fuses it (None: empty)."""
        self.at(index)
        if mask is None:
            self.log(f"{IMAGE}/segmentation", rr.Clear(recursive=False))
        else:
            self.log(
                f"{IMAGE}/segmentation",
                rr.SegmentationImage(mask.astype(np.uint8), opacity=0.45, draw_order=-9.0),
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
        self.log("world/board", transform(T_base_board, BASE_FRAME, "board"), static=True)
        self.log(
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
        self.rec.reset_time()
        self.rec.set_time("calibration_view", sequence=view.index)
        self.log(
            "world/calibration/camera", transform(view.T_base_tool @ T_tool_cam_est, BASE_FRAME, "calib_cam")
        )
        self.log(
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
        self.log(
            "world/calibration/camera/image/rgb",
            rr.CoordinateFrame("calib_cam_image"),
            rr.Image(view.rgb).compress(jpeg_quality=90),
        )
        if view.corners_px is not None:
            self.log(
                "world/calibration/camera/image/corners",
                rr.CoordinateFrame("calib_cam_image"),
                rr.Points2D(
                    view.corners_px, radii=3.0, colors=(0, 220, 80), labels=[str(i) for i in view.corner_ids]
                ),
            )
        else:
            self.log("world/calibration/camera/image/corners", rr.Clear(recursive=False))
        self.log(
            "world/calibration/status",
            rr.TextLog(
                view.skipped or f"{len(view.corner_ids)} corners, rms {view.reprojection_rms_px:.3f} px"
            ),
        )

    # -- reconstruction -----------------------------------------------------------------------

    def log_reconstruction_step(self, step, model_points_base: np.ndarray) -> None:
        """Raw (FK only) and ICP-refined clouds of one keyframe, and the reconstruction so far,
        at that keyframe's frame; the ICP residual as a scalar."""
        self.at(step.index)
        for name, pts, color in (
            ("raw_fk", step.raw_points_base, (230, 60, 60)),
            ("refined", step.refined_points_base, (60, 200, 90)),
            ("model", model_points_base, (200, 200, 210)),
        ):
            self.log(
                f"world/reconstruction/{name}",
                rr.CoordinateFrame(BASE_FRAME),
                rr.Points3D(pts, radii=0.0008, colors=color),
            )
        if step.icp_rmse_m is not None:
            self.log("metrics/reconstruction/icp_rmse_mm", rr.Scalars(step.icp_rmse_m * 1000))


@contextmanager
def optional_recording(
    path: Path | None, command: str, scenario, *, all_frames: bool = False
) -> Iterator[RerunLog | None]:
    """A RerunLog for ``path`` (None: no recording, and no cost), named after the command and the
    scenario. The file appears only when the block completes; on an exception it is discarded."""
    if path is None:
        yield None
        return
    rlog = RerunLog(
        path,
        recording_name=f"{command}-{scenario.name}-seed{scenario.seed}",
        properties={"command": command, "scenario": scenario.name, "seed": scenario.seed},
        all_frames=all_frames,
    )
    try:
        yield rlog
    except BaseException:
        rlog.close(keep=False)
        raise
    rlog.close()
