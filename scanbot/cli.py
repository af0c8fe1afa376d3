"""The ``scanbot`` command: one call into scanbot.commands per command (its arguments and help
texts are in scanbot.cli_parser).

Bad input prints one message naming the cause and the fix, and exits with status 2; nothing
half-written is left behind.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from scanbot.cli_parser import build_parser

EXIT_BAD_INPUT = 2


def _say_recording(path: Path | None) -> None:
    if path is not None:
        print(f"rerun recording -> {path} (open it with: rerun {path})")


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
    _say_recording(args.rerun)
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
    _say_recording(args.rerun)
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
        use_scan_settings=args.use_scan_settings,
    )
    for note in notes:
        print(f"note: {note}", file=sys.stderr)
    cam = report["camera_pose_error"]
    if cam is None:  # a recording without ground truth
        print(
            f"reconstruction of '{report['scenario']}': {len(report['keyframes_used'])} keyframes, "
            f"{report['points']} points (no ground truth to measure it against); {report['reconstruction_time_s']:.2f} s"
        )
        print(f"-> {args.out / 'reconstruction.ply'}, {args.out / 'reconstruction.json'}")
        _say_recording(args.rerun)
        return 0
    print(
        f"reconstruction of '{report['scenario']}' (seed {report['seed']}): {len(report['keyframes_used'])} keyframes, {report['points']} points, "
        f"mean surface distance {report['mean_surface_distance_mm']:.3f} mm (p95 {report['p95_surface_distance_mm']:.3f}), "
        f"completeness@2mm {report['completeness_2mm']:.3f}"
    )
    print(
        f"camera pose error, FK only: {cam['before_icp']['mean_translation_mm']:.2f} mm / "
        f"{cam['before_icp']['mean_rotation_deg']:.3f} deg; after ICP: {cam['after_icp']['mean_translation_mm']:.2f} mm / "
        f"{cam['after_icp']['mean_rotation_deg']:.3f} deg; {report['reconstruction_time_s']:.2f} s"
    )
    print(f"-> {args.out / 'reconstruction.ply'}, {args.out / 'reconstruction.json'}")
    _say_recording(args.rerun)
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
            use_scan_settings=args.use_scan_settings,
        )
    for note in notes:
        print(f"note: {note}", file=sys.stderr)
    rec = payload["reconstruction"]
    distance = rec["mean_surface_distance_mm"]
    quality = "no ground truth" if distance is None else f"mean surface distance {distance:.3f} mm"
    print(
        f"'{payload['scenario']}' (seed {payload['seed']}), object {payload['object']}: reconstruction of {rec['points']} points, "
        f"{quality}; single view = keyframe {payload['single_frame']}"
    )
    seg = payload.get("segmentation") or {}
    if seg.get("target_iou_median") is not None:
        print(
            f"segmentation ({seg['method']}): target IoU median {seg['target_iou_median']:.2f} over the "
            f"keyframes, lowest {seg['target_iou_min']:.2f}"
        )
    print(results_table(payload))
    print(f"-> {args.out / 'results.json'}")
    _say_recording(args.rerun)
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from scanbot.config import load_scenario
    from scanbot.experiments.compare import run_compare

    names, fusion = _names(args)
    scenarios = [load_scenario(p, seed=args.seed, settings=args.settings) for p in args.scenarios]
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
        share=not args.no_cache,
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


def _cmd_export_rosbag(args: argparse.Namespace) -> int:
    from scanbot.rosbag.export import export_rosbag

    summary = export_rosbag(args.run_dir, args.out, fmt=args.format, depth_encoding=args.depth)
    for note in summary["notes"]:
        print(f"note: {note}")
    width = max(len(t) for t in summary["topics"])
    for topic, entry in summary["topics"].items():
        print(f"{topic:<{width}}  {entry['type']:<32} {entry['messages']:>6} messages")
    print(f"-> {summary['bag']} (ROS 2 bag, {summary['format']})")
    return 0


def _cmd_add_model(args: argparse.Namespace) -> int:
    from scanbot.add_model import add_model

    added = add_model(
        args.mesh, args.name, up=args.up, scale=args.scale, directory=args.models_dir, replace=args.replace
    )
    for note in added.notes:
        print(f"note: {note}")
    sx, sy, sz = added.size_mm
    found = len(added.symmetries_discrete) + len(added.symmetries_continuous)
    kinds = (
        ", ".join(
            [f"{len(added.symmetries_discrete)} discrete"] * bool(added.symmetries_discrete)
            + [f"continuous about {', '.join(str(a['axis']) for a in added.symmetries_continuous)}"]
            * bool(added.symmetries_continuous)
        )
        or "none"
    )
    print(f"{added.name} (obj_id {added.obj_id}): {sx:.1f} x {sy:.1f} x {sz:.1f} mm, diameter {added.diameter_mm:.1f} mm, "
          f"symmetries: {kinds}{' (check them in the preview)' if found else ''}")  # fmt: skip
    print(
        f"-> {added.mesh_path}, {added.mesh_path.parent / 'models_info.json'}; preview {added.preview_path}"
    )
    print(f"run it: scanbot run scenes/default.yaml --set objects.0.model={added.name}"
          + ("" if args.models_dir is None else f"  (with SCANBOT_MODELS_DIR={args.models_dir})"))  # fmt: skip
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
    "export-rosbag": _cmd_export_rosbag,
    "add-model": _cmd_add_model,
    "evaluate": _cmd_evaluate,
}


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"warning: {message}", file=sys.stderr)


class Terminated(KeyboardInterrupt):
    """SIGTERM, turned into the clean-up Ctrl-C gets: temporary files removed, the estimation's
    worker process stopped (else it would run its queued tasks on, orphaned)."""


def _on_sigterm(signum, frame) -> None:
    raise Terminated()


@contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    if threading.current_thread() is not threading.main_thread():
        yield  # only the main thread may handle signals (a script calling main() from a thread)
        return
    before = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, before)


def _interrupt_in(exc: BaseException) -> KeyboardInterrupt | None:
    """The KeyboardInterrupt ``exc`` is, or was raised from or during, if any."""
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from scanbot.errors import ScanbotError, ScanbotWarning
    from scanbot.progress import quiet_if

    try:
        with warnings.catch_warnings(), quiet_if(getattr(args, "quiet", False)), _sigterm_as_interrupt():
            warnings.simplefilter("always", ScanbotWarning)
            warnings.showwarning = _show_warning
            return COMMANDS[args.command](args)
    except ScanbotError as exc:
        print(f"scanbot: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BaseException as exc:
        # an interrupt, also one that came in during a C extension's import, which the
        # extension reports as its own error ("ImportError: initialization failed")
        interrupt = _interrupt_in(exc)
        if interrupt is None:
            raise
        how, code = (
            ("SIGTERM", 128 + signal.SIGTERM) if isinstance(interrupt, Terminated) else ("Ctrl-C", 130)
        )
        print(
            f"scanbot: interrupted ({how}); nothing half-written is left, and what was complete (a "
            "calibration, a scan, an experiment's trials) is reused by the same command",
            file=sys.stderr,
        )
        return code


if __name__ == "__main__":
    sys.exit(main())
