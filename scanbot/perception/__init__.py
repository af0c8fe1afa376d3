"""Perception: object segmentation, trimmed ICP, multi-view reconstruction."""
