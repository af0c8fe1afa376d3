"""A scan made earlier against the scenario a command was given: the scan sections (seed,
objects, camera, noise, encoders, trajectory, ...) must agree, or the results would be reported
under a scenario and seed the scan was not made with. The user may instead let the scan's own
settings win: the scenario then takes them, and its name and seed, from the scan."""

from __future__ import annotations

from typing import Any

from scanbot.config.loading import scenario_from_dict
from scanbot.config.scenario import SCAN_SECTIONS, Scenario
from scanbot.errors import ConfigError

SHOWN_DIFFERENCES = 6  # named in the message; the rest are counted
FLAG = "--use-scan-settings"


def differences(ours: Any, theirs: Any, prefix: str = "") -> list[tuple[str, Any, Any]]:
    """Every leaf where two plain trees differ, as (dotted key, ours, theirs); lists of the same
    length are compared item by item (``objects[0].model``), anything else whole."""
    if isinstance(ours, dict) and isinstance(theirs, dict):
        out = []
        for key in [*ours, *(k for k in theirs if k not in ours)]:
            sub = f"{prefix}.{key}" if prefix else str(key)
            out += differences(ours.get(key, "(absent)"), theirs.get(key, "(absent)"), sub)
        return out
    if isinstance(ours, list) and isinstance(theirs, list) and len(ours) == len(theirs):
        return [
            d
            for i, (a, b) in enumerate(zip(ours, theirs, strict=True))
            for d in differences(a, b, f"{prefix}[{i}]")
        ]
    return [] if ours == theirs else [(prefix, ours, theirs)]


def scan_differences(scenario: Scenario, scan_config: dict) -> list[tuple[str, Any, Any]]:
    """Where the scenario's scan sections differ from those a scan was made with (its
    scan.json ``config``): (dotted key, the scenario's value, the scan's)."""
    ours = scenario.to_dict()
    # a scan made before the clutter section (or its bin keys) existed had the defaults
    theirs = {**scan_config, "clutter": {**Scenario().to_dict()["clutter"], **scan_config.get("clutter", {})}}
    return differences({k: ours[k] for k in SCAN_SECTIONS}, {k: theirs.get(k) for k in SCAN_SECTIONS})


def with_scan_settings(scenario: Scenario, scan_meta: dict) -> Scenario:
    """The scenario with the scan sections, the name and the seed of the scan's own scenario
    (scan.json's ``config``); what the pipeline does after the scan stays the scenario's."""
    data = scenario.to_dict()
    config = scan_meta["config"]
    data.update({k: config[k] for k in SCAN_SECTIONS if k in config})
    data["name"] = scan_meta.get("scenario", config.get("name", scenario.name))
    return scenario_from_dict(data, source=f"the scan's settings ({FLAG})")


def scenario_for_scan(scenario: Scenario, scan_meta: dict, scan_dir, *, use_scan_settings: bool) -> Scenario:
    """The scenario to run a given scanbot scan with: ``scenario`` when the scan was made with
    its scan settings; the scan's own (``with_scan_settings``) when ``use_scan_settings``; else
    a ConfigError naming the differences and both ways out."""
    config = scan_meta.get("config")
    if not isinstance(config, dict):
        raise ConfigError(
            f"--scan {scan_dir}: its scan.json records no settings (written by an older scanbot): "
            "scan it again with this version"
        )
    found = scan_differences(scenario, config)
    if not found:
        return scenario
    if use_scan_settings:
        return with_scan_settings(scenario, scan_meta)
    shown = "; ".join(
        f"{key}: {_short(theirs)} in the scan, {_short(ours)} here"
        for key, ours, theirs in found[:SHOWN_DIFFERENCES]
    )
    more = f"; and {len(found) - SHOWN_DIFFERENCES} more" if len(found) > SHOWN_DIFFERENCES else ""
    made = f"'{scan_meta.get('scenario', '?')}', seed {config.get('seed', '?')}"
    raise ConfigError(
        f"--scan {scan_dir} was made with other scan settings (scenario {made}) than "
        f"'{scenario.name}', seed {scenario.seed}: {shown}{more}. Run that scan's own scenario "
        f"(with --seed {config.get('seed', '?')}), or pass {FLAG} to take the scan's settings, "
        "name and seed (the estimators, fusion, segmentation and reconstruction stay this scenario's)"
    )


def _short(value: Any) -> str:
    text = str(value)
    return text if len(text) <= 40 else text[:37] + "..."
