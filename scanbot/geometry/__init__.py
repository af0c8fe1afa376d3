"""Rigid-body geometry (SE(3), SO(3)) and the pinhole camera model."""
