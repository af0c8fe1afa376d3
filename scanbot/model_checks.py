"""What the catalogue check says about a mesh beyond its size (docs/models.md): a size off by a
round factor (a unit, or a URDF / MJCF ``<mesh scale>`` the file lost), holes and separate parts,
declared symmetries the mesh only approximates, and a truncated STL.

A declared symmetry that moves the surface by up to ``SYMMETRY_EXACT`` of the diameter is taken
as exact; up to the entry's ``symmetry_tolerance`` (default ``SYMMETRY_TOLERANCE``) it is
accepted with a warning that gives the measured deviation (a faceted can, a low-poly lemon: the
real object is symmetric, the mesh only nearly); beyond it, it is refused as wrong.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import trimesh

from scanbot.lazy import import_open3d

SYMMETRY_EXACT = 0.01  # of the diameter
SYMMETRY_TOLERANCE = 0.05  # of the diameter; a models_info.json entry's "symmetry_tolerance" overrides
# the factors a wrong unit or a lost <mesh scale> leaves, and what each usually is
ROUND_FACTORS = (
    (1000.0, "in metres"),
    (100.0, "in decimetres, or scaled by a lost <mesh scale> of 100"),
    (10.0, "in centimetres, or scaled by a lost <mesh scale> of 10"),
    (25.4, "in inches"),
    (0.1, "scaled by 10 too much (a <mesh scale> of 10 applied twice?)"),
    (0.001, "in micrometres"),
)


def scale_hint(seen_mm: float, plausible, said_mm: float | None = None) -> str:
    """Which round factor brings a mesh's diameter ``seen_mm`` to a table-top size (to
    ``said_mm`` when models_info.json states one), named with its likely cause; "" if none."""
    for factor, cause in ROUND_FACTORS:
        scaled = seen_mm * factor
        if plausible(scaled) and (said_mm is None or abs(scaled - said_mm) <= 0.01 * said_mm):
            return (
                f" The mesh looks {cause}: times {factor:g} it is {scaled:.4g} mm across. A URDF or MJCF "
                f'that uses it may say <mesh scale="{1 / factor:g} ..."> or the reverse, which the file itself '
                f"does not carry: scale the file (scanbot add-model MESH --scale {factor:g})"
            )
    return ""


def mesh_defects(mesh: trimesh.Trimesh) -> str:
    """How a mesh is not one closed surface ("24 open edges, 2 separate parts"), or "". Vertices
    at one position count as one (texture seams split them in OBJ files)."""
    mesh = mesh.copy()
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    open_edges = len(trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1))
    parts = int(mesh.body_count)
    found = []
    if open_edges:
        found.append(f"{open_edges} open edges (holes in its surface)")
    if parts > 1:
        found.append(f"{parts} separate parts")
    return ", ".join(found)


def defect_cost() -> str:
    return (
        "the surface metrics (MSSD, ADD-S) sample a surface that is not closed, and the free-space "
        "check and the reconstruction's completeness see through the holes; close it "
        "(trimesh.repair.fill_holes, or export the CAD body as a solid)"
    )


class SurfaceDistance:
    """How far a rigid motion moves surface samples of a mesh off its surface (mm): the scene of
    triangles is built once for all the motions tried."""

    def __init__(self, mesh_mm: trimesh.Trimesh, samples: int = 300) -> None:
        o3d = import_open3d()  # only here: the catalogue is otherwise light to import

        self._o3d = o3d
        self.points = np.asarray(trimesh.sample.sample_surface(mesh_mm, samples, seed=0)[0])
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(
            o3d.core.Tensor(np.asarray(mesh_mm.vertices), dtype=o3d.core.float32),
            o3d.core.Tensor(np.asarray(mesh_mm.faces), dtype=o3d.core.uint32),
        )

    def moved(self, T: np.ndarray) -> float:
        """The largest distance (mm) T (translation in mm) moves a sample off the surface."""
        moved = self.points @ T[:3, :3].T + T[:3, 3]
        return float(
            self.scene.compute_distance(self._o3d.core.Tensor(moved, dtype=self._o3d.core.float32))
            .numpy()
            .max()
        )


def symmetry_deviations(
    mesh_mm: trimesh.Trimesh, transforms: list[tuple[str, np.ndarray]], samples: int = 300
):
    """For each (label, T_obj_obj' with translation in mm), the largest distance (mm) by which
    it moves surface samples off the surface."""
    surface = SurfaceDistance(mesh_mm, samples)
    return [(label, surface.moved(T)) for label, T in transforms]


def continuous_samples(axis: np.ndarray, offset_mm: np.ndarray) -> list[tuple[float, np.ndarray]]:
    """Rotations about a continuous symmetry's axis at a few angles, as T (translation in mm)."""
    out = []
    for angle in (0.7, 2.1, 4.0):
        R = trimesh.transformations.rotation_matrix(angle, axis)[:3, :3]
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, offset_mm - R @ offset_mm
        out.append((angle, T))
    return out


def truncated_stl(path: Path) -> str | None:
    """Why a binary STL is shorter than its header says, or None."""
    if path.suffix.lower() != ".stl":
        return None
    data = path.read_bytes()
    if data[:5].lower() == b"solid" and b"facet" in data[:512]:  # ASCII
        return None if b"endsolid" in data[-512:] else "the ASCII STL has no 'endsolid'"
    if len(data) < 84:
        return f"{len(data)} bytes, shorter than a binary STL header (84)"
    (count,) = struct.unpack("<I", data[80:84])
    expected = 84 + 50 * count
    if len(data) < expected:
        return f"the header promises {count} triangles ({expected} bytes), the file has {len(data)} bytes"
    return None
