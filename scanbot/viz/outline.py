"""A model's outline as a camera sees it: its silhouette edges (between a face turned toward the
camera and one turned away) and its sharp feature edges, projected into the image. Drawn over the
camera's image in the recording, so that an estimate and the object it claims can be compared at
a glance."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from scanbot.geometry.se3 import inv_T, transform_points

FEATURE_ANGLE_RAD = np.radians(35.0)


@dataclass(frozen=True)
class EdgeModel:
    """A mesh's edges with their two faces, in the model frame (metres)."""

    vertices: np.ndarray  # (V, 3)
    edges: np.ndarray  # (E, 2) vertex indices
    faces_of_edge: np.ndarray  # (E, 2) face indices
    face_normals: np.ndarray  # (F, 3)
    face_centres: np.ndarray  # (F, 3)
    sharp: np.ndarray  # (E,) bool: a feature edge, drawn from every side

    @classmethod
    def of(cls, mesh: trimesh.Trimesh) -> EdgeModel:
        return cls(
            np.asarray(mesh.vertices),
            np.asarray(mesh.face_adjacency_edges),
            np.asarray(mesh.face_adjacency),
            np.asarray(mesh.face_normals),
            np.asarray(mesh.triangles_center),
            np.asarray(mesh.face_adjacency_angles) > FEATURE_ANGLE_RAD,
        )


def outline_px(model: EdgeModel, T_cam_obj: np.ndarray, K: np.ndarray) -> np.ndarray:
    """The model's visible outline seen from a camera: 2D segments, shape (S, 2, 2) pixels, for
    the model at T_cam_obj (camera frame, OpenCV axes). Segments behind the camera are left out."""
    eye_obj = inv_T(T_cam_obj)[:3, 3]  # the camera centre in the model frame
    facing = ((eye_obj - model.face_centres) * model.face_normals).sum(1) > 0
    f0, f1 = facing[model.faces_of_edge[:, 0]], facing[model.faces_of_edge[:, 1]]
    keep = (f0 != f1) | (model.sharp & (f0 | f1))
    pts = transform_points(T_cam_obj, model.vertices[model.edges[keep].ravel()]).reshape(-1, 2, 3)
    ahead = (pts[:, :, 2] > 1e-3).all(axis=1)
    pts = pts[ahead]
    uvw = pts @ K.T
    return uvw[:, :, :2] / uvw[:, :, 2:3]
