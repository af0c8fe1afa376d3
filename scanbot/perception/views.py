"""Views: what one scan frame gives the estimators, computed once and shared by all of them.

A view holds the frame's rgb, depth, intrinsics and the *believed* camera pose T_base_cam
(FK of the encoder readings composed with the hand-eye transform, or the pose a BOP scene
states), and, computed on first use,
the segmented object cloud with normals in the base frame: exactly the cloud the reconstruction
fuses for that frame.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from scanbot.config import ReconstructionSpec, SegmentationSpec
from scanbot.geometry.camera import Intrinsics
from scanbot.models import get_model
from scanbot.perception.depth_segment import for_target
from scanbot.perception.freespace import FreeSpace
from scanbot.perception.reconstruct import segment_and_backproject
from scanbot.sim.scan import Frame, believed_T_base_cam


@dataclass
class ObjectCloud:
    """A segmented object cloud in the base frame: one view's, or the reconstruction's."""

    points_base: np.ndarray  # (N, 3) metres
    normals_base: np.ndarray  # (N, 3) unit, outward
    frames: list[int] = field(default_factory=list)  # the scan frames it comes from
    free_space: FreeSpace | None = None  # what those frames' depth images saw, for scoring poses


def target_diameter_m(scan) -> float:
    return get_model(scan.target["model"], scan.models_dir).diameter_m


class View:
    """One frame as the estimators see it; ``cloud`` is None when the segmentation is empty."""

    def __init__(
        self,
        frame: Frame,
        *,
        intrinsics: Intrinsics,
        T_tool_cam: np.ndarray,
        segmentation: SegmentationSpec,
        reconstruction: ReconstructionSpec,
    ) -> None:
        self.index = frame.index
        self.time_s = frame.time_s
        self.rgb = frame.rgb
        self.depth_m = frame.depth_m
        self.truth_mask = frame.truth_mask if segmentation.method == "truth" else None
        self.intrinsics = intrinsics
        self.T_base_cam = believed_T_base_cam(frame, T_tool_cam)
        self._segmentation = segmentation
        self._reconstruction = reconstruction

    @cached_property
    def cloud(self) -> ObjectCloud | None:
        return self._segmented[1]

    @property
    def mask(self) -> np.ndarray | None:
        """The segmentation of the object (segmentation.method, after erosion), or None when empty."""
        return self._segmented[0]

    def segmentation(self):
        """segment_and_backproject's result for this view (mask, T_base_cam, raw points, the
        filtered open3d cloud, the mask before erosion), or None: what the reconstruction fuses
        for the frame. Shared: copy the cloud before changing it."""
        return self._segmented[2]

    @cached_property
    def _segmented(self) -> tuple[np.ndarray | None, ObjectCloud | None, tuple | None]:
        seen = segment_and_backproject(
            self.rgb,
            self.depth_m,
            self.T_base_cam,
            intr=self.intrinsics,
            spec=self._reconstruction,
            segmentation=self._segmentation,
            truth_mask=self.truth_mask,
        )
        if seen is None:
            return None, None, None
        pcd = seen[3]
        free = FreeSpace.of_images([self.depth_m], [self.T_base_cam], self.intrinsics.K)
        return seen[0], ObjectCloud(np.asarray(pcd.points), np.asarray(pcd.normals), [self.index], free), seen


class ViewSource:
    """Views of a scan's frames. Views of ``keep`` (the keyframes, which several estimators and
    strategies share) are built once and kept; others are built on demand and not held, so a
    pass over 140 frames does not hold 140 images. Frames come from ``load`` (a scan's
    load_frame), or are fed while the scan is being captured (``feed``)."""

    def __init__(
        self,
        *,
        intrinsics: Intrinsics,
        T_tool_cam: np.ndarray,
        segmentation: SegmentationSpec,
        reconstruction: ReconstructionSpec,
        keep: set[int],
        load: Callable[[int], Frame] | None = None,
        loaded: dict[int, Frame] | None = None,
    ) -> None:
        self._args = {
            "intrinsics": intrinsics,
            "T_tool_cam": T_tool_cam,
            "segmentation": segmentation,
            "reconstruction": reconstruction,
        }
        self.load = load
        self._fed = dict(loaded or {})
        self._keep = set(keep)
        self._views: dict[int, View] = {}
        self._lock = threading.RLock()  # estimators on other threads share the kept views

    @classmethod
    def of_scan(cls, scan, *, loaded: dict[int, Frame] | None = None, **kwargs) -> ViewSource:
        """Views of the scan's frames; the segmentation knows its target's size (for_target)."""
        kwargs["segmentation"] = for_target(kwargs["segmentation"], target_diameter_m(scan))
        return cls(
            intrinsics=scan.intrinsics,
            keep=set(scan.keyframes),
            load=scan.load_frame,
            loaded=loaded,
            **kwargs,
        )

    def same_views(self, *, intrinsics, T_tool_cam, segmentation, reconstruction) -> bool:
        """Whether these views are what a reconstruction with these settings would segment."""
        a = self._args
        return (
            a["intrinsics"] == intrinsics
            and np.array_equal(a["T_tool_cam"], T_tool_cam)
            and a["segmentation"] == segmentation
            and a["reconstruction"] == reconstruction
        )

    def settings(self) -> dict:
        """What another ViewSource needs to build the same views from the same frames (fed)."""
        return {**self._args, "keep": set(self._keep)}

    def keeps(self, index: int) -> bool:
        return index in self._keep

    def frame(self, index: int) -> Frame:
        """The frame of view ``index``, fed or loaded (a fed frame stays fed)."""
        with self._lock:
            frame = self._fed.get(index)
        return self._loaded(index) if frame is None else frame

    def _loaded(self, index: int) -> Frame:
        if self.load is None:
            raise KeyError(f"frame {index} was neither fed nor can be loaded")
        return self.load(index)

    def feed(self, frame: Frame) -> None:
        """A frame captured just now, before its scan exists as a whole."""
        with self._lock:
            self._fed[frame.index] = frame

    def view(self, index: int) -> View:
        if index in self._keep:
            with self._lock:
                if index not in self._views:
                    self._views[index] = self._make(index)
                return self._views[index]
        return self._make(index)

    def _make(self, index: int) -> View:
        with self._lock:  # a fed frame that is not kept is used once, then released
            frame = self._fed.get(index) if index in self._keep else self._fed.pop(index, None)
        return View(self._loaded(index) if frame is None else frame, **self._args)
