"""Object catalogue: meshes in models/ described by models_info.json (BOP format).

BOP stores meshes and every length in millimetres; this module converts to metres at load time, so
the rest of scanbot sees metres only. An entry may name its mesh with ``file`` (STL, OBJ or PLY,
relative to the catalogue folder); without it the mesh is ``<name>.ply``.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import trimesh

from scanbot.errors import ModelError
from scanbot.geometry.symmetry import symmetry_transforms

MM_TO_M = 1e-3
MESH_SUFFIXES = (".ply", ".stl", ".obj")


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

    def symmetries(self) -> list[np.ndarray]:
        """Every symmetry transform T_obj_obj' (identity first), continuous ones sampled."""
        return symmetry_transforms(self.symmetries_discrete, self.symmetries_continuous)

    def file_hash(self) -> str:
        """SHA-256 of the mesh file: the key for caches built from this model."""
        return hashlib.sha256(self.mesh_path.read_bytes()).hexdigest()


def load_catalog(directory: Path | None = None) -> dict[str, ModelInfo]:
    """Read models_info.json of ``directory`` (default: models_dir()) into ModelInfo entries."""
    directory = Path(directory) if directory is not None else models_dir()
    info_path = directory / "models_info.json"
    if not info_path.is_file():
        raise ModelError(
            f"{info_path} is missing: run 'python scripts/build_models.py' or point "
            "SCANBOT_MODELS_DIR at a folder holding models_info.json"
        )
    try:
        raw = json.loads(info_path.read_text())
    except json.JSONDecodeError as exc:
        raise ModelError(f"{info_path} is not valid JSON ({exc})") from None
    if not isinstance(raw, dict):
        raise ModelError(f"{info_path} must map model names to BOP entries")
    return {name: _parse_entry(name, entry, directory, info_path) for name, entry in raw.items()}


def _parse_entry(name: str, entry: dict, directory: Path, info_path: Path) -> ModelInfo:
    where = f"{info_path} entry '{name}'"
    if not isinstance(entry, dict):
        raise ModelError(f"{where} must be a mapping of BOP fields")
    required = ("diameter", "min_x", "min_y", "min_z", "size_x", "size_y", "size_z")
    missing = [k for k in required if k not in entry]
    if missing:
        raise ModelError(f"{where} lacks {', '.join(missing)} (BOP models_info fields, in mm)")
    mesh_path = directory / entry.get("file", f"{name}.ply")
    if mesh_path.suffix.lower() not in MESH_SUFFIXES:
        raise ModelError(f"{where}: mesh '{mesh_path.name}' must be one of {', '.join(MESH_SUFFIXES)}")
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
    return ModelInfo(
        name=name,
        obj_id=int(entry.get("obj_id", 0)),
        mesh_path=mesh_path,
        diameter_m=float(entry["diameter"]) * MM_TO_M,
        min_m=tuple(float(entry[k]) * MM_TO_M for k in ("min_x", "min_y", "min_z")),
        size_m=tuple(float(entry[k]) * MM_TO_M for k in ("size_x", "size_y", "size_z")),
        symmetries_discrete=discrete,
        symmetries_continuous=continuous,
    )


def _sym_matrix(flat: list) -> np.ndarray:
    T = np.asarray(flat, dtype=float).reshape(4, 4)
    T[:3, 3] *= MM_TO_M
    return T


def get_model(name: str, directory: Path | None = None) -> ModelInfo:
    """Look a model up by name; unknown names list the known ones."""
    catalog = load_catalog(directory)
    if name not in catalog:
        raise ModelError(
            f"unknown object model '{name}': known models are {', '.join(sorted(catalog))} "
            f"(add a mesh and an entry to {Path(directory or models_dir()) / 'models_info.json'})"
        )
    return catalog[name]


def load_mesh(info: ModelInfo) -> trimesh.Trimesh:
    """The model's triangle mesh in metres, in the model frame."""
    return _load_mesh_cached(
        str(info.mesh_path), info.mesh_path.stat().st_mtime_ns if info.mesh_path.exists() else 0
    ).copy()


@lru_cache(maxsize=16)
def _load_mesh_cached(path: str, _mtime_ns: int) -> trimesh.Trimesh:
    p = Path(path)
    if not p.is_file():
        raise ModelError(f"mesh file {p} is missing: restore it or fix 'file' in models_info.json")
    try:
        mesh = trimesh.load_mesh(p, process=False)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise ModelError(
            f"mesh file {p} cannot be read ({exc}); export it again as STL, OBJ or PLY"
        ) from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ModelError(f"mesh file {p} holds no triangles; export it again as a triangle mesh")
    mesh.apply_scale(MM_TO_M)
    return mesh
