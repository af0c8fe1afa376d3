"""Generate the test objects and models_info.json: the paper's four PVC parts (shaped like its
Fig. 5) and four shapes that are hard for other reasons (carton, can, profile, freeform).

    python scripts/setup/build_models.py [--out models]

Meshes are written as binary PLY in millimetres with the origin at the bounding-box centre (BOP
convention); models_info.json holds BOP's fields plus ``file`` and ``name``. Solids are built with
manifold3d booleans, so every mesh is watertight.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import manifold3d as mf
import numpy as np
import open3d as o3d
import trimesh

SEGMENTS = 64
HUB_R, BORE_R = 21.0, 16.8  # 1" PVC socket: outer and inner radius, mm


def cylinder_x(radius: float, x0: float, x1: float) -> mf.Manifold:
    """Solid cylinder along +x from x0 to x1 (mm)."""
    c = mf.Manifold.cylinder(x1 - x0, radius, radius, SEGMENTS)
    return c.rotate([0.0, 90.0, 0.0]).translate([x0, 0.0, 0.0])


def cylinder_y(radius: float, y0: float, y1: float) -> mf.Manifold:
    c = mf.Manifold.cylinder(y1 - y0, radius, radius, SEGMENTS)
    return c.rotate([-90.0, 0.0, 0.0]).translate([0.0, y0, 0.0])


def cylinder_z(radius: float, z0: float, z1: float) -> mf.Manifold:
    return mf.Manifold.cylinder(z1 - z0, radius, radius, SEGMENTS).translate([0.0, 0.0, z0])


def box(size: tuple[float, float, float], center: tuple[float, float, float]) -> mf.Manifold:
    return mf.Manifold.cube(list(size), True).translate(list(center))


def sphere(radius: float) -> mf.Manifold:
    return mf.Manifold.sphere(radius, SEGMENTS)


def pvc_elbow() -> mf.Manifold:
    """2-hole pipe: a 90-degree elbow with socket rings at both ends."""
    body = cylinder_x(HUB_R - 1.5, 0, 62) + cylinder_y(HUB_R - 1.5, 0, 62) + sphere(HUB_R - 1.5)
    rings = cylinder_x(HUB_R, 30, 62) + cylinder_y(HUB_R, 30, 62)
    bore = cylinder_x(BORE_R, 0, 63) + cylinder_y(BORE_R, 0, 63) + sphere(BORE_R)
    return body + rings - bore


def pvc_tee() -> mf.Manifold:
    """3-hole pipe: an equal tee, run along x and branch along +y."""
    body = cylinder_x(HUB_R - 1.5, -62, 62) + cylinder_y(HUB_R - 1.5, 0, 62)
    rings = cylinder_x(HUB_R, -62, -30) + cylinder_x(HUB_R, 30, 62) + cylinder_y(HUB_R, 30, 62)
    bore = cylinder_x(BORE_R, -63, 63) + cylinder_y(BORE_R, 0, 63)
    return body + rings - bore


def pvc_valve() -> mf.Manifold:
    """Ball valve: a run with a bulged body, a stem and a lever handle toward +x (no symmetry)."""
    run = cylinder_x(HUB_R, -58, 58) + cylinder_x(29.0, -24, 24) + sphere(29.0)
    stem = cylinder_z(7.0, 20.0, 46.0)
    lever = box((78.0, 14.0, 8.0), (28.0, 0.0, 50.0)) + cylinder_z(10.0, 42.0, 54.0)
    return run + stem + lever - cylinder_x(BORE_R, -59, 59)


def pvc_junction_box() -> mf.Manifold:
    """3-hole junction box: a hollow box with a lid and conduit hubs on -x, +x and +y."""
    shell = box((90.0, 90.0, 50.0), (0, 0, 0)) - box((84.0, 84.0, 44.0), (0, 0, 0))
    lid = box((96.0, 96.0, 4.0), (0, 0, 27.0))
    hubs = cylinder_x(13.0, -62, -44) + cylinder_x(13.0, 44, 62) + cylinder_y(13.0, 44, 62)
    bores = cylinder_x(9.5, -63, -40) + cylinder_x(9.5, 40, 63) + cylinder_y(9.5, 40, 63)
    return shell + lid + hubs - bores


def carton() -> mf.Manifold:
    """A closed carton with nearly equal sides (70 x 66 x 62 mm): its principal axes are nearly
    degenerate, so PCA's axes swap under noise or a partial view."""
    return box((70.0, 66.0, 62.0), (0, 0, 0))


CAN_R = 33.0


def can() -> mf.Manifold:
    """A drinks can (66 mm across, 100 mm tall), necked in more at the top than at the bottom,
    with a 1 mm soldered seam down its side: symmetric about its axis but for the seam."""
    body = mf.Manifold.cylinder(86.0, CAN_R, CAN_R, 128).translate([0, 0, -44.0])
    top = mf.Manifold.cylinder(8.0, CAN_R, 29.0, 128).translate([0, 0, 42.0])
    bottom = mf.Manifold.cylinder(6.0, 30.5, CAN_R, 128).translate([0, 0, -50.0])
    seam = box((1.6, 4.0, 80.0), (CAN_R + 0.2, 0.0, -2.0))  # out to r = 34 mm
    return body + top + bottom + seam


def profile() -> mf.Manifold:
    """A 40 x 40 mm T-slot aluminium extrusion, 160 mm long (along x): a slot on each face (8.2 mm
    opening, 16 mm wide inside), a 6.8 mm centre bore. Its section is constant, so ICP is
    unconstrained along x but for the two end faces."""
    length = 160.0
    solid = box((length, 40.0, 40.0), (0, 0, 0))
    slot = box((length + 2, 8.2, 4.4), (0, 0, 20.0 - 2.1)) + box(
        (length + 2, 16.0, 7.6), (0, 0, 20.0 - 4.3 - 3.8)
    )
    for angle in (0.0, 90.0, 180.0, 270.0):
        solid -= slot.rotate([angle, 0.0, 0.0])
    return solid - cylinder_x(3.4, -length / 2 - 1, length / 2 + 1)


def freeform() -> mf.Manifold:
    """A smooth pebble-like casting (about 96 x 74 x 52 mm) with no symmetry: an ellipsoid whose
    radius is modulated by a few low-frequency waves of incommensurate phase."""

    def bump(p):
        x, y, z = p
        n = np.sqrt(x * x + y * y + z * z)
        u, v, w = x / n, y / n, z / n
        r = (
            1.0
            + 0.10 * np.sin(2.0 * u + 0.7) * np.cos(1.5 * v - 0.4)
            + 0.07 * np.sin(3.0 * w + 2.0 * u + 1.1)
        )
        r += 0.05 * np.cos(2.5 * v + 1.7 * w - 0.3)
        return (46.0 * u * r, 36.0 * v * r, 25.0 * w * r)

    return mf.Manifold.sphere(1.0, 96).warp(bump)


def rot_about_axis_mm(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    R = trimesh.transformations.rotation_matrix(angle_rad, axis)
    return R


OBJECTS = {
    # name: (obj_id, builder, symmetries given as (axis in the centred model frame, angle))
    "pvc_elbow": (1, pvc_elbow, [((1.0, 1.0, 0.0), np.pi)]),
    "pvc_tee": (2, pvc_tee, [((0.0, 1.0, 0.0), np.pi)]),
    "pvc_valve": (3, pvc_valve, []),
    "pvc_junction_box": (4, pvc_junction_box, []),
    "carton": (5, carton, [((1.0, 0.0, 0.0), np.pi), ((0.0, 1.0, 0.0), np.pi), ((0.0, 0.0, 1.0), np.pi)]),
    "can": (6, can, []),
    "profile": (
        7,
        profile,
        [((1.0, 0.0, 0.0), k * np.pi / 2) for k in (1, 2, 3)]
        + [
            ((0.0, 1.0, 0.0), np.pi),
            ((0.0, 0.0, 1.0), np.pi),
            ((0.0, 1.0, 1.0), np.pi),
            ((0.0, 1.0, -1.0), np.pi),
        ],
    ),
    "freeform": (8, freeform, []),
}
# continuous symmetries (axis, a point on it in the builder's frame, mm) and how far the mesh may depart from them: the can's
# seam (1 mm) is declared away, as BOP declares small details away (docs/models.md)
MAX_EDGE_MM = {"profile": 40.0}
CONTINUOUS = {"can": ([((0.0, 0.0, 1.0), (0.0, 0.0, 0.0))], 1.1)}


def to_trimesh(solid: mf.Manifold, max_edge_mm: float | None = None) -> trimesh.Trimesh:
    m = solid.to_mesh()
    mesh = trimesh.Trimesh(np.asarray(m.vert_properties)[:, :3], np.asarray(m.tri_verts), process=True)
    if max_edge_mm is not None:
        # Open3D's distance queries (surface metrics, symmetry checks) lose ~0.1 mm on slivers
        # 160 mm long and 0.3 mm wide (the profile's bore): split the long edges
        v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=max_edge_mm)
        mesh = trimesh.Trimesh(v, f, process=True)
    lo, hi = mesh.bounds
    mesh.apply_translation(-(lo + hi) / 2.0)  # BOP: origin at the bounding-box centre
    return mesh


def diameter_mm(mesh: trimesh.Trimesh) -> float:
    v = mesh.convex_hull.vertices
    d2 = ((v[:, None, :] - v[None, :, :]) ** 2).sum(-1)
    return float(np.sqrt(d2.max()))


def check_symmetry(mesh: trimesh.Trimesh, T: np.ndarray, name: str, tolerance_mm: float = 0.05) -> None:
    """A declared symmetry must map the surface onto itself (within 0.05 mm, or the tolerance a
    declared near-symmetry allows)."""
    pts = trimesh.sample.sample_surface_even(mesh, 3000, seed=0)[0]
    moved = pts @ T[:3, :3].T + T[:3, 3]
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(mesh.vertices, dtype=o3d.core.float32),
        o3d.core.Tensor(mesh.faces, dtype=o3d.core.uint32),
    )
    dist = scene.compute_distance(o3d.core.Tensor(moved, dtype=o3d.core.float32)).numpy()
    if dist.max() > tolerance_mm:
        raise SystemExit(f"{name}: declared symmetry does not hold (max {dist.max():.3f} mm)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[2] / "models")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    info = {}
    for name, (obj_id, build, symmetries) in OBJECTS.items():
        solid = build()
        mesh = to_trimesh(solid, MAX_EDGE_MM.get(name))
        box_mm = np.asarray(solid.bounding_box(), float)
        shift = -(box_mm[:3] + box_mm[3:]) / 2  # to_trimesh's centring: axes move with the mesh

        lo, hi = mesh.bounds
        sym = []
        for axis, angle in symmetries:
            T = rot_about_axis_mm(np.asarray(axis), angle)
            check_symmetry(mesh, T, name)
            sym.append([round(float(x), 9) for x in T.flatten()])
        declared, tolerance = CONTINUOUS.get(name, ([], 0.0))
        continuous = [(a, tuple(round(float(x), 4) for x in np.asarray(o) + shift)) for a, o in declared]
        for axis, offset in continuous:
            for angle in (0.4, 1.3, 2.9, 4.4):
                T = rot_about_axis_mm(np.asarray(axis), angle)
                T[:3, 3] = np.asarray(offset) - T[:3, :3] @ np.asarray(offset)
                check_symmetry(mesh, T, name, tolerance)
        path = args.out / f"{name}.ply"
        path.write_bytes(trimesh.exchange.ply.export_ply(mesh, encoding="binary"))
        info[name] = {
            "obj_id": obj_id,
            "file": path.name,
            "diameter": round(diameter_mm(mesh), 4),
            "min_x": round(float(lo[0]), 4),
            "min_y": round(float(lo[1]), 4),
            "min_z": round(float(lo[2]), 4),
            "size_x": round(float(hi[0] - lo[0]), 4),
            "size_y": round(float(hi[1] - lo[1]), 4),
            "size_z": round(float(hi[2] - lo[2]), 4),
            "symmetries_discrete": sym,
            "symmetries_continuous": [{"axis": list(a), "offset": list(o)} for a, o in continuous],
        }
        print(
            f"{name}: {len(mesh.vertices)} vertices, {len(mesh.faces)} faces, "
            f"diameter {info[name]['diameter']:.1f} mm, watertight={mesh.is_watertight}"
        )
    (args.out / "models_info.json").write_text(json.dumps(info, indent=2) + "\n")


if __name__ == "__main__":
    main()
