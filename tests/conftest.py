"""Shared fixtures: a tiny scenario (160x120 images, a handful of frames) and one scan of it."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("CI", "1")  # Rerun sends no analytics
# hermetic: nothing from the user's cache (a table built by other code would hide a bug) and
# nothing left in it; tests that need a cache of their own set SCANBOT_CACHE_DIR themselves
_CACHE = tempfile.mkdtemp(prefix="scanbot-test-cache-")
os.environ["SCANBOT_CACHE_DIR"] = _CACHE
atexit.register(shutil.rmtree, _CACHE, ignore_errors=True)

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

from scanbot.config import Scenario, scenario_from_dict  # noqa: E402

REPO = Path(__file__).resolve().parent.parent

TINY = {
    "name": "tiny",
    "seed": 3,
    "camera": {"width": 160, "height": 120, "fx": 142.575, "fy": 142.575},
    "trajectory": {
        "frames": 6,
        "keyframes": 3,
        "waypoints": 5,
        "duration_s": 1.5,
        "settle_s": 0.1,
        "azimuth_start_deg": 150.0,
        "azimuth_end_deg": 210.0,
    },
}


def tiny_scenario(**overrides: dict) -> Scenario:
    """The tiny scenario with nested overrides, e.g. tiny_scenario(encoders={"latency_s": 0.02})."""
    data = {k: dict(v) if isinstance(v, dict) else v for k, v in TINY.items()}
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            data[key] = {**data[key], **value}
        else:
            data[key] = value
    return scenario_from_dict(data, source="tiny")


@pytest.fixture(scope="session")
def tiny() -> Scenario:
    return tiny_scenario()


@pytest.fixture(scope="session")
def tiny_scan_dir(tmp_path_factory, tiny) -> Path:
    from scanbot.commands import scan

    out = tmp_path_factory.mktemp("scan") / "tiny"
    rrd = out.parent / "tiny.rrd"
    scan(tiny, out, rerun_path=rrd, progress=False)
    return out


@pytest.fixture
def status_lines(monkeypatch):
    """Status lines on (a command run with --quiet in this process restores the switch, but
    be sure) and none said yet in this process, so that a test sees each of them."""
    from scanbot import progress

    monkeypatch.delenv(progress.QUIET_ENV, raising=False)
    monkeypatch.setattr(progress, "_SAID", set())
