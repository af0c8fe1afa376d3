"""The ``scanbot`` command: argument parsing only, one call into scanbot.commands per command.

Bad input prints one message naming the cause and the fix, and exits with status 2; nothing
half-written is left behind.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

EXIT_BAD_INPUT = 2


def _scenario_arguments(p: argparse.ArgumentParser, *, seed: bool = True) -> None:
    p.add_argument("scenario", type=Path, help="scenario YAML, e.g. scenes/default.yaml")
    p.add_argument(
        "--set",
        dest="settings",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario key, e.g. --set estimators.ppf.angle_bins=24 (repeatable)",
    )
    if seed:
        p.add_argument("--seed", type=int, default=None, help="override the scenario's seed")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="scanbot", description="Simulated eye-in-hand scans and pose estimation."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    rerun = {"type": Path, "default": None, "metavar": "FILE.rrd", "help": "also write a Rerun recording"}
    all_frames = {
        "action": "store_true",
        "help": "record depth and masks on every frame, not only on the keyframes (a larger file)",
    }

    scan = sub.add_parser("scan", help="simulate the pre-scan and write its frames")
    _scenario_arguments(scan)
    scan.add_argument("--out", type=Path, required=True, help="output directory for the scan")
    scan.add_argument("--rerun", **rerun)
    scan.add_argument("--rerun-all-frames", **all_frames)
    scan.add_argument("--quiet", action="store_true", help="no progress bar")

    cal = sub.add_parser("calibrate", help="hand-eye calibration from a simulated ChArUco board")
    _scenario_arguments(cal)
    cal.add_argument("--out", type=Path, required=True, help="output directory (handeye.json)")
    cal.add_argument(
        "--method", default=None, help="tsai, park, horaud, andreff or daniilidis (default: scenario's)"
    )
    cal.add_argument("--rerun", **rerun)

    rec = sub.add_parser("reconstruct", help="calibrate, scan and fuse the keyframes into one object cloud")
    _scenario_arguments(rec)
    rec.add_argument("--out", type=Path, required=True, help="output directory (reconstruction.ply/.json)")
    scan_help = (
        "an existing scan: a scanbot scan directory or a BOP scene (DATASET/test/000000); default: scan now"
    )
    obj_help = "the target object of a BOP scene (default: its one target in test_targets_bop19.json)"
    rec.add_argument("--scan", type=Path, default=None, help=scan_help)
    rec.add_argument("--obj-id", type=int, default=None, help=obj_help)
    rec.add_argument("--handeye", type=Path, default=None, help="a handeye.json (default: calibrate, cached)")
    rec.add_argument("--rerun", **rerun)
    rec.add_argument("--rerun-all-frames", **all_frames)
    rec.add_argument("--quiet", action="store_true", help="no progress bar")

    run = sub.add_parser(
        "run", help="the main job: calibrate, scan, reconstruct, estimate (single and multi view)"
    )
    _scenario_arguments(run)
    run.add_argument("--out", type=Path, required=True, help="output directory (results.json and the stages)")
    run.add_argument("--scan", type=Path, default=None, help=scan_help)
    run.add_argument("--obj-id", type=int, default=None, help=obj_help)
    run.add_argument(
        "--estimators", default=None, help="comma-separated, e.g. pca,ppf (default: the scenario's)"
    )
    run.add_argument(
        "--fusion",
        default=None,
        help="comma-separated: ransac,mpape,particle,hmm,mhmm, or none (default: all)",
    )
    run.add_argument("--rerun", **rerun)
    run.add_argument("--rerun-all-frames", **all_frames)
    run.add_argument("--quiet", action="store_true", help="no progress bar")

    cmp = sub.add_parser(
        "compare", help="repeated trials: the paper's Table 2 and Fig. 7, ground-truth statistics, sweeps"
    )
    cmp.add_argument("scenarios", type=Path, nargs="+")
    cmp.add_argument("--set", dest="settings", action="append", default=[], metavar="KEY=VALUE",
                     help="override a key in every scenario (repeatable)")  # fmt: skip
    cmp.add_argument("--trials", type=int, required=True, help="trials per scenario (and sweep value)")
    cmp.add_argument("--out", type=Path, required=True, help="experiment directory (resumable)")
    cmp.add_argument("--workers", type=int, default=2)
    cmp.add_argument("--executor", default="local", help="local (process pool) or ray")
    cmp.add_argument(
        "--sweep", default=None, metavar="KEY=V1,V2,...", help="e.g. encoders.latency_s=0,0.01,0.02"
    )
    cmp.add_argument("--estimators", default=None, help="comma-separated (default: the scenario's)")
    cmp.add_argument(
        "--fusion", default=None, help="comma-separated fusion strategies, or none (default: all)"
    )
    cmp.add_argument(
        "--bop-results", type=Path, action="append", default=[], metavar="FILE.csv",
        help="an external method's BOP19 results on --bop-dataset (repeatable): rows of the summary",
    )  # fmt: skip
    cmp.add_argument(
        "--bop-dataset", type=Path, default=None, help="the `scanbot export-bop` of this experiment"
    )
    cmp.add_argument("--quiet", action="store_true")

    bop = sub.add_parser(
        "export-bop", help="write a scan, a run (with BOP19 result CSVs) or an experiment as a BOP dataset"
    )
    bop.add_argument(
        "run_dir", type=Path, help="the --out of `scanbot scan`, `scanbot run` or `scanbot compare`"
    )
    bop.add_argument("--out", type=Path, required=True, help="the BOP dataset's directory")
    bop.add_argument("--dataset", default=None, help="dataset name in the CSV names (default: scanbot)")
    bop.add_argument("--quiet", action="store_true", help="no progress bar (an experiment's trials)")

    ev = sub.add_parser(
        "evaluate", help="score an external method's BOP19 result CSV against a run's ground truth"
    )
    ev.add_argument("run_dir", type=Path, help="the --out of `scanbot scan` or `scanbot run`")
    ev.add_argument("--bop-results", type=Path, required=True, metavar="FILE.csv", help="BOP19 results")
    ev.add_argument(
        "--out", type=Path, default=None, help="where evaluation.json goes (default: RUN_DIR/evaluation/NAME)"
    )

    cfg = sub.add_parser("config", help="print the resolved scenario (every key with its value) as YAML")
    _scenario_arguments(cfg)
    return parser


def _check_rrd(path: Path | None) -> None:
    from scanbot.errors import ScanbotError

    if path is not None and path.suffix != ".rrd":
        raise ScanbotError(f"--rerun {path} must end in .rrd")


def _scenario(args: argparse.Namespace):
    from scanbot.config import load_scenario

    return load_scenario(args.scenario, seed=getattr(args, "seed", None), settings=args.settings)


def _names(args: argparse.Namespace) -> tuple[list[str] | None, list[str] | None]:
    from scanbot.estimators import parse_estimator_list
    from scanbot.fusion import parse_fusion_list

    names = parse_estimator_list(args.estimators) if args.estimators is not None else None
    fusion = parse_fusion_list(args.fusion) if args.fusion is not None else None
    return names, fusion


def _cmd_config(args: argparse.Namespace) -> int:
    from scanbot import commands

    print(commands.config(_scenario(args)), end="")
    return 0


def _cmd_scan(args: argparse.Namespace) -> int:
    from scanbot import commands

    _check_rrd(args.rerun)
    scenario = _scenario(args)
    summary = commands.scan(
        scenario,
        args.out,
        rerun_path=args.rerun,
        progress=not args.quiet,
        rerun_all_frames=args.rerun_all_frames,
    )
    for warning in summary.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    print(
        f"scan of '{scenario.name}' (seed {scenario.seed}): {summary.frames} frames, target seen in "
        f"{summary.frames_with_target}, {summary.wall_s:.1f} s -> {summary.out_dir}/scan.json"
    )
    if args.rerun:
        print(f"rerun recording -> {args.rerun}")
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from scanbot import commands

    _check_rrd(args.rerun)
    scenario = _scenario(args)
    result = commands.calibrate(scenario, args.out, method=args.method, rerun_path=args.rerun)
    for note in result.notes:
        print(f"note: {note}", file=sys.stderr)
    data = result.to_dict()
    print(
        f"hand-eye calibration of '{scenario.name}': {data['poses_used']} poses used, {data['poses_skipped']} skipped"
    )
    print(f"{'method':<12}{'error mm':>10}{'error deg':>11}")
    for name, m in data["methods"].items():
        mark = " <- used" if name == result.method else ""
        print(f"{name:<12}{m['error_translation_mm']:>10.3f}{m['error_rotation_deg']:>11.4f}{mark}")
    print(f"-> {args.out / 'handeye.json'}")
    return 0


def _cmd_reconstruct(args: argparse.Namespace) -> int:
    from scanbot import commands

    _check_rrd(args.rerun)
    scenario = _scenario(args)
    report, notes = commands.reconstruct(
        scenario,
        args.out,
        scan_dir=args.scan,
        obj_id=args.obj_id,
        handeye_path=args.handeye,
        rerun_path=args.rerun,
        progress=not args.quiet,
        rerun_all_frames=args.rerun_all_frames,
    )
    for note in notes:
        print(f"note: {note}", file=sys.stderr)
    cam = report["camera_pose_error"]
    print(
        f"reconstruction of '{scenario.name}': {len(report['keyframes_used'])} keyframes, {report['points']} points, "
        f"mean surface distance {report['mean_surface_distance_mm']:.3f} mm (p95 {report['p95_surface_distance_mm']:.3f}), "
        f"completeness@2mm {report['completeness_2mm']:.3f}"
    )
    print(
        f"camera pose error, FK only: {cam['before_icp']['mean_translation_mm']:.2f} mm / "
        f"{cam['before_icp']['mean_rotation_deg']:.3f} deg; after ICP: {cam['after_icp']['mean_translation_mm']:.2f} mm / "
        f"{cam['after_icp']['mean_rotation_deg']:.3f} deg; {report['reconstruction_time_s']:.2f} s"
    )
    print(f"-> {args.out / 'reconstruction.ply'}, {args.out / 'reconstruction.json'}")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from scanbot.stages.worker_process import spawned

    _check_rrd(args.rerun)
    scenario = _scenario(args)
    # the estimation's worker process imports its modules while this one imports its own
    with spawned(scenario.estimation.processes > 0) as worker:
        from scanbot import commands
        from scanbot.stages.results import results_table

        names, fusion = _names(args)
        payload, notes = commands.run(
            scenario,
            args.out,
            scan_dir=args.scan,
            obj_id=args.obj_id,
            estimators=names,
            fusion=fusion,
            rerun_path=args.rerun,
            progress=not args.quiet,
            rerun_all_frames=args.rerun_all_frames,
            worker=worker,
        )
    for note in notes:
        print(f"note: {note}", file=sys.stderr)
    rec = payload["reconstruction"]
    print(
        f"'{scenario.name}' (seed {scenario.seed}), object {payload['object']}: reconstruction of {rec['points']} points, "
        f"mean surface distance {rec['mean_surface_distance_mm']:.3f} mm; single view = keyframe {payload['single_frame']}"
    )
    print(results_table(payload))
    print(f"-> {args.out / 'results.json'}")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from scanbot.config import load_scenario
    from scanbot.experiments.compare import run_compare

    names, fusion = _names(args)
    scenarios = [load_scenario(p, settings=args.settings) for p in args.scenarios]
    _, table = run_compare(
        scenarios,
        args.out,
        trials=args.trials,
        workers=args.workers,
        executor=args.executor,
        sweep=args.sweep,
        estimators=names,
        progress=not args.quiet,
        fusion=fusion,
        bop_results=args.bop_results,
        bop_dataset=args.bop_dataset,
    )
    print(table)
    print(f"-> {args.out / 'summary.csv'}, {args.out / 'table.md'}")
    return 0


def _cmd_export_bop(args: argparse.Namespace) -> int:
    from scanbot.experiments.bop import export_experiment, is_experiment

    if is_experiment(args.run_dir):
        summary = export_experiment(args.run_dir, args.out, dataset=args.dataset, progress=not args.quiet)
    else:
        from scanbot.bop.export import export_bop

        summary = export_bop(args.run_dir, args.out, dataset=args.dataset)
    for note in summary.notes:
        print(f"note: {note}")
    print(
        f"{summary.frames} frames, objects {', '.join(summary.objects)}, {len(summary.csvs)} result CSVs "
        f"-> {summary.out_dir} (BOP dataset '{summary.dataset}')"
    )
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from scanbot.bop.evaluate import evaluate_bop_results, evaluation_table

    payload = evaluate_bop_results(args.run_dir, args.bop_results, args.out)
    print(evaluation_table(payload))
    if payload["ignored_rows"]:
        print(
            f"note: {payload['ignored_rows']} rows ignored (other objects, or not the best score of their image)"
        )
    print(f"-> {payload['path']}")
    return 0


COMMANDS = {
    "scan": _cmd_scan,
    "calibrate": _cmd_calibrate,
    "reconstruct": _cmd_reconstruct,
    "run": _cmd_run,
    "compare": _cmd_compare,
    "config": _cmd_config,
    "export-bop": _cmd_export_bop,
    "evaluate": _cmd_evaluate,
}


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"warning: {message}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    from scanbot.errors import ScanbotError, ScanbotWarning

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always", ScanbotWarning)
            warnings.showwarning = _show_warning
            return COMMANDS[args.command](args)
    except ScanbotError as exc:
        print(f"scanbot: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("scanbot: interrupted; nothing was written", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
