"""Run every command of the README as a user would: its ```bash blocks in order, each block as one
bash script (`set -e`, so heredocs work), from the checkout's root, after `make demo`; then
`make demo` again. The first block (the two set-up commands) is not re-run; a line that opens the
Rerun viewer (`.venv/bin/rerun FILE.rrd`) is checked instead with `rerun rrd verify`, since there
is no screen to open it on.

    python scripts/check/check_readme.py [--checkout .] [--skip-final-demo]

Prints each block's wall time and exits 1 at the first block that fails (its output is shown).
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import time
from pathlib import Path

VIEWER = re.compile(r"^\.venv/bin/rerun (\S+\.rrd)\s*$")


def bash_blocks(readme: str) -> list[str]:
    """The README's ```bash blocks, in order."""
    return re.findall(r"^```bash\n(.*?)^```", readme, flags=re.S | re.M)


def runnable(block: str) -> str:
    """The block as a script: viewer launches verified instead of opened."""
    lines = []
    for line in block.splitlines():
        match = VIEWER.match(line.strip())
        lines.append(f".venv/bin/rerun rrd verify {match.group(1)}" if match else line)
    return "set -euo pipefail\n" + "\n".join(lines) + "\n"


def run_block(script: str, cwd: Path) -> tuple[int, float, str]:
    t0 = time.perf_counter()
    done = subprocess.run(["bash", "-c", script], cwd=cwd, capture_output=True, text=True)
    return done.returncode, time.perf_counter() - t0, done.stdout + done.stderr


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkout", type=Path, default=Path("."), help="the clone to run them in")
    parser.add_argument(
        "--skip-final-demo", action="store_true", help="do not run `make demo` again at the end"
    )
    args = parser.parse_args()
    root = args.checkout.resolve()
    blocks = bash_blocks((root / "README.md").read_text())
    if len(blocks) < 2:
        print("the README has no usage blocks after the set-up block", file=sys.stderr)
        return 1
    steps = [runnable(b) for b in blocks[1:]]
    if not args.skip_final_demo:
        steps.append("set -euo pipefail\nmake demo\n")
    for k, script in enumerate(steps, start=1):
        first = script.splitlines()[1]
        code, wall_s, output = run_block(script, root)
        print(f"block {k}/{len(steps)} ({first[:70]}...): exit {code}, {wall_s:.0f} s", flush=True)
        if code != 0:
            print(output[-6000:])
            return 1
    print(f"all {len(steps)} blocks ran")
    return 0


if __name__ == "__main__":
    sys.exit(main())
