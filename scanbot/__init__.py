"""scanbot: simulated eye-in-hand scans and multi-view object pose estimation."""

__version__ = "0.1.0"
