"""The MuJoCo world, built in code with mujoco.MjSpec: the UR5 from example-robot-data (collision
STLs, tool0 kept as a body), joint position servos, a table, lights, objects from models/, and an
RGB-D camera rigidly mounted on tool0 at the scenario's true hand-eye transform T_tool_cam."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from scanbot.config import PoseSpec, Scenario
from scanbot.geometry.camera import Intrinsics, convert_camera_axes
from scanbot.geometry.se3 import make_T, quat_wxyz_from_R, rpy_to_R, transform_points
from scanbot.models import ModelInfo, get_model, load_mesh
from scanbot.robot_description import JOINT_NAMES, TOOL_LINK, urdf_text_for_simulation

CAMERA_NAME = "rgbd"
ROBOT_RGBA = (0.62, 0.66, 0.72, 1.0)
ARMATURE_KGM2 = (0.4, 0.4, 0.25, 0.08, 0.08, 0.08)  # reflected rotor inertia of the UR gearboxes
TABLE_THICKNESS_M = 0.04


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

    @property
    def target(self) -> PlacedObject:
        return self.objects[0]


def resting_pose(
    info: ModelInfo, xy_m: tuple[float, float], rpy_deg: tuple[float, float, float]
) -> np.ndarray:
    """T_base_obj with the model rotated by rpy and lowered until its lowest vertex touches z = 0."""
    R = rpy_to_R(np.radians(rpy_deg))
    vertices = load_mesh(info).vertices
    z_min = float((vertices @ R.T)[:, 2].min())
    return make_T(R, np.array([xy_m[0], xy_m[1], -z_min]))


def build_world(scenario: Scenario) -> World:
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
    objects = _add_objects(spec, scenario)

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
    for pos, diffuse in (((0.6, 0.8, 1.8), 0.55), ((0.6, -0.8, 1.8), 0.45), ((-0.6, 0.0, 2.0), 0.3)):
        target = np.array([0.55, 0.0, 0.0])
        direction = target - np.asarray(pos)
        wb.add_light(
            pos=list(pos),
            dir=list(direction / np.linalg.norm(direction)),
            diffuse=[diffuse] * 3,
            specular=[0.1] * 3,
            castshadow=False,
        )


def _add_objects(spec: mujoco.MjSpec, scenario: Scenario) -> list[PlacedObject]:
    placed = []
    for i, obj in enumerate(scenario.objects):
        info = get_model(obj.model)
        mesh = load_mesh(info)
        T_base_obj = resting_pose(info, obj.position_xy_m, obj.rpy_deg)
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
            rgba=[*obj.rgb, 1.0],
        )
        placed.append(PlacedObject(info=info, instance_id=i + 1, body_name=body_name, T_base_obj=T_base_obj))
    return placed
