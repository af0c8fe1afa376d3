"""The calibration stage: the hand-eye transform for a scenario, computed once per calibration
fingerprint and reused from the run directory or the user cache (like the LINE-2D templates)."""

from __future__ import annotations

import os
import time
from pathlib import Path

from scanbot.calibration import HandEyeResult, calibrate, load_handeye, write_handeye
from scanbot.config import Scenario
from scanbot.io import cache_dir
from scanbot.progress import shown_path, status
from scanbot.viz.rerun_log import RerunLog
from scanbot.viz.stage_log import log_calibration


def user_cache_path(fingerprint: str) -> Path:
    return cache_dir() / "handeye" / f"{fingerprint}.json"


def run_calibration(
    scenario: Scenario, *, method: str | None = None, rlog: RerunLog | None = None
) -> HandEyeResult:
    """Simulate the board views and solve AX = XB (every method; the scenario's, or ``method``,
    is the result)."""
    result = calibrate(scenario, method=method)
    if rlog:
        log_calibration(rlog, scenario.calibration.board, scenario.camera, result)
    return result


def ensure_handeye(scenario: Scenario, path: Path, *, relative_to: Path) -> tuple[dict, str]:
    """The calibration for this scenario at ``path`` (a run's calibration/handeye.json): the one
    there when its fingerprint matches, else the user cache's, else computed; ``path`` and the
    cache hold it afterwards. Returns (data, source), the source naming ``path`` relative to
    ``relative_to`` (the --out folder), never a machine path."""
    fingerprint = scenario.calibration_fingerprint()
    shown = os.path.relpath(path, relative_to)
    here = load_handeye(path)
    if here is not None and here.get("fingerprint") == fingerprint:
        status(f"hand-eye calibration: reused from {path}")
        return here, f"{shown} (reused)"
    cached_path = user_cache_path(fingerprint)
    cached = load_handeye(cached_path)
    if cached is not None and cached.get("fingerprint") == fingerprint:
        status(f"hand-eye calibration: reused from {shown_path(cached_path)}")
        write_handeye(cached, path)
        return cached, f"{shown} (from the user cache)"
    board = scenario.calibration
    status(f"hand-eye calibration: computing ({board.poses} simulated views of the ChArUco board)")
    t0 = time.perf_counter()
    data = run_calibration(scenario).to_dict()
    write_handeye(data, cached_path)
    write_handeye(data, path)
    status(f"hand-eye calibration: computed in {time.perf_counter() - t0:.1f} s -> {path}")
    return data, f"{shown} (computed)"
