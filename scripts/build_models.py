"""Generate the four textureless test objects (shaped like the paper's Fig. 5) and models_info.json.

    python scripts/build_models.py [--out models]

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
}


def to_trimesh(solid: mf.Manifold) -> trimesh.Trimesh:
    m = solid.to_mesh()
    mesh = trimesh.Trimesh(np.asarray(m.vert_properties)[:, :3], np.asarray(m.tri_verts), process=True)
    lo, hi = mesh.bounds
    mesh.apply_translation(-(lo + hi) / 2.0)  # BOP: origin at the bounding-box centre
    return mesh


def diameter_mm(mesh: trimesh.Trimesh) -> float:
    v = mesh.convex_hull.vertices
    d2 = ((v[:, None, :] - v[None, :, :]) ** 2).sum(-1)
    return float(np.sqrt(d2.max()))


def check_symmetry(mesh: trimesh.Trimesh, T: np.ndarray, name: str) -> None:
    """A declared symmetry must map the surface onto itself (within 0.05 mm)."""
    pts = trimesh.sample.sample_surface_even(mesh, 3000, seed=0)[0]
    moved = pts @ T[:3, :3].T + T[:3, 3]
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(mesh.vertices, dtype=o3d.core.float32),
        o3d.core.Tensor(mesh.faces, dtype=o3d.core.uint32),
    )
    dist = scene.compute_distance(o3d.core.Tensor(moved, dtype=o3d.core.float32)).numpy()
    if dist.max() > 0.05:
        raise SystemExit(f"{name}: declared symmetry does not hold (max {dist.max():.3f} mm)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent.parent / "models")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    info = {}
    for name, (obj_id, build, symmetries) in OBJECTS.items():
        mesh = to_trimesh(build())
        lo, hi = mesh.bounds
        sym = []
        for axis, angle in symmetries:
            T = rot_about_axis_mm(np.asarray(axis), angle)
            check_symmetry(mesh, T, name)
            sym.append([round(float(x), 9) for x in T.flatten()])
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
            "symmetries_continuous": [],
        }
        print(
            f"{name}: {len(mesh.vertices)} vertices, {len(mesh.faces)} faces, "
            f"diameter {info[name]['diameter']:.1f} mm, watertight={mesh.is_watertight}"
        )
    (args.out / "models_info.json").write_text(json.dumps(info, indent=2) + "\n")


if __name__ == "__main__":
    main()
