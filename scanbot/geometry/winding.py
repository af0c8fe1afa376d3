"""Faces wound inward, found and turned outward.

A mesh exported from CAD or assembled from parts (a camera housing of 68 patches) often has some
patches wound one way and some the other. Their normals point into the part, and every consumer
of normals suffers: ICP's correspondences need the observed normal and the model's to agree
(60 degrees), so 20 % of a RealSense housing's observed points found no partner at the true pose,
and a turned pose won by fitness. ``mesh.volume < 0`` catches a whole mesh inside out, not this.

Each face is tested by ray parity: a point just off the face on its normal's side is outside the
solid when a ray from it crosses the surface an even number of times (parity needs no
consistent winding). Five fixed directions vote, so a ray through a hole or along an edge is
outvoted. Faces are not turned one by one (a sliver near another face can mislead its vote):
the mesh is split into patches of faces whose shared edges run opposite ways (consistently
wound), and a patch is turned when faces holding most of its area vote inward.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from scanbot.lazy import lazy_module

o3d = lazy_module("open3d")

# fixed, irregular directions: no two parallel, none along an axis (meshes are axis-aligned)
RAY_DIRECTIONS = np.array(
    [
        [0.5377, 0.1834, -0.8229],
        [-0.3102, 0.8911, 0.3312],
        [0.7071, -0.6053, 0.3654],
        [-0.8660, -0.2418, -0.4378],
        [0.1157, -0.4322, 0.8943],
    ]
)
RAY_DIRECTIONS /= np.linalg.norm(RAY_DIRECTIONS, axis=1, keepdims=True)
OFFSET_FRACTION = 1e-4  # of the bounding box's diagonal: off the face, inside any wall


def inward_votes(mesh: trimesh.Trimesh) -> np.ndarray:
    """Per face, True when most rays from just off its front side find that point inside."""
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
        o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)),
    )
    offset = OFFSET_FRACTION * float(np.linalg.norm(mesh.extents))
    start = mesh.triangles_center + offset * mesh.face_normals
    rays = np.concatenate([np.hstack([start, np.broadcast_to(d, start.shape)]) for d in RAY_DIRECTIONS])
    hits = scene.count_intersections(o3d.core.Tensor(rays.astype(np.float32))).numpy()
    inside = hits.reshape(len(RAY_DIRECTIONS), len(start)) % 2 == 1
    return inside.sum(axis=0) > len(RAY_DIRECTIONS) // 2


def wound_patches(faces: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Per face, the label of its patch: faces joined across edges that exactly two faces share,
    run opposite ways in them. Vertices at the same position count as one (an STL repeats them)."""
    _, vertex_id = np.unique(vertices, axis=0, return_inverse=True)
    f = vertex_id.reshape(-1)[faces]
    directed = np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1).reshape(-1, 2)
    face_of = np.repeat(np.arange(len(f)), 3)
    key = np.sort(directed, axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    k = key[order]
    same = np.all(k[1:] == k[:-1], axis=1)
    run = np.cumsum(np.concatenate([[True], ~same])) - 1  # the run of equal edges each belongs to
    pair = np.nonzero(same)[0]
    pair = pair[np.bincount(run)[run[pair]] == 2]  # edges of exactly two faces
    a, b = order[pair], order[pair + 1]
    consistent = directed[a, 0] != directed[b, 0]  # the shared edge runs opposite ways
    fa, fb = face_of[a][consistent], face_of[b][consistent]
    graph = coo_matrix((np.ones(len(fa)), (fa, fb)), shape=(len(f), len(f)))
    return connected_components(graph, directed=False)[1]


def orient_outward(mesh: trimesh.Trimesh) -> tuple[int, float]:
    """Turn the mesh's inward-wound patches outward, in place. Returns the faces turned and
    their share of the surface area."""
    inward = inward_votes(mesh)
    if not inward.any():
        return 0, 0.0
    label = wound_patches(np.asarray(mesh.faces), np.asarray(mesh.vertices))
    area = mesh.area_faces
    n = int(label.max()) + 1
    turn = (np.bincount(label, area * inward, n) > np.bincount(label, area, n) / 2)[label]
    if not turn.any():
        return 0, 0.0
    faces = np.array(mesh.faces)
    faces[turn] = faces[turn][:, ::-1]
    mesh.faces = faces
    return int(turn.sum()), float(area[turn].sum() / area.sum())
