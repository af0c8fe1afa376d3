"""The MuJoCo world, built in code with mujoco.MjSpec: the UR5 from example-robot-data (collision
STLs, tool0 kept as a body), joint position servos, a table, lights, objects from models/, and an
RGB-D camera rigidly mounted on tool0 at the scenario's true hand-eye transform T_tool_cam."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import mujoco
import numpy as np

from scanbot.config import BoardSpec, PoseSpec, Scenario
from scanbot.geometry.camera import Intrinsics, convert_camera_axes
from scanbot.geometry.se3 import make_T, quat_wxyz_from_R, rpy_to_R, transform_points
from scanbot.models import ModelInfo, get_model, load_mesh
from scanbot.robot_description import JOINT_NAMES, TOOL_LINK, urdf_text_for_simulation
from scanbot.sim.clutter import scenario_bin_walls, settle

CAMERA_NAME = "rgbd"
ROBOT_RGBA = (0.62, 0.66, 0.72, 1.0)
ARMATURE_KGM2 = (0.4, 0.4, 0.25, 0.08, 0.08, 0.08)  # reflected rotor inertia of the UR gearboxes
TABLE_THICKNESS_M = 0.04
BIN_WALL = "bin_wall_"  # the bin's wall geoms: bin_wall_0 .. bin_wall_3
TARGET_GROUP = 1  # the target's geom group where other objects could hide it (visible by default)


def pose_spec_to_T(spec: PoseSpec) -> np.ndarray:
    return make_T(rpy_to_R(np.radians(spec.rpy_deg)), np.asarray(spec.translation_m, dtype=float))


def intrinsics_of(scenario: Scenario) -> Intrinsics:
    c = scenario.camera
    return Intrinsics(
        width=c.width,
        height=c.height,
        fx=c.fx,
        fy=c.fy,
        cx=(c.width - 1) / 2 if c.cx is None else c.cx,
        cy=(c.height - 1) / 2 if c.cy is None else c.cy,
    )


@dataclass
class PlacedObject:
    """An object in the world: its catalogue entry, instance id in masks (1-based) and GT pose."""

    info: ModelInfo
    instance_id: int
    body_name: str
    T_base_obj: np.ndarray

    @property
    def centre_base(self) -> np.ndarray:
        """Its bounding-box centre in the base frame (where scans aim), whatever its origin."""
        return transform_points(self.T_base_obj, self.info.centre_m[None])[0]


@dataclass
class World:
    model: mujoco.MjModel
    intrinsics: Intrinsics
    T_tool_cam: np.ndarray  # the true hand-eye transform (OpenCV camera axes)
    objects: list[PlacedObject]
    qpos_adr: np.ndarray  # qpos index of each UR5 joint, JOINT_NAMES order
    dof_adr: np.ndarray
    camera_id: int
    tool_body_id: int
    geom_instance: np.ndarray  # per geom: instance id of its object, 0 for everything else
    T_base_board: np.ndarray | None = None  # ChArUco board frame (OpenCV board axes), if placed
    occluders: bool = False  # other objects or a bin could hide the target (visib_fract below 1)

    @property
    def target(self) -> PlacedObject:
        return self.objects[0]


def resting_pose(
    info: ModelInfo, xy_m: tuple[float, float], rpy_deg: tuple[float, float, float]
) -> np.ndarray:
    """T_base_obj with the model rotated by rpy, its bounding-box centre above ``xy_m`` and its
    lowest vertex on z = 0 (the model's origin may be anywhere)."""
    R = rpy_to_R(np.radians(rpy_deg))
    vertices = load_mesh(info).vertices
    z_min = float((vertices @ R.T)[:, 2].min())
    centre = R @ info.centre_m
    return make_T(R, np.array([xy_m[0] - centre[0], xy_m[1] - centre[1], -z_min]))


def build_world(scenario: Scenario, *, with_objects: bool = True, with_board: bool = False) -> World:
    """Compile the world. The calibration world has the board and no objects."""
    spec = mujoco.MjSpec.from_string(urdf_text_for_simulation())
    spec.modelname = "scanbot_ur5"
    spec.option.timestep = scenario.robot.timestep_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # The scan is planned collision-free; contacts would only add solver cost.
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    spec.visual.global_.offwidth = max(scenario.camera.width, 640)
    spec.visual.global_.offheight = max(scenario.camera.height, 480)
    spec.visual.headlight.ambient = [0.25, 0.25, 0.25]
    spec.visual.headlight.diffuse = [0.35, 0.35, 0.35]

    for body in spec.bodies:
        if body.name != "world":
            body.gravcomp = 1.0  # the controller's gravity feed-forward
    for geom in spec.geoms:
        geom.rgba = ROBOT_RGBA
    for name, armature, kp in zip(JOINT_NAMES, ARMATURE_KGM2, scenario.robot.kp, strict=True):
        spec.joint(name).armature = armature
        act = spec.add_actuator(name=f"servo_{name}", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=kp, dampratio=scenario.robot.damping_ratio)

    _add_table_and_lights(spec, scenario)
    objects = _add_objects(spec, scenario) if with_objects else []
    T_base_board = add_charuco_board(spec, scenario.calibration.board) if with_board else None

    intr = intrinsics_of(scenario)
    T_tool_cam = pose_spec_to_T(scenario.camera.T_tool_cam)
    T_tool_mjcam = convert_camera_axes(T_tool_cam)
    cam = spec.body(TOOL_LINK).add_camera(name=CAMERA_NAME)
    cam.pos = T_tool_mjcam[:3, 3]
    cam.quat = quat_wxyz_from_R(T_tool_mjcam[:3, :3])
    cam.fovy = intr.fovy_deg

    model = spec.compile()
    # Clip planes are fractions of the model extent in MuJoCo; set them in metres.
    model.vis.map.znear = 0.02 / model.stat.extent
    model.vis.map.zfar = 10.0 / model.stat.extent

    geom_instance = np.zeros(model.ngeom, dtype=np.uint16)
    for obj in objects:
        body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, obj.body_name)
        geom_instance[model.geom_bodyid == body_id] = obj.instance_id
    occluders = len(objects) > 1 or scenario.clutter.bin_size_xy_m is not None
    if with_objects and occluders:  # the target alone in geom group TARGET_GROUP: its silhouette unoccluded
        model.geom_group[:] = 0
        model.geom_group[geom_instance == objects[0].instance_id] = TARGET_GROUP
    joint_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in JOINT_NAMES]
    return World(
        model=model,
        intrinsics=intr,
        T_tool_cam=T_tool_cam,
        objects=objects,
        qpos_adr=model.jnt_qposadr[joint_ids].copy(),
        dof_adr=model.jnt_dofadr[joint_ids].copy(),
        camera_id=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_NAME),
        tool_body_id=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, TOOL_LINK),
        geom_instance=geom_instance,
        T_base_board=T_base_board,
        occluders=with_objects and occluders,
    )


def _add_table_and_lights(spec: mujoco.MjSpec, scenario: Scenario) -> None:
    t = scenario.table
    wb = spec.worldbody
    wb.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[t.size_xy_m[0] / 2, t.size_xy_m[1] / 2, TABLE_THICKNESS_M / 2],
        pos=[t.center_xy_m[0], t.center_xy_m[1], -TABLE_THICKNESS_M / 2],
        rgba=[*t.rgb, 1.0],
    )
    wb.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[4.0, 4.0, 0.1],
        pos=[0.0, 0.0, -0.75],
        rgba=[0.45, 0.42, 0.38, 1.0],
    )
    light = scenario.lighting
    for pos, diffuse in (((0.6, 0.8, 1.8), 0.55), ((0.6, -0.8, 1.8), 0.45), ((-0.6, 0.0, 2.0), 0.3)):
        target = np.array([0.55, 0.0, 0.0])
        direction = target - np.asarray(pos)
        wb.add_light(
            pos=list(pos),
            dir=list(direction / np.linalg.norm(direction)),
            diffuse=[diffuse * light.diffuse_scale] * 3,
            specular=[light.light_specular] * 3,
            castshadow=False,
        )
    # the objects' gloss (MuJoCo's default material has specular and shininess 0.5)
    spec.add_material(name="object_surface", specular=light.object_specular, shininess=light.object_shininess)


def _add_objects(spec: mujoco.MjSpec, scenario: Scenario) -> list[PlacedObject]:
    """The scenario's objects at their resting poses, then the clutter's distractors where they
    settled (scanbot.sim.clutter), all fixed: nothing moves during the scan."""
    placed = []
    for obj in scenario.objects:
        info = get_model(obj.model)
        T_base_obj = resting_pose(info, obj.position_xy_m, obj.rpy_deg)
        placed.append(_add_object(spec, len(placed), info, T_base_obj, obj.rgb))
    for d in settle(scenario, placed[0].T_base_obj):
        placed.append(_add_object(spec, len(placed), d.info, d.T_base_obj, scenario.clutter.rgb))
    for k, (centre, half) in enumerate(scenario_bin_walls(scenario, placed[0].T_base_obj)):
        spec.worldbody.add_geom(
            name=f"{BIN_WALL}{k}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=half,
            pos=centre,
            rgba=[*scenario.clutter.bin_rgb, 1.0],
        )
    return placed


def _add_object(
    spec: mujoco.MjSpec, i: int, info: ModelInfo, T_base_obj: np.ndarray, rgb: tuple[float, float, float]
) -> PlacedObject:
    mesh = load_mesh(info)
    mesh_name = f"mesh_{i}_{info.name}"
    mj_mesh = spec.add_mesh(name=mesh_name)
    # Vertices already in the body frame, so MuJoCo's re-centring does not move the surface.
    mj_mesh.uservert = transform_points(T_base_obj, mesh.vertices).flatten().tolist()
    mj_mesh.userface = np.asarray(mesh.faces, dtype=np.int32).flatten().tolist()
    body_name = f"object_{i}"
    body = spec.worldbody.add_body(name=body_name)
    body.add_geom(
        name=f"object_{i}_geom",
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname=mesh_name,
        material="object_surface",
        rgba=[*rgb, 1.0],
    )
    return PlacedObject(info=info, instance_id=i + 1, body_name=body_name, T_base_obj=T_base_obj)


BOARD_PX_PER_M = 4000  # texture resolution: 160 px per 40 mm square
BOARD_MARGIN_M = 0.02  # white quiet zone around the squares, which marker detection needs


def charuco_board(spec: BoardSpec) -> cv2.aruco.CharucoBoard:
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, spec.dictionary))
    return cv2.aruco.CharucoBoard(tuple(spec.squares_xy), spec.square_m, spec.marker_m, dictionary)


def board_texture(spec: BoardSpec) -> np.ndarray:
    """The printed board with its margin, (H, W) uint8, row 0 at the board's top (OpenCV y = 0)."""
    w_m = spec.squares_xy[0] * spec.square_m + 2 * BOARD_MARGIN_M
    h_m = spec.squares_xy[1] * spec.square_m + 2 * BOARD_MARGIN_M
    size = (round(w_m * BOARD_PX_PER_M), round(h_m * BOARD_PX_PER_M))
    return charuco_board(spec).generateImage(size, marginSize=round(BOARD_MARGIN_M * BOARD_PX_PER_M))


def add_charuco_board(spec: mujoco.MjSpec, board: BoardSpec) -> np.ndarray:
    """A textured 2 mm plate on the table; returns T_base_board (origin at the squares' outer
    corner where OpenCV's board frame starts, x along the columns, y along the rows, z into the
    table)."""
    image = board_texture(board)
    tex = spec.add_texture(
        name="charuco",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        width=image.shape[1],
        height=image.shape[0],
        nchannel=3,
    )
    # MuJoCo's texture rows run from v = 0 upward: store the image bottom row first
    tex.data = np.ascontiguousarray(np.repeat(np.flipud(image)[..., None], 3, axis=2)).tobytes()
    mat = spec.add_material(name="charuco")
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "charuco"
    w = board.squares_xy[0] * board.square_m
    h = board.squares_xy[1] * board.square_m
    hw, hh = w / 2 + BOARD_MARGIN_M, h / 2 + BOARD_MARGIN_M
    top = np.array([[-hw, -hh, 0.0], [hw, -hh, 0.0], [hw, hh, 0.0], [-hw, hh, 0.0]])
    mesh = spec.add_mesh(name="charuco_plate")
    mesh.uservert = np.vstack([top, top - [0.0, 0.0, 0.002]]).flatten().tolist()
    mesh.userface = [
        0,
        1,
        2,
        0,
        2,
        3,
        4,
        6,
        5,
        4,
        7,
        6,
        0,
        4,
        5,
        0,
        5,
        1,
        1,
        5,
        6,
        1,
        6,
        2,
        2,
        6,
        7,
        2,
        7,
        3,
        3,
        7,
        4,
        3,
        4,
        0,
    ]
    mesh.usertexcoord = [0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0] * 2
    T_base_plate = make_T(
        rpy_to_R(np.radians([0.0, 0.0, board.yaw_deg])), np.array([*board.center_xy_m, 0.0005])
    )
    body = spec.worldbody.add_body(
        name="charuco_board", pos=T_base_plate[:3, 3], quat=quat_wxyz_from_R(T_base_plate[:3, :3])
    )
    body.add_geom(
        type=mujoco.mjtGeom.mjGEOM_MESH, meshname="charuco_plate", material="charuco", rgba=[1, 1, 1, 1]
    )
    T_plate_board = np.array([[1.0, 0, 0, -w / 2], [0, -1.0, 0, h / 2], [0, 0, -1.0, 0], [0, 0, 0, 1.0]])
    return T_base_plate @ T_plate_board
