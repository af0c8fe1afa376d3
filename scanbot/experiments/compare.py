"""``scanbot compare``: repeated trials per scenario (and sweep value), resumable; writes trials/,
summary.csv, table.md and the figures."""

from __future__ import annotations

from pathlib import Path

from scanbot.config import Scenario, scenario_from_dict
from scanbot.errors import ScanbotError
from scanbot.estimators import parse_estimator_list
from scanbot.experiments import report
from scanbot.experiments.bop import add_external, judge_external, read_external
from scanbot.experiments.plan import parse_sweep, plan_tasks, prepare_output, safe_label
from scanbot.experiments.runner import reuse_line, run_tasks
from scanbot.experiments.statistics import summarize
from scanbot.io import write_json, write_text
from scanbot.models import check_models
from scanbot.progress import status
from scanbot.scenario_models import check_clutter, scenario_models
from scanbot.stages.calibrate import ensure_handeye
from scanbot.stages.given import check_clutter_drops


def run_compare(
    scenarios: list[Scenario],
    out_dir: Path,
    *,
    trials: int,
    workers: int = 2,
    executor: str = "local",
    sweep: str | None = None,
    estimators: list[str] | None = None,
    progress: bool = True,
    fusion: list[str] | None = None,
    bop_results: list[Path] | None = None,
    bop_dataset: Path | None = None,
    share: bool = True,
) -> tuple[list[dict], str]:
    """Returns the summary rows and the markdown table. ``bop_results``: external methods' BOP19
    CSVs on ``bop_dataset`` (this experiment's ``export-bop``), added as rows (scanbot.experiments.bop).
    ``share``: trials of one seed share the stages their variants have in common
    (scanbot.experiments.shared); off, every trial computes everything (the same results)."""
    if trials < 1:
        raise ScanbotError(f"--trials must be at least 1, got {trials}")
    if workers < 1:
        raise ScanbotError(f"--workers must be at least 1, got {workers}")
    if executor not in ("local", "ray"):
        raise ScanbotError(f"--executor must be 'local' or 'ray', got '{executor}'")
    names = list(estimators or scenarios[0].estimation.estimators)
    parse_estimator_list(",".join(names))
    parsed = parse_sweep(sweep, scenarios[0]) if sweep else None
    tasks, config = plan_tasks(scenarios, trials, parsed, names, fusion)
    trial_scenarios = [scenario_from_dict(task["scenario"]) for task in tasks]
    variants = {task["label"]: s for task, s in zip(tasks, trial_scenarios, strict=True)}
    for s in variants.values():  # before any work: every variant's models and clutter settings
        check_clutter(s)
    check_models([m for s in variants.values() for m in scenario_models(s)])
    for s in trial_scenarios:  # and the clutter's drops of every trial
        check_clutter_drops(s)
    if bool(bop_results) != (bop_dataset is not None):
        raise ScanbotError(
            "--bop-results and --bop-dataset go together: the CSVs, and the `scanbot export-bop` of this "
            "experiment they were made on"
        )
    external = read_external(bop_results, bop_dataset, config, names) if bop_results else {}
    out_dir = Path(out_dir)
    prepare_output(out_dir, config)
    handeyes: dict[str, dict] = {}
    for task in tasks:  # one calibration per variant, as on a real robot, cached on disk
        if task["label"] not in handeyes:
            base = scenario_from_dict({**task["scenario"], "seed": task["scenario"]["seed"] - task["trial"]})
            path = out_dir / "calibration" / safe_label(task["label"]) / "handeye.json"
            handeyes[task["label"]], _ = ensure_handeye(base, path, relative_to=out_dir)
        task["handeye"] = handeyes[task["label"]]
    results, reuse = run_tasks(
        tasks, out_dir, workers=workers, executor=executor, progress=progress, share=share
    )
    write_json(out_dir / "experiment.json", {**config, "last_run": {"stages": reuse}})
    status(reuse_line(reuse))
    if external:
        add_external(results, judge_external(external, bop_dataset, tasks), out_dir)
    rows = summarize(results)
    report.write_csv(rows, out_dir / "summary.csv")
    table = report.table_markdown(rows)
    failures = [r for r in results if r["failed"]]
    if failures:
        table += f"\n{len(failures)} trial(s) failed:\n" + "\n".join(
            f"- {r['label']} trial {r['trial']} (seed {r['seed']}): {r['error']}" for r in failures
        )
    write_text(out_dir / "table.md", table + "\n")
    report.plot_histograms(rows, out_dir)
    if parsed:
        report.plot_sweep(rows, parsed.key, out_dir)
    return rows, table
