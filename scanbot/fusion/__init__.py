"""Fusion of per-view pose estimates: SE(3) means (means.py) and strategies (ransac.py)."""
