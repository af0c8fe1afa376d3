"""``scanbot add-model MESH --name NAME``: a raw mesh (PLY, STL, OBJ, several parts allowed) made
into a catalogue entry: scaled to millimetres (``--scale``), turned so that ``--up`` is +z (the
catalogue's convention: the object stands on the table as the mesh stands on z = 0), its origin
moved to the bounding-box centre, its winding made outward, its symmetries found by testing
rotations about its box axes, written as binary PLY beside an updated models_info.json, with a
preview PNG. Nothing is written when a check fails (docs/models.md)."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from scanbot.errors import ModelError
from scanbot.geometry.winding import orient_outward
from scanbot.io import atomic_path, write_json
from scanbot.model_checks import SYMMETRY_EXACT, SurfaceDistance, defect_cost, mesh_defects, scale_hint
from scanbot.models import MESH_SUFFIXES, PLAUSIBLE_DIAMETER_MM, diameter, models_dir

UP_AXES = ("z", "-z", "y", "-y", "x", "-x")
# the largest cyclic symmetry looked for about each box axis (a gear's teeth)
MAX_FOLD = 120
CONTINUOUS_ANGLES_DEG = (17.0, 61.0, 113.0, 199.0, 271.0)


@dataclass
class Added:
    name: str
    obj_id: int
    mesh_path: Path
    preview_path: Path
    size_mm: tuple[float, float, float]
    diameter_mm: float
    symmetries_discrete: list[list[float]]
    symmetries_continuous: list[dict]
    notes: list[str] = field(default_factory=list)


def _up_rotation(up: str) -> np.ndarray:
    """R such that R @ (the mesh's up axis) = +z."""
    turns = {
        "z": np.eye(3),
        "-z": np.diag([1.0, -1.0, -1.0]),
        "y": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),  # +y -> +z
        "-y": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),
        "x": np.array([[0, 0, -1.0], [0, 1, 0], [1, 0, 0]]),  # +x -> +z
        "-x": np.array([[0, 0, 1.0], [0, 1, 0], [-1, 0, 0]]),
    }
    if up not in turns:
        raise ModelError(f"--up {up!r}: choose one of {', '.join(UP_AXES)} (the mesh's axis that points up)")
    return turns[up]


def load_raw(path: Path) -> trimesh.Trimesh:
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"{path} is not a file: pass a mesh ({', '.join(MESH_SUFFIXES)})")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise ModelError(
            f"{path.name}: scanbot reads {', '.join(MESH_SUFFIXES)}; convert the mesh to one of them"
        )
    try:
        mesh = trimesh.load(path, force="mesh", process=True)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise ModelError(f"{path} cannot be read as a mesh ({type(exc).__name__}: {exc})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ModelError(f"{path} holds no triangles (a point cloud, or an empty file?)")
    # one vertex per position: texture and normal seams split an OBJ's vertices, which would read
    # as open edges
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    mesh.remove_unreferenced_vertices()
    return mesh


def find_symmetries(
    mesh_mm: trimesh.Trimesh, tolerance_mm: float
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The rotations that map the surface onto itself within ``tolerance_mm``, as BOP lists them:
    (every discrete T but the identity, the continuous axes). About each box axis (through the
    origin): continuous when five arbitrary angles all fit; else the largest n up to ``MAX_FOLD``
    whose every turn by k 360/n fits (a gear of 40 teeth: 40; a box: 2). The discrete ones are
    closed under composition (a gear's half turns about x compose with its 40 turns about z)."""
    surface = SurfaceDistance(mesh_mm)
    continuous, generators = [], []
    for axis in np.eye(3):
        if all(surface.moved(_turn(axis, np.radians(a))) <= tolerance_mm for a in CONTINUOUS_ANGLES_DEG):
            continuous.append(axis)
            continue
        for n in range(MAX_FOLD, 1, -1):  # the largest cyclic group that fits
            if all(surface.moved(_turn(axis, 2 * np.pi * k / n)) <= tolerance_mm for k in range(1, n)):
                generators.append(_turn(axis, 2 * np.pi / n))
                break
    group = _closure(generators)
    # a continuous axis absorbs the discrete turns about itself
    kept = [T for T in group if not any(_about(T, a) for a in continuous)]
    return kept, continuous


def _about(T: np.ndarray, axis: np.ndarray) -> bool:
    """Whether T is a turn about ``axis`` (it leaves the axis where it is)."""
    return bool(np.allclose(T[:3, :3] @ axis, axis, atol=1e-6))


def _closure(generators: list[np.ndarray], limit: int = 1000) -> list[np.ndarray]:
    """Every product of the generators but the identity (rotations, rounded to compare)."""
    key = lambda R: tuple(np.round(R, 6).ravel())  # noqa: E731
    found = {key(np.eye(3)): np.eye(3)}
    frontier = [np.eye(3)]
    while frontier and len(found) < limit:
        nxt = []
        for R in frontier:
            for G in generators:
                P = G[:3, :3] @ R
                if key(P) not in found:
                    found[key(P)] = P
                    nxt.append(P)
        frontier = nxt
    out = []
    for k, R in found.items():
        if k != key(np.eye(3)):
            T = np.eye(4)
            T[:3, :3] = R
            out.append(T)
    return out


def _turn(axis: np.ndarray, angle: float) -> np.ndarray:
    return trimesh.transformations.rotation_matrix(angle, axis)


def add_model(
    mesh_path: Path, name: str, *, up: str = "z", scale: float = 1.0, directory: Path | None = None,
    symmetry_tolerance: float = SYMMETRY_EXACT,
    replace: bool = False,
) -> Added:  # fmt: skip
    """Write the catalogue entry ``name`` into ``directory`` (default: the catalogue runs read);
    ``replace``: an entry of that name is replaced (its obj_id kept)."""
    directory = Path(directory) if directory is not None else models_dir()
    if not name or not name.replace("_", "").replace("-", "").isalnum():
        raise ModelError(
            f"--name {name!r}: use letters, digits, '_' and '-' (it names the file and the entry)"
        )
    if not scale > 0:
        raise ModelError(f"--scale {scale}: must be a positive factor (mesh units to millimetres)")
    info_path = directory / "models_info.json"
    try:
        catalogue = json.loads(info_path.read_text()) if info_path.is_file() else {}
    except json.JSONDecodeError as exc:
        raise ModelError(
            f"{info_path} is not valid JSON ({exc}): fix it, or add the model to another --models-dir"
        ) from None
    if not isinstance(catalogue, dict):
        raise ModelError(f"{info_path} must map model names to entries: fix it, or use another --models-dir")
    old = catalogue.get(name)
    mesh = load_raw(mesh_path)
    notes = []
    mesh.apply_scale(scale)
    across = diameter(mesh.vertices)
    lo, hi = PLAUSIBLE_DIAMETER_MM
    if not lo <= across <= hi:
        hint = scale_hint(across, lambda d: lo <= d <= hi)
        raise ModelError(
            f"{Path(mesh_path).name} is {across:.4g} mm across with --scale {scale:g}: a table-top object is "
            f"{lo:g}-{hi:g} mm.{hint or ' Give --scale (mesh units to mm).'}"
        )
    R = _up_rotation(up)
    T = np.eye(4)
    T[:3, :3] = R
    mesh.apply_transform(T)
    mesh.apply_translation(-mesh.bounds.mean(axis=0))  # origin at the bounding-box centre
    if mesh.is_watertight and mesh.volume < 0:
        mesh.invert()
        notes.append("the mesh was inside out (faces wound clockwise): turned right")
    turned, share = orient_outward(mesh)
    if turned:
        notes.append(f"{turned} faces ({share:.1%} of the surface) were wound inward: turned outward")
    defects = mesh_defects(mesh)
    if defects:
        notes.append(f"the mesh has {defects}: {defect_cost()}")
    discrete, continuous = find_symmetries(mesh, symmetry_tolerance * across)
    others = {k: e for k, e in catalogue.items() if k != name}
    obj_id = (
        int(old["obj_id"]) if old else max((int(e.get("obj_id", 0)) for e in others.values()), default=0) + 1
    )
    lo_xyz, hi_xyz = mesh.bounds
    size = hi_xyz - lo_xyz
    entry = {
        "obj_id": obj_id,
        "file": f"{name}.ply",
        "diameter": round(float(across), 4),
        **{f"min_{a}": round(float(v), 4) for a, v in zip("xyz", lo_xyz, strict=True)},
        **{f"size_{a}": round(float(v), 4) for a, v in zip("xyz", size, strict=True)},
        "symmetries_discrete": [np.round(S, 9).ravel().tolist() for S in discrete],
        "symmetries_continuous": [{"axis": a.tolist(), "offset": [0, 0, 0]} for a in continuous],
    }
    out_mesh, preview = directory / f"{name}.ply", directory / f"{name}.png"
    if old is not None and not replace:
        # the same command again: nothing to do when it would write what is there
        same = {**old, "obj_id": obj_id} == entry and out_mesh.is_file()
        if same and out_mesh.read_bytes() == mesh.export(file_type="ply", encoding="binary"):
            return Added(name, obj_id, out_mesh, preview, tuple(map(float, size)), float(across),
                         entry["symmetries_discrete"], entry["symmetries_continuous"],
                         [*notes, f"{info_path} already has this entry, unchanged"])  # fmt: skip
        raise ModelError(
            f"{info_path} already has another entry '{name}': pick another --name, or pass --replace"
        )
    directory.mkdir(parents=True, exist_ok=True)
    if out_mesh.exists() and not (old and old.get("file", f"{name}.ply") == out_mesh.name):
        raise ModelError(f"{out_mesh} exists (a file no entry names): remove it or pick another --name")
    with atomic_path(out_mesh, suffix=".ply") as tmp:
        mesh.export(tmp, file_type="ply", encoding="binary")
    try:
        write_preview(mesh, preview, f"{name}: {size[0]:.0f} x {size[1]:.0f} x {size[2]:.0f} mm")
        write_json(info_path, {**others, name: entry})
    except BaseException:
        if not old:  # a replaced entry's mesh is the new one already: the catalogue still names it
            os.unlink(out_mesh)
            preview.unlink(missing_ok=True)
        raise
    return Added(name, obj_id, out_mesh, preview, tuple(map(float, size)), float(across),
                 entry["symmetries_discrete"], entry["symmetries_continuous"], notes)  # fmt: skip


def write_preview(mesh: trimesh.Trimesh, path: Path, title: str) -> None:
    """Four views of the mesh as it will stand on the table (+z up): front, side, top and one from
    above at an angle, flat-shaded by a light from the camera."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    shown = np.arange(len(mesh.faces))[:: len(mesh.faces) // 40000 + 1]  # a huge mesh: every k-th face
    triangles, normals = mesh.vertices[mesh.faces[shown]], mesh.face_normals[shown]
    fig = plt.figure(figsize=(10, 3.2), dpi=100)
    r = float(np.abs(mesh.bounds).max())
    for k, (elev, azim, label) in enumerate(((0, -90, "front (-y)"), (0, 0, "side (+x)"), (90, -90, "top"),
                                             (30, -60, "as the scan sees it"))):  # fmt: skip
        ax = fig.add_subplot(1, 4, k + 1, projection="3d")
        e, a = np.radians(elev), np.radians(azim)
        towards = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
        shade = 0.25 + 0.75 * np.clip(normals @ towards, 0, 1)
        ax.add_collection3d(Poly3DCollection(triangles, facecolors=np.outer(shade, [0.85, 0.85, 0.8]),
                                             edgecolor="none"))  # fmt: skip
        ax.set_xlim(-r, r), ax.set_ylim(-r, r), ax.set_zlim(-r, r)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=elev, azim=azim)
        ax.set_title(label, fontsize=9)
        ax.set_axis_off()
    fig.suptitle(title, fontsize=10)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, bbox_inches="tight")
    plt.close(fig)
