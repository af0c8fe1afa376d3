"""Specs of the perception stage: colour segmentation and multi-view reconstruction (paper §2.1)."""

from __future__ import annotations

from dataclasses import dataclass

from scanbot.config.schema import SpecError, at_least, non_negative, one_of, param, positive, within


@dataclass(frozen=True)
class SegmentationSpec:
    """Object segmentation (``method``): by colour, with HSV thresholds (OpenCV ranges: H 0-179, S
    and V 0-255) or null for the automatic default (Otsu on V, the largest bright component);
    ``depth``, from geometry (scanbot/perception/depth_segment.py: above the table, split at
    depth steps, the component the camera aims at); or ``truth``, the scan's own instance mask
    of the target (the simulator's or a BOP scene's), to tell segmentation errors from
    estimator errors."""

    method: str = param("colour", one_of("colour", "depth", "truth"))
    table_z_m: float = 0.0  # the table top's height in the base frame (depth)
    depth_table_clearance_m: float = param(0.003, positive)  # this close to the table is table
    depth_max_height_m: float = param(0.5, positive)  # above the table: no part is taller
    depth_step_m: float = param(0.006, positive)  # a jump between neighbours that parts surfaces
    # fragments this close in 3D to the target's join it while it stays within
    # depth_max_extent_m (null: the target model's diameter x 1.1; 0: no joining)
    depth_join_gap_m: float = param(0.012, positive)
    depth_max_extent_m: float | None = param(None, non_negative)
    # a fold of the surface sharper than this parts fragments too, in the last pass (0: never)
    depth_crease_deg: float = param(50.0, within(0, 180))
    hsv_low: tuple[int, int, int] | None = None
    hsv_high: tuple[int, int, int] | None = None
    min_pixels: int = param(50, at_least(1))
    # the automatic default grows the Otsu-bright object into pixels brighter than this fraction
    # of the way from the table's median V to the object's (shaded faces); 0: Otsu's class alone
    grow_fraction: float = param(0.1, within(0, 1))

    def check(self) -> None:
        if (self.hsv_low is None) != (self.hsv_high is None):
            raise SpecError("hsv_low", "and 'segmentation.hsv_high' must be given together (or both null)")
        if self.hsv_low is not None:
            for key, values in (("hsv_low", self.hsv_low), ("hsv_high", self.hsv_high)):
                if not all(0 <= v <= m for v, m in zip(values, (179, 255, 255), strict=True)):
                    raise SpecError(key, f"must lie within H 0..179, S 0..255, V 0..255, got {list(values)}")


@dataclass(frozen=True)
class ReconstructionSpec:
    """Multi-view reconstruction from the keyframes (paper §2.1)."""

    refine: bool = True
    bilateral_diameter_px: int = param(
        7, non_negative
    )  # depth pre-filter (KinectFusion's bilateral); 0 = off
    bilateral_sigma_depth_m: float = param(0.006, positive)
    bilateral_sigma_space_px: float = param(3.5, positive)
    mask_erosion_px: int = param(1, non_negative)
    icp_inlier_ratio: float = param(0.8, within(0.1, 1))
    icp_min_improvement: float = param(
        0.1, within(0, 1, open_hi=True)
    )  # relative RMSE drop to accept a correction
    # a keyframe still this far from the model after ICP is not the object (its segmentation took
    # the table, say): it is left out of the reconstruction
    icp_max_rmse_m: float = param(0.005, positive)
    # motions a keyframe's ICP constrains less than this share of its best-constrained one keep the
    # encoders' pose (a box's slide along an unseen axis; scanbot.perception.icp.constrained_step)
    icp_degenerate_ratio: float = param(0.01, within(0, 1, open_hi=True))
    anchor: str = param("mean", one_of("mean", "first"))  # where the ICP-consistent result sits
    icp_max_iterations: int = param(30, at_least(1))
    voxel_m: float = param(0.0015, positive)
    sor_neighbors: int = param(20, at_least(1))
    sor_std_ratio: float = param(2.0, positive)
    normal_radius_m: float = param(0.006, positive)
    # a fused point stays when this share of the keyframes that see it hold it in their mask
    # (scanbot/perception/consensus.py); null: 0.6 with segmentation.method: depth, whose masks can
    # let a neighbour in, and off for colour and truth
    mask_consensus: float | None = param(None, within(0, 1))
