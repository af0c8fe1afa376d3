"""The ``scanbot`` command's arguments: every command, option and help text (scanbot.cli runs
them). Imports nothing heavy, so ``scanbot --help`` and ``--version`` answer at once."""

from __future__ import annotations

import argparse
from pathlib import Path


def _version() -> str:
    from scanbot import __version__

    return __version__


def _scenario_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", type=Path, help="scenario YAML, e.g. scenes/default.yaml")
    p.add_argument(
        "--set",
        dest="settings",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario key, e.g. --set estimators.ppf.angle_bins=24 (repeatable)",
    )
    p.add_argument("--seed", type=int, default=None, help="override the scenario's seed")


RERUN = {"type": Path, "default": None, "metavar": "FILE.rrd", "help": "also write a Rerun recording"}
ALL_FRAMES = {
    "action": "store_true",
    "help": "record depth and masks on every frame, not only on the keyframes (a larger file)",
}
QUIET = {"action": "store_true", "help": "no progress bars and no status lines (errors still print)"}


def _given_scan_arguments(p: argparse.ArgumentParser) -> None:
    """The options of the commands that may take a scan made earlier (reconstruct, run), and
    their recording and progress options."""
    p.add_argument(
        "--scan", type=Path, default=None,
        help="an existing scan: a scanbot scan directory, a BOP scene (DATASET/test/000000) or a ROS 2 bag "
        "(a rosbag2 folder or an .mcap file: docs/rosbag.md); default: scan now",
    )  # fmt: skip
    p.add_argument(
        "--obj-id", type=int, default=None,
        help="the target object of a BOP scene (default: its one target in test_targets_bop19.json)",
    )  # fmt: skip
    p.add_argument(
        "--use-scan-settings", action="store_true",
        help="run a --scan made with other scan settings (object, seed, camera, noise, ...) under its own "
        "settings, name and seed, and report them (default: such a scan is refused, naming the differences)",
    )  # fmt: skip
    p.add_argument("--rerun", **RERUN)
    p.add_argument("--rerun-all-frames", **ALL_FRAMES)
    p.add_argument("--quiet", **QUIET)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="scanbot", description="Simulated eye-in-hand scans and pose estimation."
    )
    parser.add_argument("--version", action="version", version=f"scanbot {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    scan = sub.add_parser("scan", help="simulate the pre-scan and write its frames")
    _scenario_arguments(scan)
    scan.add_argument("--out", type=Path, required=True, help="output directory for the scan")
    scan.add_argument("--rerun", **RERUN)
    scan.add_argument("--rerun-all-frames", **ALL_FRAMES)
    scan.add_argument("--quiet", **QUIET)

    cal = sub.add_parser("calibrate", help="hand-eye calibration from a simulated ChArUco board")
    _scenario_arguments(cal)
    cal.add_argument("--out", type=Path, required=True, help="output directory (handeye.json)")
    cal.add_argument(
        "--method", default=None, help="tsai, park, horaud, andreff or daniilidis (default: scenario's)"
    )
    cal.add_argument("--rerun", **RERUN)
    cal.add_argument("--quiet", **QUIET)

    rec = sub.add_parser("reconstruct", help="calibrate, scan and fuse the keyframes into one object cloud")
    _scenario_arguments(rec)
    rec.add_argument("--out", type=Path, required=True, help="output directory (reconstruction.ply/.json)")
    rec.add_argument("--handeye", type=Path, default=None, help="a handeye.json (default: calibrate, cached)")
    _given_scan_arguments(rec)

    run = sub.add_parser(
        "run", help="the main job: calibrate, scan, reconstruct, estimate (single and multi view)"
    )
    _scenario_arguments(run)
    run.add_argument("--out", type=Path, required=True, help="output directory (results.json and the stages)")
    run.add_argument(
        "--estimators", default=None, help="comma-separated, e.g. pca,ppf (default: the scenario's)"
    )
    run.add_argument(
        "--fusion",
        default=None,
        help="comma-separated: ransac,mpape,particle,hmm,mhmm, or none (default: all)",
    )
    _given_scan_arguments(run)

    cmp = sub.add_parser(
        "compare", help="repeated trials: the paper's Table 2 and Fig. 7, ground-truth statistics, sweeps"
    )
    cmp.add_argument(
        "scenarios", type=Path, nargs="+", metavar="SCENARIO", help="one or more scenario YAML files"
    )
    cmp.add_argument("--set", dest="settings", action="append", default=[], metavar="KEY=VALUE",
                     help="override a key in every scenario (repeatable)")  # fmt: skip
    cmp.add_argument(
        "--seed", type=int, default=None,
        help="the first trial's seed in every scenario (trial k uses seed + k; default: each scenario's seed)",
    )  # fmt: skip
    cmp.add_argument("--trials", type=int, required=True, help="trials per scenario (and sweep value)")
    cmp.add_argument("--out", type=Path, required=True, help="experiment directory (resumable)")
    cmp.add_argument(
        "--workers", type=int, default=2, help="trials run side by side, one process each (default: 2)"
    )
    cmp.add_argument("--executor", default="local", help="local (a process pool, the default) or ray")
    cmp.add_argument(
        "--sweep",
        default=None,
        metavar="KEY=V1,V2,...",
        help="one key over several values, each a variant of every scenario, e.g. encoders.latency_s=0,0.01,0.02",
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
    cmp.add_argument(
        "--no-cache", action="store_true",
        help="every trial computes every stage itself (default: the trials of one seed share the scan, the "
        "reconstruction and the estimators a sweep leaves unchanged; the results are the same)",
    )  # fmt: skip
    cmp.add_argument("--quiet", **QUIET)

    bop = sub.add_parser(
        "export-bop", help="write a scan, a run (with BOP19 result CSVs) or an experiment as a BOP dataset"
    )
    bop.add_argument(
        "run_dir", type=Path, help="the --out of `scanbot scan`, `scanbot run` or `scanbot compare`"
    )
    bop.add_argument("--out", type=Path, required=True, help="the BOP dataset's directory")
    bop.add_argument("--dataset", default=None, help="dataset name in the CSV names (default: scanbot)")
    bop.add_argument("--quiet", action="store_true", help="no progress bar (an experiment's trials)")

    bag = sub.add_parser(
        "export-rosbag",
        help="write a scan (or a run's scan) as the ROS 2 bag a real cell records (docs/rosbag.md)",
    )
    bag.add_argument("run_dir", type=Path, help="the --out of `scanbot scan` or `scanbot run`")
    bag.add_argument(
        "--out", type=Path, required=True, help="the bag's folder (rosbag2: metadata.yaml + storage file)"
    )
    bag.add_argument(
        "--format", choices=("mcap", "sqlite3"), default="mcap", help="the storage (default: mcap)"
    )
    bag.add_argument(
        "--depth", choices=("32FC1", "16UC1"), default="32FC1",
        help="depth in metres as float (default; exact) or in millimetres as uint16 (rounded to 1 mm)",
    )  # fmt: skip

    add = sub.add_parser(
        "add-model", help="make a raw mesh a catalogue entry: mm, +z up, centred, symmetries found, a preview"
    )
    add.add_argument("mesh", type=Path, help="a PLY, STL or OBJ file (several parts allowed)")
    add.add_argument("--name", required=True, help="the entry's name (objects.0.model in a scenario)")
    add.add_argument("--up", default="z", choices=("z", "-z", "y", "-y", "x", "-x"),
                     help="the mesh's axis that points up when the object stands on the table (default z)")  # fmt: skip
    add.add_argument(
        "--scale", type=float, default=1.0, help="mesh units to millimetres (1000 for metres; default 1)"
    )
    add.add_argument(
        "--models-dir", type=Path, default=None,
        help="the catalogue folder to add it to (default: $SCANBOT_MODELS_DIR, else the repository's models/)",
    )  # fmt: skip
    add.add_argument(
        "--replace", action="store_true", help="replace an entry of the same name (its obj_id kept)"
    )

    ev = sub.add_parser(
        "evaluate", help="score an external method's BOP19 result CSV against a run's ground truth"
    )
    ev.add_argument("run_dir", type=Path, help="the --out of `scanbot scan` or `scanbot run`")
    ev.add_argument("--bop-results", type=Path, required=True, metavar="FILE.csv", help="BOP19 results")
    ev.add_argument(
        "--out", type=Path, default=None,
        help="where evaluation.json goes (default: RUN_DIR/evaluation/CSV_NAME; a re-run of RUN_DIR keeps it)",
    )  # fmt: skip

    cfg = sub.add_parser("config", help="print the resolved scenario (every key with its value) as YAML")
    _scenario_arguments(cfg)
    return parser
