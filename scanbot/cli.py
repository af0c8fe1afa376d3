"""The ``scanbot`` command. Bad input prints one message naming the cause and the fix, and exits
with status 2; nothing half-written is left behind."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

EXIT_BAD_INPUT = 2


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="scanbot", description="Simulated eye-in-hand scans and pose estimation."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    scan = sub.add_parser("scan", help="simulate the pre-scan and write its frames")
    scan.add_argument("scenario", type=Path, help="scenario YAML, e.g. scenes/default.yaml")
    scan.add_argument("--out", type=Path, required=True, help="output directory for the scan")
    scan.add_argument(
        "--rerun", type=Path, default=None, metavar="FILE.rrd", help="also write a Rerun recording"
    )
    scan.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    scan.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser


def _cmd_scan(args: argparse.Namespace) -> int:
    from scanbot.config import load_scenario
    from scanbot.errors import ScanbotError
    from scanbot.pipeline import run_scan

    if args.rerun is not None and args.rerun.suffix != ".rrd":
        raise ScanbotError(f"--rerun {args.rerun} must end in .rrd")
    scenario = load_scenario(args.scenario, seed=args.seed)
    summary = run_scan(scenario, args.out, rerun_path=args.rerun, progress=not args.quiet)
    for warning in summary.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    print(
        f"scan of '{scenario.name}' (seed {scenario.seed}): {summary.frames} frames, target seen in "
        f"{summary.frames_with_target}, {summary.wall_s:.1f} s -> {summary.out_dir}/scan.json"
    )
    if summary.rerun_path:
        print(f"rerun recording -> {summary.rerun_path}")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    from scanbot.errors import ScanbotError

    try:
        return {"scan": _cmd_scan}[args.command](args)
    except ScanbotError as exc:
        print(f"scanbot: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("scanbot: interrupted; nothing was written", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
