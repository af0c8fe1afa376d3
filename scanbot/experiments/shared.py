"""What an experiment's trials share, so that it is computed once: the trials of one seed whose
variants differ only downstream of a stage share that stage's output.

Each stage is a pure function of its inputs and of the scenario sections it reads, so its output
is keyed by a digest of exactly those:

- the scan and the reconstruction (``upstream_key``): the scan sections (seed, objects, camera,
  noise, encoders, trajectory, ...), the calibration, segmentation and reconstruction sections,
  and the hand-eye transform the variant was calibrated to;
- each estimator's entries (single, multi and its fusions; ``estimator_key``): the upstream
  key, that estimator's own spec, the estimation section (but the executor settings, which
  change no result), the fusion specs and which strategies run.

A sweep over a PPF parameter thus scans and reconstructs each seed once, runs PCA and LINE-2D
once, and PPF once per value; a sweep over the encoders' latency shares nothing. The trials of
one upstream key run as one task (``trial_groups``), in memory: a scan is hundreds of MB of
images, which an experiment does not keep.
"""

from __future__ import annotations

from scanbot.config.scenario import SCAN_SECTIONS
from scanbot.io import digest

UPSTREAM_SECTIONS = (*SCAN_SECTIONS, "calibration", "segmentation", "reconstruction")
# how the estimation is executed, not what it computes (tested: the results are the same)
EXECUTION_KEYS = ("processes", "workers")
STAGE_FORMAT = 1  # bump when a stage's output changes for the same inputs


def upstream_key(task: dict) -> str:
    """The key of a trial's scan and reconstruction."""
    scenario = task["scenario"]
    handeye = task.get("handeye") or {}
    return digest(
        {
            "format": STAGE_FORMAT,
            "sections": {k: scenario[k] for k in UPSTREAM_SECTIONS},
            "handeye": handeye.get("fingerprint"),
            "T_tool_cam": handeye.get("T_tool_cam"),
        }
    )


def estimator_key(task: dict, name: str) -> str:
    """The key of one estimator's entries in a trial (single, multi, its fusions)."""
    scenario = task["scenario"]
    estimation = {k: v for k, v in scenario["estimation"].items() if k not in EXECUTION_KEYS}
    return digest(
        {
            "upstream": upstream_key(task),
            "estimator": name,
            "spec": scenario["estimators"][name],
            "estimation": estimation,
            "fusion_specs": scenario["fusion"],
            "fusion": task.get("fusion"),
        }
    )


def trial_groups(tasks: list[dict]) -> list[list[dict]]:
    """The tasks grouped by their upstream key, in the order each group first appears; a
    group's tasks keep their order."""
    groups: dict[str, list[dict]] = {}
    for task in tasks:
        groups.setdefault(upstream_key(task), []).append(task)
    return list(groups.values())
