"""Evaluation against the simulator's ground truth."""
