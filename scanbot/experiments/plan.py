"""Planning an experiment: sweeps over any scenario key, the trials of every variant, their
result files, and the experiment folder (its fingerprint guards resumes)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from scanbot.config import Scenario, parse_value, with_setting
from scanbot.errors import ConfigError, OutputError
from scanbot.io import digest, read_json, write_json

EXPERIMENT_FORMAT = "scanbot-experiment/1"


@dataclass(frozen=True)
class Sweep:
    key: str
    values: tuple[Any, ...]


def parse_sweep(text: str, scenario: Scenario) -> Sweep:
    """``KEY=V1,V2,...``: KEY any dotted setting (as ``--set`` takes it, estimator and fusion
    parameters included), values YAML scalars or [..] lists."""
    if "=" not in text:
        raise ConfigError(f"--sweep '{text}' must look like KEY=V1,V2 (e.g. encoders.latency_s=0,0.01,0.02)")
    key, _, raw = text.partition("=")
    key = key.strip()
    values, depth, token = [], 0, ""
    for ch in raw + ",":  # split on commas outside brackets
        if ch == "," and depth == 0:
            if token.strip():
                values.append(parse_value(token))
            token = ""
            continue
        depth += ch == "["
        depth -= ch == "]"
        token += ch
    if not values:
        raise ConfigError(f"--sweep '{text}' gives no values")
    for value in values:  # the key and every value are checked before any trial runs
        with_setting(scenario, key, value, source=f"--sweep {key}={value}")
    return Sweep(key, tuple(values))


def plan_tasks(
    scenarios: list[Scenario],
    trials: int,
    sweep: Sweep | None,
    estimators: list[str],
    fusion: list[str] | None = None,
) -> tuple[list[dict], dict]:
    """The trials to run and the experiment's configuration (its fingerprint guards resumes)."""
    variants = []
    for base in scenarios:
        if sweep is None:
            variants.append((base, base.name, None))
        else:
            for value in sweep.values:
                variants.append(
                    (with_setting(base, sweep.key, value), f"{base.name}@{sweep.key}={value}", value)
                )
    tasks = []
    for scenario, label, value in variants:
        for k in range(trials):
            seed = scenario.seed + k  # independent noise, encoder and vibration streams per trial
            tasks.append(
                {
                    "scenario": scenario.replace(seed=seed).to_dict(),
                    "scenario_name": scenario.name,
                    "label": label,
                    "sweep_value": value,
                    "trial": k,
                    "seed": seed,
                    "estimators": list(estimators),
                    "fusion": None if fusion is None else list(fusion),
                }
            )
    config = {
        "format": EXPERIMENT_FORMAT,
        "trials": trials,
        "estimators": list(estimators),
        "fusion": None if fusion is None else list(fusion),
        "sweep": None if sweep is None else {"key": sweep.key, "values": list(sweep.values)},
        "scenarios": [s.to_dict() for s in scenarios],
    }
    config["fingerprint"] = digest(config, default=str)
    return tasks, config


def safe_label(label: str) -> str:
    return "".join(c if c.isalnum() or c in "-_.=@" else "_" for c in label)


def trial_path(out_dir: Path, task: dict) -> Path:
    return out_dir / "trials" / safe_label(task["label"]) / f"trial_{task['trial']:04d}.json"


def prepare_output(out_dir: Path, config: dict) -> None:
    """Refuse a directory holding a different experiment; resume one with the same config."""
    meta = out_dir / "experiment.json"
    if meta.is_file():
        existing = (read_json(meta) or {}).get("fingerprint")
        if existing != config["fingerprint"]:
            raise OutputError(
                f"--out {out_dir} holds a different experiment (fingerprint {existing}, this one is "
                f"{config['fingerprint']}): choose another --out, or rerun with the same scenarios, trials, "
                "sweep and estimators to resume it"
            )
        return
    if out_dir.exists() and (not out_dir.is_dir() or any(out_dir.iterdir())):
        raise OutputError(
            f"--out {out_dir} is not empty and holds no experiment.json: choose a new directory"
        )
    write_json(meta, config)
