"""The main job of several checkouts of scanbot, run in turn on the same machine phase.

    python scripts/bench/bench_interleaved.py CHECKOUT [CHECKOUT ...] [--rounds 4] [--scenario scenes/default.yaml]
        [--set KEY=VALUE ...]

``--set`` is passed to every run (``--set objects.0.model=mug`` with SCANBOT_MODELS_DIR set: a
mesh of one's own).

Each round runs ``python -m scanbot.cli run SCENARIO`` once per checkout (a git worktree of an
older commit, say: ``git worktree add /tmp/old c8d0b1a``), in the given order and the next round
in reverse, each from inside its own checkout:
``python -m`` puts the current directory first on the path, so a PYTHONPATH pointing elsewhere
would run this checkout's code instead. Prints each checkout's median wall time and CPU time
(user + sys of the run and its worker processes) and whether its results.json is identical to
the first checkout's (``scripts/check/diff_results.py``, timings aside). The machine's speed drifts
within minutes; runs in turn see the same drift. Each checkout's bytecode is compiled first, as
``make setup`` does, so that none pays for compiling its modules where PYTHONDONTWRITEBYTECODE
is set.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts" / "check"))
from diff_results import differences  # noqa: E402


def run_once(checkout: Path, scenario: str, out: Path, settings: list[str]) -> tuple[float, float]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    sets = [arg for s in settings for arg in ("--set", s)]
    subprocess.run([sys.executable, "-m", "scanbot.cli", "run", scenario, *sets, "--out", str(out), "--quiet"],
                   cwd=checkout, check=True, stdout=subprocess.DEVNULL, env={**os.environ, "CI": "1"})  # fmt: skip
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkouts", type=Path, nargs="+")
    parser.add_argument("--rounds", type=int, default=4)
    parser.add_argument("--scenario", default="scenes/default.yaml", help="relative to each checkout")
    parser.add_argument("--set", dest="settings", action="append", default=[], help="KEY=VALUE for every run")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="bench_interleaved-"))
    try:
        report(args, work)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def report(args, work: Path) -> None:
    for checkout in args.checkouts:
        subprocess.run([sys.executable, "-m", "compileall", "-q", "scanbot"], cwd=checkout, check=True)
    times: dict[Path, list[tuple[float, float]]] = {c: [] for c in args.checkouts}
    for r in range(args.rounds):
        order = list(enumerate(args.checkouts))
        for k, checkout in order if r % 2 == 0 else order[::-1]:  # neither always runs first
            times[checkout].append(
                run_once(checkout.resolve(), args.scenario, work / f"{k}-{r}", args.settings)
            )

    def results(k: int) -> dict:
        return json.loads((work / f"{k}-{args.rounds - 1}" / "results.json").read_text())

    first = results(0)
    for k, (checkout, runs) in enumerate(times.items()):
        same = not differences(first, results(k))
        print(f"{str(checkout):<30} wall {statistics.median(w for w, _ in runs):6.2f} s "
              f"(min {min(w for w, _ in runs):.2f})  cpu {statistics.median(c for _, c in runs):6.2f} s  "
              f"results identical to the first: {'yes' if same else 'NO'}")  # fmt: skip


if __name__ == "__main__":
    main()
