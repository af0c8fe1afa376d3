"""Where each 3D view of a recording looks from, and where its labels go so that none covers
another.

The views' eyes are pinhole cameras like the Rerun viewer's own 3D eye: a vertical field of
view of 55 degrees (re_view_spatial's ``Eye::DEFAULT_FOV_Y``), looking from ``position`` at
``target`` with world +z up. Label sizes are judged in the pixels of a 3D view of the stored
layout on a 1920 x 1080 window (about 440 px high); the layout scales with the window, so what
does not collide there does not collide on a window of other size but the same shape.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FOV_Y_RAD = np.deg2rad(55.0)
VIEW_HEIGHT_PX = 440.0
LABEL_HEIGHT_PX = 18.0  # the viewer's label: one line of 12 px text on a padded background
CHAR_WIDTH_PX = 7.0
LABEL_PAD_PX = 10.0
UP = np.array([0.0, 0.0, 1.0])

# the estimator tabs look at the object from above and from the robot's side, as the scan's
# cameras do; the scene view from the side of the arm's plane (the arm stands between the
# robot's base and the object, along +x), so that base, arm, cameras and object spread across
OBJECT_VIEW_DIRECTION = np.array([-1.0, -1.0, 0.9])
SCENE_VIEW_DIRECTION = np.array([0.35, -1.0, 0.6])
OBJECT_FILL = 0.6  # the object's bounding sphere spans this share of the view's height
ARM_REACH_M = 0.55  # the UR5's shoulder and elbow rise about this far above its base on a scan


@dataclass(frozen=True)
class Eye:
    """A 3D view's eye (base frame, metres)."""

    position: np.ndarray
    target: np.ndarray

    @property
    def _basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        forward = self.target - self.position
        forward = forward / np.linalg.norm(forward)
        right = np.cross(forward, UP)
        right = right / np.linalg.norm(right)
        return right, np.cross(right, forward), forward

    def project_px(self, points_base: np.ndarray) -> np.ndarray:
        """(n, 2) pixel offsets from the view's centre, x right and y up; (n, 3) points in front."""
        right, up, forward = self._basis
        rel = np.atleast_2d(points_base) - self.position
        depth = rel @ forward
        focal_px = VIEW_HEIGHT_PX / 2 / np.tan(FOV_Y_RAD / 2)
        return focal_px * np.stack([rel @ right, rel @ up], axis=1) / depth[:, None]

    def metres_per_px(self, point_base: np.ndarray) -> float:
        _, _, forward = self._basis
        depth = float((np.asarray(point_base) - self.position) @ forward)
        return depth * 2 * np.tan(FOV_Y_RAD / 2) / VIEW_HEIGHT_PX


def looking_at(target: np.ndarray, direction: np.ndarray, radius_m: float, fill: float) -> Eye:
    """The eye along ``direction`` from ``target`` at the distance where a sphere of
    ``radius_m`` spans ``fill`` of the view's height."""
    distance = radius_m / (fill * np.tan(FOV_Y_RAD / 2))
    unit = direction / np.linalg.norm(direction)
    return Eye(position=np.asarray(target, float) + distance * unit, target=np.asarray(target, float))


@dataclass(frozen=True)
class Framing:
    """What a recording's 3D views are framed on: the object (its centre, base frame, and
    diameter), the scan's camera positions and, with a robot, its base at the origin."""

    centre_base: np.ndarray
    diameter_m: float
    cameras_base: np.ndarray
    has_robot: bool

    @classmethod
    def of(cls, scan, info, reconstruction=None) -> Framing:
        """Framed on the true pose; for a scan without ground truth (a recording) on what the
        ``reconstruction`` (scanbot.perception.reconstruct.Reconstruction) found: its points'
        centroid and its refined cameras."""
        T = scan.T_base_obj_gt
        if T is None:
            if reconstruction is None:
                raise ValueError("a scan without ground truth is framed on its reconstruction")
            return cls(
                centre_base=np.asarray(reconstruction.points_base, float).mean(0),
                diameter_m=float(info.diameter_m),
                cameras_base=np.array([s.T_base_cam_refined[:3, 3] for s in reconstruction.steps]).reshape(
                    -1, 3
                ),
                has_robot=scan.has_robot,
            )
        return cls(
            centre_base=T[:3, :3] @ info.centre_m + T[:3, 3],
            diameter_m=float(info.diameter_m),
            cameras_base=np.array([np.asarray(f["T_base_cam_gt"])[:3, 3] for f in scan.frames]),
            has_robot=scan.has_robot,
        )

    @property
    def object_eye(self) -> Eye:
        """The estimator tabs: the object fills most of the view."""
        return looking_at(self.centre_base, OBJECT_VIEW_DIRECTION, self.diameter_m / 2, OBJECT_FILL)

    @property
    def scene_eye(self) -> Eye:
        """The scene view: the robot's base and arm, every camera position and the object."""
        points = [self.centre_base[None], self.cameras_base]
        if self.has_robot:
            points.append(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, ARM_REACH_M]]))
        points = np.concatenate(points)
        lo, hi = points.min(0), points.max(0)
        return looking_at((lo + hi) / 2, SCENE_VIEW_DIRECTION, float(np.linalg.norm(hi - lo)) / 2, 0.85)


def label_box_px(text: str) -> np.ndarray:
    """A label's width and height on screen."""
    return np.array([CHAR_WIDTH_PX * len(text) + LABEL_PAD_PX, LABEL_HEIGHT_PX])


def overlaps(a_px: np.ndarray, a_text: str, b_px: np.ndarray, b_text: str) -> bool:
    """Whether two labels, centred on their anchors' pixels, cover each other."""
    reach = (label_box_px(a_text) + label_box_px(b_text)) / 2
    return bool(np.all(np.abs(np.asarray(a_px) - np.asarray(b_px)) < reach))


def place_labels(
    eye: Eye,
    anchors_base: list[np.ndarray],
    texts: list[str],
    *,
    taken: list[tuple[np.ndarray, str]] = (),
) -> list[np.ndarray]:
    """Each label's anchor at its point, or raised (world +z) just enough that it covers
    neither a label placed before it nor one of ``taken`` (anchor, text)."""
    placed = [(np.asarray(a, float), t) for a, t in taken]
    out = []
    for anchor, text in zip(anchors_base, texts, strict=True):
        spot = np.asarray(anchor, float)
        step = UP * eye.metres_per_px(spot) * (LABEL_HEIGHT_PX + 2)
        for _ in range(100):
            px = eye.project_px(spot)[0]
            if not any(overlaps(px, text, eye.project_px(p)[0], t) for p, t in placed):
                break
            spot = spot + step
        placed.append((spot, text))
        out.append(spot)
    return out
