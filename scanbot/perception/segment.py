"""Object segmentation by pixel colour, as the paper does it (its objects contrast with the
background): HSV thresholds from the scenario, or an automatic default."""

from __future__ import annotations

import cv2
import numpy as np

from scanbot.config import SegmentationSpec

MIN_OTSU_CONTRAST = 40  # V levels between the two Otsu classes; below it the frame shows no object


def segment_object(rgb: np.ndarray, depth_m: np.ndarray, spec: SegmentationSpec) -> np.ndarray:
    """Boolean mask (H, W) of the object: the largest connected component of object colour (the
    scan aims at the object; table and floor are dark), restricted to pixels with depth. Depth
    holes split the object at steps and edges, so components are taken on colour alone."""
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    if spec.hsv_low is not None:
        colour = cv2.inRange(hsv, np.array(spec.hsv_low, np.uint8), np.array(spec.hsv_high, np.uint8)) > 0
    else:
        value = hsv[..., 2]
        threshold, _ = cv2.threshold(value, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
        bright = value > threshold
        if not bright.any() or bright.all():
            return np.zeros(value.shape, bool)
        if float(value[bright].mean()) - float(value[~bright].mean()) < MIN_OTSU_CONTRAST:
            return np.zeros(value.shape, bool)
        colour = bright
        if spec.grow_fraction > 0:
            # Otsu splits a lit top face from its shaded sides (a box's sides, V near 135, lie
            # nearer the table's 100 than the top's 255): grow from the bright pixels into those
            # above a low threshold, a fraction of the way from the table to the object
            table, lit = float(np.median(value[~bright])), float(np.median(value[bright]))
            colour = value > table + spec.grow_fraction * (lit - table)
    mask = cv2.morphologyEx(colour.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    # Shading lines at steps (a socket ring, a valve body) split one object into several bright
    # pieces: join pieces a few pixels apart before choosing, then keep only object-coloured pixels.
    joined = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (9, 9)))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(joined, connectivity=8)
    if n <= 1:
        return np.zeros(mask.shape, bool)
    areas = stats[1:, cv2.CC_STAT_AREA].copy()
    if spec.hsv_low is None and spec.grow_fraction > 0:  # grown components count only if seeded
        seeded = np.bincount(labels[bright & (joined > 0)], minlength=n)[1:] > 0
        areas[~seeded] = 0
    largest = 1 + int(np.argmax(areas))
    if areas[largest - 1] < spec.min_pixels:
        return np.zeros(mask.shape, bool)
    return (labels == largest) & (mask > 0) & (depth_m > 0)


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 1.0
