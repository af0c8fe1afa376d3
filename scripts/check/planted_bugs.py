"""Plants known one-line bugs in a copy of the tree, one at a time, and runs the test suite
against each: every bug must make at least one test fail.

    python scripts/check/planted_bugs.py            # all of them, about a minute each
    python scripts/check/planted_bugs.py --only ransac-radians --tests tests/fusion

The bugs are the five of issue 17 that the suite once missed (the ICP trimming one in both ICPs:
the reconstruction's and the estimators'); each changes what users see.
Exit status 1 when a bug survives.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

# name: (file, the right line's text, the bug's)
BUGS = {
    "ransac-radians": (
        "scanbot/fusion/ransac.py",
        "rotation_threshold_rad=np.radians(self.spec.rotation_threshold_deg),",
        "rotation_threshold_rad=self.spec.rotation_threshold_deg,",
    ),
    "nguyen-not-squared": (
        "scanbot/sim/noise.py",
        "+ np.float32(0.0019) * (z - np.float32(0.4)) ** 2",
        "+ np.float32(0.0019) * (z - np.float32(0.4))",
    ),
    "ppf-f3-n1": (
        "scanbot/estimators/ppf.py",
        "f3 = np.arccos(np.clip((n2 * dn).sum(1), -1.0, 1.0))",
        "f3 = np.arccos(np.clip((n1 * dn).sum(1), -1.0, 1.0))",
    ),
    "icp-keeps-worst": (
        "scanbot/perception/icp.py",
        "best = np.argpartition(dist, keep - 1)[:keep]",
        "best = np.argpartition(-dist, keep - 1)[:keep]",
    ),
    "refine-keeps-worst": (  # the estimators' ICP (the one above is the reconstruction's)
        "scanbot/estimators/refine.py",
        "keep = np.argsort(np.abs(r))[: max(6, int(inlier_ratio * len(r)))]",
        "keep = np.argsort(-np.abs(r))[: max(6, int(inlier_ratio * len(r)))]",
    ),
    "latency-unchecked": (
        "scanbot/config/sensors.py",
        "latency_s: float = param(0.008, non_negative)",
        "latency_s: float = param(0.008)",
    ),
}


def tracked_copy(dst: Path) -> None:
    """The working tree's files that git knows of (tracked or not ignored), nothing built."""
    files = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard"],
        cwd=REPO, capture_output=True, text=True, check=True,
    ).stdout.split()  # fmt: skip
    for rel in files:
        src = REPO / rel
        if src.is_file():
            (dst / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst / rel)


def plant(tree: Path, file: str, right: str, bug: str) -> None:
    path = tree / file
    text = path.read_text()
    if text.count(right) != 1:
        raise SystemExit(f"{file}: the line to plant the bug in is gone or not unique: {right!r}")
    path.write_text(text.replace(right, bug))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", action="append", choices=sorted(BUGS), help="these bugs only")
    ap.add_argument("--tests", nargs="*", default=["tests"], help="test paths (default: the suite)")
    args = ap.parse_args()
    survivors, names = [], args.only or list(BUGS)
    base = Path(tempfile.mkdtemp(prefix="planted-base-"))
    tracked_copy(base)  # one snapshot: edits made while this runs do not leak in
    for name in names:
        file, right, bug = BUGS[name]
        with tempfile.TemporaryDirectory(prefix=f"planted-{name}-") as tmp:
            tree = Path(tmp) / "tree"
            shutil.copytree(base, tree)
            plant(tree, file, right, bug)
            env = {
                **os.environ,
                "PYTHONPATH": str(tree),  # the copy's scanbot, not the installed one
                "SCANBOT_CACHE_DIR": str(tree / ".cache"),  # nothing built by the right code
                "CI": "1",
            }
            t0 = time.perf_counter()
            result = subprocess.run(
                [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *args.tests],
                cwd=tree, env=env, capture_output=True, text=True,
            )  # fmt: skip
            elapsed = time.perf_counter() - t0
        failed = [line for line in result.stdout.splitlines() if line.startswith("FAILED")]
        if result.returncode == 1 and failed:
            print(f"caught    {name:20s} {elapsed:5.0f} s  by {failed[0].split()[1]}")
        elif result.returncode == 0:
            print(f"SURVIVED  {name:20s} {elapsed:5.0f} s")
            survivors.append(name)
        else:
            print(f"ERROR     {name:20s} pytest exited {result.returncode}:\n{result.stdout[-2000:]}")
            survivors.append(name)
    shutil.rmtree(base, ignore_errors=True)
    print(f"{len(names) - len(survivors)} of {len(names)} caught")
    return 1 if survivors else 0


if __name__ == "__main__":
    sys.exit(main())
