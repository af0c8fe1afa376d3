"""Object catalogue: meshes in models/ described by models_info.json (BOP format).

BOP stores meshes and every length in millimetres; this module converts to metres at load time, so
the rest of scanbot sees metres only. An entry may name its mesh with ``file`` (STL, OBJ or PLY,
relative to the catalogue folder); without it the mesh is ``<name>.ply``. A BOP dataset's models/
is a catalogue too: its models_info.json is keyed by obj_id, and object N is named obj_NNNNNN
after its mesh.

The catalogue protects its users: ``check_models`` runs when a command starts, before any work,
and answers every classic mistake clearly (a mesh or models_info.json in metres, a truncated
file, fields that disagree with the mesh). An entry is parsed only when it is used, so a broken
entry never blocks another model; a missing diameter or extent is computed from the mesh; an
inside-out mesh, or patches of faces wound inward, are turned right with a warning. The model
frame is the user's: any origin works.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial.distance import pdist

from scanbot.errors import ModelError, ScanbotWarning
from scanbot.geometry.symmetry import symmetry_transforms
from scanbot.geometry.winding import orient_outward
from scanbot.model_checks import (
    SYMMETRY_EXACT,
    SYMMETRY_TOLERANCE,
    continuous_samples,
    defect_cost,
    mesh_defects,
    scale_hint,
    symmetry_deviations,
    truncated_stl,
)

MM_TO_M = 1e-3
MESH_SUFFIXES = (".ply", ".stl", ".obj")
PLAUSIBLE_DIAMETER_MM = (5.0, 1000.0)  # a table-top object
AGREEMENT = 0.01  # models_info.json and the mesh agree within 1 %
EXTENT_FIELDS = ("min_x", "min_y", "min_z", "size_x", "size_y", "size_z")


# how a mesh file becomes the mesh scanbot uses; a change here must change what caches built
# from it are keyed by. 2: inward-wound patches turned outward (scanbot.geometry.winding), and
# a mesh that is not one closed surface sampled where it can be seen from outside
MESH_READING = "scanbot-mesh/2"


def models_dir() -> Path:
    """The catalogue folder: $SCANBOT_MODELS_DIR, else the repository's models/."""
    env = os.environ.get("SCANBOT_MODELS_DIR")
    return Path(env) if env else Path(__file__).resolve().parent.parent / "models"


@dataclass(frozen=True)
class ModelInfo:
    """One catalogue entry, in metres. Symmetries map the model frame onto itself:
    ``symmetries_discrete`` holds T_obj_obj', shape (K, 4, 4); ``symmetries_continuous`` holds
    (axis, offset_m) pairs."""

    name: str
    obj_id: int
    mesh_path: Path
    diameter_m: float
    min_m: tuple[float, float, float]
    size_m: tuple[float, float, float]
    symmetries_discrete: tuple[np.ndarray, ...]
    symmetries_continuous: tuple[tuple[np.ndarray, np.ndarray], ...]
    # how far (x the diameter) a declared symmetry may move the mesh's surface (model_checks)
    symmetry_tolerance: float = SYMMETRY_TOLERANCE

    @property
    def centre_m(self) -> np.ndarray:
        """The bounding-box centre in the model frame (where scans aim; BOP's model origin)."""
        return np.asarray(self.min_m) + 0.5 * np.asarray(self.size_m)

    def symmetries(self) -> list[np.ndarray]:
        """Every symmetry transform T_obj_obj' (identity first), continuous ones discretized as
        the BOP toolkit does."""
        return symmetry_transforms(self.symmetries_discrete, self.symmetries_continuous)

    def file_hash(self) -> str:
        """SHA-256 of the mesh file and of how scanbot reads it (MESH_READING): the key for
        caches built from this model."""
        h = hashlib.sha256(f"{MESH_READING}\n".encode())
        h.update(self.mesh_path.read_bytes())
        return h.hexdigest()


def _read_info(directory: Path) -> tuple[dict, Path]:
    info_path = directory / "models_info.json"
    if not info_path.is_file():
        raise ModelError(
            f"{info_path} is missing: run 'python scripts/setup/build_models.py' or point "
            "SCANBOT_MODELS_DIR at a folder holding models_info.json"
        )
    try:
        raw = json.loads(info_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ModelError(f"{info_path} is not valid JSON ({exc})") from None
    if not isinstance(raw, dict):
        raise ModelError(f"{info_path} must map model names to BOP entries")
    if raw and all(isinstance(k, str) and k.isdigit() for k in raw):
        raw = {bop_model_name(int(k)): _bop_entry(int(k), e) for k, e in raw.items()}
    return raw, info_path


def bop_model_name(obj_id: int) -> str:
    """The name of object ``obj_id`` of a BOP dataset's models/ (its mesh's file name)."""
    return f"obj_{obj_id:06d}"


def _bop_entry(obj_id: int, entry) -> dict:
    """A BOP dataset's models_info.json is keyed by obj_id, its meshes are obj_NNNNNN.ply."""
    if not isinstance(entry, dict):
        return entry  # refused by _parse_entry, naming the entry
    return {"file": f"{bop_model_name(obj_id)}.ply", **entry, "obj_id": obj_id}


def model_names(directory: Path | None = None) -> list[str]:
    """The catalogue's model names (entries are not parsed)."""
    return sorted(_read_info(Path(directory) if directory is not None else models_dir())[0])


def load_catalog(directory: Path | None = None) -> dict[str, ModelInfo]:
    """Every entry of models_info.json of ``directory`` (default: models_dir()) as ModelInfo."""
    return {name: get_model(name, directory) for name in model_names(directory)}


def get_model(name: str, directory: Path | None = None) -> ModelInfo:
    """One catalogue entry by name; unknown names list the known ones. Only this entry is
    parsed: a broken entry elsewhere in models_info.json does not matter here."""
    directory = Path(directory) if directory is not None else models_dir()
    raw, info_path = _read_info(directory)
    if name not in raw:
        raise ModelError(
            f"unknown object model '{name}': known models are {', '.join(sorted(raw))} "
            f"(add a mesh and an entry to {info_path})"
        )
    return _parse_entry(name, raw[name], directory, info_path, list(raw).index(name) + 1)


def _number(entry: dict, key: str, where: str) -> float | None:
    if key not in entry:
        return None
    value = entry[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise ModelError(f"{where}: '{key}' must be a finite number in mm, got {value!r}")
    return float(value)


def _parse_entry(name: str, entry: dict, directory: Path, info_path: Path, position: int) -> ModelInfo:
    where = f"{info_path} entry '{name}'"
    if not isinstance(entry, dict):
        raise ModelError(f"{where} must be a mapping of BOP fields")
    mesh_path = directory / entry.get("file", f"{name}.ply")
    if mesh_path.suffix.lower() not in MESH_SUFFIXES:
        raise ModelError(f"{where}: mesh '{mesh_path.name}' must be one of {', '.join(MESH_SUFFIXES)}")
    values = {k: _number(entry, k, where) for k in ("diameter", *EXTENT_FIELDS)}
    missing = [k for k, v in values.items() if v is None]
    if missing:  # computed from the mesh, as BOP's calc_model_info does
        mesh = load_mesh_file(mesh_path)
        measured = _measure_mm(mesh)
        for k in missing:
            values[k] = measured[k]
        warnings.warn(
            f"{where} has no {', '.join(missing)}: computed from the mesh "
            f"({', '.join(f'{k} {measured[k]:.1f} mm' for k in missing)}); add them to models_info.json",
            ScanbotWarning,
            stacklevel=3,
        )
    try:
        discrete = tuple(_sym_matrix(s) for s in entry.get("symmetries_discrete", []))
        continuous = tuple(
            (
                np.asarray(s["axis"], float) / np.linalg.norm(s["axis"]),
                np.asarray(s["offset"], float) * MM_TO_M,
            )
            for s in entry.get("symmetries_continuous", [])
        )
    except (KeyError, ValueError, TypeError) as exc:
        raise ModelError(
            f"{where}: symmetries must be flattened 4x4 matrices (mm) and {{axis, offset}} maps ({exc})"
        ) from None
    tolerance = _number(entry, "symmetry_tolerance", where)
    return ModelInfo(
        symmetry_tolerance=SYMMETRY_TOLERANCE if tolerance is None else tolerance,
        name=name,
        obj_id=int(entry.get("obj_id", position)),
        mesh_path=mesh_path,
        diameter_m=values["diameter"] * MM_TO_M,
        min_m=tuple(values[k] * MM_TO_M for k in ("min_x", "min_y", "min_z")),
        size_m=tuple(values[k] * MM_TO_M for k in ("size_x", "size_y", "size_z")),
        symmetries_discrete=discrete,
        symmetries_continuous=continuous,
    )


def _sym_matrix(flat: list) -> np.ndarray:
    T = np.asarray(flat, dtype=float).reshape(4, 4)
    T[:3, 3] *= MM_TO_M
    return T


def diameter(vertices: np.ndarray) -> float:
    """The largest distance between two vertices (over the convex hull: the same value)."""
    points = np.asarray(vertices, float)
    if len(points) > 50:
        try:
            points = trimesh.convex.convex_hull(points).vertices
        except Exception:  # noqa: BLE001 - a degenerate (flat) point set: all points it is
            pass
    return float(pdist(points).max()) if len(points) > 1 else 0.0


def _measure_mm(mesh_mm: trimesh.Trimesh) -> dict[str, float]:
    lo, hi = mesh_mm.bounds
    return {
        "diameter": diameter(mesh_mm.vertices),
        **dict(zip(("min_x", "min_y", "min_z"), map(float, lo), strict=True)),
        **dict(zip(("size_x", "size_y", "size_z"), map(float, hi - lo), strict=True)),
    }


# ---------------------------------------------------------------------------------------------
# Meshes


def load_mesh(info: ModelInfo) -> trimesh.Trimesh:
    """The model's triangle mesh in metres, in the model frame."""
    mesh = load_mesh_file(info.mesh_path).copy()
    mesh.apply_scale(MM_TO_M)
    return mesh


def load_mesh_file(path: Path) -> trimesh.Trimesh:
    """A mesh file as written (mm), read once per file version; an inside-out mesh is turned
    right (``check_models`` says so)."""
    return _load(path)[0]


def _load(path: Path) -> tuple[trimesh.Trimesh, bool, tuple[int, float]]:
    path = Path(path)
    return _load_mesh_cached(str(path), path.stat().st_mtime_ns if path.exists() else 0)


@lru_cache(maxsize=32)
def _load_mesh_cached(path: str, _mtime_ns: int) -> tuple[trimesh.Trimesh, bool, tuple[int, float]]:
    """The mesh, whether it was inside out, and the faces of inward-wound patches turned
    outward (count, share of the area; scanbot.geometry.winding)."""
    p = Path(path)
    if not p.is_file():
        raise ModelError(f"mesh file {p} is missing: restore it or fix 'file' in models_info.json")
    truncated = truncated_stl(p)
    if truncated:
        raise ModelError(f"mesh file {p} cannot be read (truncated?): {truncated}; export it again")
    try:
        mesh = trimesh.load_mesh(p, process=False)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise ModelError(
            f"mesh file {p} cannot be read (truncated?) ({type(exc).__name__}: {exc}); export it again as STL, OBJ or PLY"
        ) from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ModelError(
            f"mesh file {p} holds no triangles (truncated, or a point cloud?); export it again as a triangle mesh"
        )
    if not np.all(np.isfinite(mesh.vertices)):
        raise ModelError(f"mesh file {p} has non-finite vertices; export it again")
    inside_out = bool(mesh.volume < 0)  # faces wound clockwise seen from outside: normals point inward
    if inside_out:
        mesh.invert()
    return mesh, inside_out, orient_outward(mesh)


# ---------------------------------------------------------------------------------------------
# The check every command runs before any work


def _plausible(diameter_mm: float) -> bool:
    lo, hi = PLAUSIBLE_DIAMETER_MM
    return lo <= diameter_mm <= hi


def check_models(names: list[str], directory: Path | None = None) -> None:
    """Check the named models before any work: each mesh loads and agrees with its
    models_info.json entry within 1 % (diameter and extents), and is table-top sized. Raises
    ModelError naming the likely mistake (units, above all); warns of a mesh turned right."""
    for name in dict.fromkeys(names):
        info = get_model(name, directory)
        mesh_mm, inside_out, (turned, share) = _load(info.mesh_path)
        if inside_out:
            warnings.warn(
                f"mesh file {info.mesh_path} is inside out (its faces wind clockwise seen from outside, so "
                "its normals point inward): scanbot turned it right; fix the file's winding to silence this",
                ScanbotWarning,
                stacklevel=2,
            )
        if turned:
            warnings.warn(
                f"mesh file {info.mesh_path} has {turned} of {len(mesh_mm.faces)} faces ({share:.1%} of its "
                "surface) wound inward, their normals pointing into the part: scanbot turned them outward; "
                f"'scanbot add-model' writes the mesh turned right",
                ScanbotWarning,
                stacklevel=2,
            )
        measured = _measure_mm(mesh_mm)
        said = info.diameter_m / MM_TO_M
        seen = measured["diameter"]
        lo, hi = PLAUSIBLE_DIAMETER_MM
        where = str(info.mesh_path.parent / "models_info.json")
        if abs(said - seen) > AGREEMENT * max(said, seen):
            if _plausible(seen) and not _plausible(said):
                raise ModelError(
                    f"{where} says {name} is {said:.4g} mm across, the mesh is {seen:.4g} mm: "
                    "models_info.json must be in mm (BOP units)"
                )
            hint = scale_hint(seen, _plausible, said)
            if hint or (_plausible(said) and not _plausible(seen)):
                raise ModelError(
                    f"the mesh of {name} ({info.mesh_path.name}) is {seen:.4g} mm across, {where} says "
                    f"{said:.4g} mm: the mesh must be in mm.{hint}"
                )
            raise ModelError(
                f"{where} says {name} is {said:.4g} mm across, the mesh is {seen:.4g} mm: fix 'diameter' "
                "(BOP: the largest distance between two vertices, in mm)"
            )
        if not _plausible(seen):
            raise ModelError(
                f"{name} is {seen:.4g} mm across (mesh and models_info.json agree): a table-top object "
                f"is {lo:g}-{hi:g} mm, and BOP models are in mm.{scale_hint(seen, _plausible)}"
            )
        defects = mesh_defects(mesh_mm)
        if defects:
            warnings.warn(
                f"the mesh of {name} ({info.mesh_path.name}) has {defects}: {defect_cost()}",
                ScanbotWarning,
                stacklevel=2,
            )
        stated = dict(zip(EXTENT_FIELDS, [v / MM_TO_M for v in (*info.min_m, *info.size_m)], strict=True))
        for key in EXTENT_FIELDS:
            if abs(stated[key] - measured[key]) > AGREEMENT * seen:
                raise ModelError(
                    f"{where}: '{key}' of {name} is {stated[key]:.4g} mm, the mesh's is {measured[key]:.4g} mm: "
                    "fix it (BOP: the mesh's bounding box, in mm)"
                )
        _check_symmetries(info, mesh_mm, where)


def _check_symmetries(info: ModelInfo, mesh_mm: trimesh.Trimesh, where: str) -> None:
    """Each declared symmetry maps the surface onto itself: within 1 % of the diameter it is
    exact; within the entry's ``symmetry_tolerance`` accepted with a warning (a coarse mesh of a
    symmetric object); beyond, refused (scanbot.model_checks)."""
    checks = [(f"symmetries_discrete[{i}]", S.copy()) for i, S in enumerate(info.symmetries_discrete)]
    for S in (S for _, S in checks):
        S[:3, 3] /= MM_TO_M  # the mesh is in mm
    for i, (axis, offset) in enumerate(info.symmetries_continuous):
        for angle, T in continuous_samples(axis, offset / MM_TO_M):
            checks.append((f"symmetries_continuous[{i}] (at {np.degrees(angle):.0f} deg)", T))
    diameter_mm = info.diameter_m / MM_TO_M
    worst: dict[str, float] = {}
    for label, moved_mm in symmetry_deviations(mesh_mm, checks, samples=200):
        key = label.split(" (")[0]
        worst[key] = max(worst.get(key, 0.0), moved_mm)
    for label, moved_mm in worst.items():
        share = moved_mm / diameter_mm
        if share > info.symmetry_tolerance:
            raise ModelError(
                f"{where}: {label} of {info.name} moves its surface up to {moved_mm:.3g} mm off itself "
                f"({100 * share:.1f} % of the diameter, beyond the {100 * info.symmetry_tolerance:g} % a coarse mesh "
                "may miss by): fix it (T_obj_obj' in mm, about the model's own origin), or raise the entry's "
                "'symmetry_tolerance' if the mesh is that coarse"
            )
        if share > SYMMETRY_EXACT:
            warnings.warn(
                f"{where}: {label} of {info.name} moves its faceted surface up to {moved_mm:.3g} mm off itself "
                f"({100 * share:.1f} % of the diameter): accepted as declared (the metrics use it); a finer mesh "
                "would silence this",
                ScanbotWarning,
                stacklevel=3,
            )
