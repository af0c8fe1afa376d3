"""Distractors around the target: catalogue models dropped at seeded spots on the table and
settled by MuJoCo's physics (the scenario's ``clutter`` section, docs/clutter.md).

The target (the scenario's first object) stays where the scenario puts it: its pose is the
experiment's, and a user comparing estimators wants it fixed while the clutter varies. Each
distractor gets a seeded drop: a spot within ``spread_m`` of the target's centre whose bounding
circle keeps ``clearance_m`` from the target's and every earlier one's (a negative clearance lets
them overlap), an orientation drawn uniformly from SO(3), and its lowest point ``drop_height_m``
above the table, or above the tops of the circles it overlaps, so that nothing starts inside
another. A world of the table, the target (fixed) and the distractors (free bodies, colliding
through their convex hulls as MuJoCo collides meshes, with rolling friction) then runs
``settle_s`` of physics, and more while the pile still creeps. The distractors end resting on
the table, on each other or leaning on the target; hulls overlapping by more than
MAX_PENETRATION_M are refused. The scan world places them there as fixed bodies: nothing moves
during the scan.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from scanbot.config import ClutterSpec, Scenario
from scanbot.errors import ScanbotError
from scanbot.geometry.se3 import R_from_quat_wxyz, make_T, quat_wxyz_from_R
from scanbot.models import ModelInfo, get_model, load_mesh
from scanbot.scenario_models import distractor_models

CLUTTER_STREAM = 0xC1A7  # the placement's random stream: apart from the scan's and the device's
PLACEMENT_TRIES = 200  # per distractor, before the spread is declared too small
SETTLE_TIMESTEP_S = 0.002
MAX_PENETRATION_M = 0.001  # deeper contacts after settling are refused, not scanned
SETTLED_OVER_S, SETTLED_M = 0.5, 0.002
JOINT_DAMPING = 5e-4  # N s/m and N m s/rad: a 0.1 kg part's rocking decays in about half a second
NOSLIP_ITERATIONS = 4
ROLLING_FRICTION = (1.0, 0.02, 0.01)  # sliding, torsional (m), rolling (m): parts come to rest


@dataclass(frozen=True)
class Distractor:
    """A distractor where it came to rest."""

    info: ModelInfo
    T_base_obj: np.ndarray


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """Uniform on SO(3): a normalised Gaussian quaternion."""
    q = rng.normal(size=4)
    return R_from_quat_wxyz(q / np.linalg.norm(q))


def _footprint_radius(vertices: np.ndarray) -> float:
    """Radius of a vertex set's bounding circle in the table plane, about its xy centre."""
    xy = vertices[:, :2] - (vertices[:, :2].min(axis=0) + vertices[:, :2].max(axis=0)) / 2
    return float(np.sqrt((xy**2).sum(axis=1)).max())


def target_vertices(scenario: Scenario, T_base_target: np.ndarray) -> np.ndarray:
    """The target's mesh vertices (N, 3) in the base frame, in metres."""
    vertices = load_mesh(get_model(scenario.target.model)).vertices
    return vertices @ T_base_target[:3, :3].T + T_base_target[:3, 3]


def footprint_centre_xy(vertices_base: np.ndarray) -> np.ndarray:
    """The centre (x, y) of a vertex set's bounding box in the table plane: where the
    distractors gather and the bin stands."""
    return (vertices_base[:, :2].min(axis=0) + vertices_base[:, :2].max(axis=0)) / 2


def bin_walls(clutter: ClutterSpec, centre_xy: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The bin's four walls as boxes (centre, half sizes; base frame, metres) standing on the
    table around ``centre_xy`` (the target's bounding-box centre); none without a bin."""
    if clutter.bin_size_xy_m is None:
        return []
    (ix, iy), t, h = (
        np.asarray(clutter.bin_size_xy_m) / 2,
        clutter.bin_wall_thickness_m,
        clutter.bin_wall_height_m,
    )
    cx, cy = centre_xy
    return [
        (np.array([cx + sx * (ix + t / 2), cy, h / 2]), np.array([t / 2, iy + t, h / 2])) for sx in (1, -1)
    ] + [(np.array([cx, cy + sy * (iy + t / 2), h / 2]), np.array([ix, t / 2, h / 2])) for sy in (1, -1)]


def scenario_bin_walls(scenario: Scenario, T_base_target: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """``bin_walls`` of the scenario's bin, around its target at T_base_target."""
    if scenario.clutter.bin_size_xy_m is None:
        return []
    placed = target_vertices(scenario, T_base_target)
    return bin_walls(scenario.clutter, footprint_centre_xy(placed))


def check_bin(scenario: Scenario, T_base_target: np.ndarray) -> None:
    """A bin the target does not fit in is refused, with the key named."""
    size = scenario.clutter.bin_size_xy_m
    if size is None:
        return
    placed = target_vertices(scenario, T_base_target)
    lo, hi = placed.min(axis=0), placed.max(axis=0)
    if np.any(hi[:2] - lo[:2] >= np.asarray(size)):
        raise ScanbotError(
            f"clutter.bin_size_xy_m = {list(size)} m is smaller than the target "
            f"({(hi[0] - lo[0]) * 1000:.0f} x {(hi[1] - lo[1]) * 1000:.0f} mm in the table plane): enlarge it"
        )


def drop_poses(scenario: Scenario, T_base_target: np.ndarray) -> list[tuple[ModelInfo, np.ndarray]]:
    """The distractors' seeded drop poses T_base_obj, before physics; inside the bin if there
    is one."""
    c = scenario.clutter
    check_bin(scenario, T_base_target)
    rng = np.random.default_rng([scenario.seed, CLUTTER_STREAM])
    names = distractor_models(scenario)
    placed = target_vertices(scenario, T_base_target)
    centre = footprint_centre_xy(placed)
    circles = [(centre, _footprint_radius(placed), placed[:, 2].max())]  # (xy centre, radius, top z)
    if c.bin_size_xy_m is None:  # the spots must lie on the table, or inside the bin
        half = np.asarray(scenario.table.size_xy_m) / 2
        area_lo = np.asarray(scenario.table.center_xy_m) - half
        area_hi = np.asarray(scenario.table.center_xy_m) + half
    else:
        area_lo, area_hi = centre - np.asarray(c.bin_size_xy_m) / 2, centre + np.asarray(c.bin_size_xy_m) / 2
    drops = []
    for k in range(c.count):
        info = get_model(names[int(rng.integers(len(names)))])
        R = random_rotation(rng)
        vertices = load_mesh(info).vertices @ R.T
        radius = _footprint_radius(vertices)
        for _ in range(PLACEMENT_TRIES):
            r = c.spread_m * np.sqrt(rng.uniform())
            angle = rng.uniform(0, 2 * np.pi)
            spot = centre + r * np.array([np.cos(angle), np.sin(angle)])
            free = all(np.linalg.norm(spot - o) >= radius + ro + c.clearance_m for o, ro, _ in circles)
            inside = np.all(spot - radius >= area_lo) and np.all(spot + radius <= area_hi)
            if free and inside:
                break
        else:
            raise ScanbotError(
                f"clutter: distractor {k + 1} of {c.count} ({info.name}, {2 * radius * 1000:.0f} mm across) "
                f"finds no spot within clutter.spread_m = {c.spread_m} m of the target, "
                f"clutter.clearance_m = {c.clearance_m} m clear of the others"
                + (
                    ""
                    if c.bin_size_xy_m is None
                    else f", inside clutter.bin_size_xy_m = {list(c.bin_size_xy_m)} m"
                )
                + ": lower clutter.count or raise clutter.spread_m"
            )
        # a negative clearance lets bounding circles overlap: then it drops from above the
        # tops it overlaps, onto them, never starting inside one
        below = [top for o, ro, top in circles if np.linalg.norm(spot - o) < radius + ro]
        bottom = max([0.0, *below]) + c.drop_height_m
        xy_mid = (vertices[:, :2].min(axis=0) + vertices[:, :2].max(axis=0)) / 2
        z = bottom - vertices[:, 2].min()
        circles.append((spot, radius, bottom + float(np.ptp(vertices[:, 2]))))
        drops.append((info, make_T(R, np.array([spot[0] - xy_mid[0], spot[1] - xy_mid[1], z]))))
    return drops


def _add_mesh(spec: mujoco.MjSpec, name: str, vertices: np.ndarray, faces: np.ndarray) -> None:
    mesh = spec.add_mesh(name=name)
    mesh.uservert = np.asarray(vertices, float).flatten().tolist()
    mesh.userface = np.asarray(faces, dtype=np.int32).flatten().tolist()
    mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX  # an open CAD mesh has no volume


def settle(scenario: Scenario, T_base_target: np.ndarray) -> list[Distractor]:
    """The distractors dropped (``drop_poses``) and settled by physics around the fixed target."""
    c = scenario.clutter
    if c.count == 0:
        return []
    drops = drop_poses(scenario, T_base_target)
    spec = mujoco.MjSpec()
    spec.option.timestep = SETTLE_TIMESTEP_S
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # soft contacts let a leaning part creep down its neighbour by millimetres a second; the
    # no-slip pass makes static friction hold, so piles come to rest as real ones do
    spec.option.noslip_iterations = NOSLIP_ITERATIONS
    t = scenario.table
    spec.worldbody.add_geom(
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[t.size_xy_m[0] / 2, t.size_xy_m[1] / 2, 0.02],
        pos=[t.center_xy_m[0], t.center_xy_m[1], -0.02],
    )
    for centre, half in scenario_bin_walls(scenario, T_base_target):
        spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=half, pos=centre)
    target = load_mesh(get_model(scenario.target.model))
    _add_mesh(spec, "target", target.vertices @ T_base_target[:3, :3].T + T_base_target[:3, 3], target.faces)
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname="target")
    for k, (info, T) in enumerate(drops):
        mesh = load_mesh(info)
        _add_mesh(spec, f"d{k}", mesh.vertices, mesh.faces)
        body = spec.worldbody.add_body(name=f"d{k}", pos=T[:3, 3], quat=quat_wxyz_from_R(T[:3, :3]))
        # a little damping stops a part rocking on a contact edge, which hulls keep up for seconds
        body.add_freejoint().damping = np.array([JOINT_DAMPING, 0.0, 0.0])  # (linear term, higher orders)
        # rolling and torsional friction too (condim 6): a can on its side stops rolling
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=f"d{k}",
            density=c.density_kg_m3,
            condim=6,
            friction=ROLLING_FRICTION,
        )
    model = spec.compile()
    data = mujoco.MjData(model)
    check = round(SETTLED_OVER_S / SETTLE_TIMESTEP_S)
    for _ in range(round(c.settle_s / SETTLE_TIMESTEP_S) - check):
        mujoco.mj_step(model, data)
    # at rest: no point of any distractor moved more than SETTLED_M over SETTLED_OVER_S (its
    # origin's shift plus its turn times its reach; hulls chatter and rock by a few hundredths of
    # a rad/s in place); a pile still creeping gets up to twice settle_s more
    reach_m = np.array([0.0, *(np.linalg.norm(load_mesh(info).vertices, axis=1).max() for info, _ in drops)])
    for _ in range(1 + round(2 * c.settle_s / SETTLED_OVER_S)):
        before = data.xpos.copy(), data.xmat.copy()
        for _ in range(check):
            mujoco.mj_step(model, data)
        cos = np.einsum("bi,bi->b", data.xmat, before[1]) / 2 - 0.5  # (trace(Ra^T Rb) - 1) / 2
        turned_rad = np.arccos(np.clip(cos, -1.0, 1.0))
        moved_m = float((np.linalg.norm(data.xpos - before[0], axis=1) + turned_rad * reach_m).max())
        if moved_m <= SETTLED_M:
            break
    else:
        raise ScanbotError(
            f"clutter: the distractors still move after {3 * c.settle_s:g} s of physics (a point of one by "
            f"{moved_m * 1000:.1f} mm in the last {SETTLED_OVER_S} s): raise clutter.settle_s, or let them "
            "lean on less (a larger clutter.clearance_m)"
        )
    deepest = min((data.contact[i].dist for i in range(data.ncon)), default=0.0)
    if deepest < -MAX_PENETRATION_M:
        raise ScanbotError(
            f"clutter: after settling, two objects overlap by {-deepest * 1000:.1f} mm: raise "
            "clutter.clearance_m or clutter.settle_s"
        )
    out = []
    for k, (info, _) in enumerate(drops):
        body = model.body(f"d{k}").id
        R = data.xmat[body].reshape(3, 3).copy()
        out.append(Distractor(info, make_T(R, data.xpos[body].copy())))
        if out[-1].T_base_obj[2, 3] < -0.05:
            raise ScanbotError(
                f"clutter: distractor {k + 1} ({info.name}) fell off the table: lower clutter.spread_m"
            )
    return out
