"""The mutation score from `mutmut results --all true`, per module and in all, with the surviving
mutants. Survivors listed in docs/mutation_equivalents.txt (``mutant_name @hash: why``) are
equivalent mutants (no test can tell them from the original) and leave the score's denominator.
Both the equivalents and the recheck's results carry the hash of the mutated function's source
when they were judged, and count only while it is unchanged: a mutant number names another
change once its function is edited.

    python scripts/mutation/mutation_report.py mutants/results.txt [--recheck mutants/recheck.txt] [--diffs]

Killed and timed-out mutants count as killed; "no tests" (no test reaches the code) as survived;
mutants an interrupted run has not reached yet ("not checked") are listed as not run, outside
the score.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from collections import Counter, defaultdict
from pathlib import Path

from mutation_recheck import current_results, function_hashes, function_of

REPO = Path(__file__).resolve().parents[2]
EQUIVALENTS = REPO / "docs" / "mutation_equivalents.txt"
KILLED = {"killed", "timeout", "caught by type check"}


def equivalents(hashes: dict[str, str]) -> tuple[dict[str, str], list[str]]:
    """The accepted equivalents whose function is unchanged since, and the names of those whose
    function has changed (to be judged again)."""
    out, stale = {}, []
    if EQUIVALENTS.exists():
        for line in EQUIVALENTS.read_text().splitlines():
            if line.strip() and not line.startswith("#"):
                head, _, why = line.partition(": ")
                name, _, digest = head.strip().partition(" @")
                if digest and digest == hashes.get(function_of(name)):
                    out[name] = why.strip()
                else:
                    stale.append(name)
    return out, stale


def still_exists(mutant: str) -> bool:
    """Whether the mutated function is still in today's source (a run outlives edits; mutants
    of a function removed since then are not counted)."""
    module, _, rest = mutant.partition(".x")
    rest = re.sub(r"__mutmut_\d+$", "", rest)
    func = rest.split("ǁ")[-1] if rest.startswith("ǁ") else rest[1:]  # x_name or xǁClassǁname
    path = REPO / (module.replace(".", "/") + ".py")
    return path.exists() and re.search(rf"def {re.escape(func)}\(", path.read_text()) is not None


def score(killed: int, tested: int) -> str:
    return f"{100 * killed / tested:6.1f}%" if tested else "      -"


def module_of(mutant: str) -> str:
    """scanbot.fusion.means.x_karcher_mean__mutmut_3 -> scanbot.fusion.means"""
    return re.split(r"\.x[ǁ_]", mutant, maxsplit=1)[0]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", type=Path)
    ap.add_argument("--recheck", type=Path, help="scripts/mutation/mutation_recheck.py's output (overrides)")
    ap.add_argument("--diffs", action="store_true", help="show each survivor's diff (mutmut show)")
    args = ap.parse_args()
    hashes = function_hashes()
    status = {}
    for line in args.results.read_text().splitlines():
        name, sep, state = line.strip().rpartition(": ")
        if sep:
            status[name] = state
    if args.recheck and args.recheck.exists():  # pass 2 overrides, where its function is unchanged
        status.update(current_results(args.recheck, hashes))
    accepted, stale = equivalents(hashes)
    per_module: dict[str, Counter] = defaultdict(Counter)
    survivors = []
    for name, state in sorted(status.items()):
        mod = module_of(name)
        if state == "skipped" or not still_exists(name):
            continue
        if state == "not checked":  # an interrupted run: not in the score, listed as not run
            per_module[mod]["not run"] += 1
            continue
        if state in KILLED:
            per_module[mod]["killed"] += 1
        elif name in accepted:
            per_module[mod]["equivalent"] += 1
        else:
            per_module[mod]["survived"] += 1
            survivors.append((name, state))
    print(f"{'module':40s} {'killed':>7s} {'survived':>9s} {'equivalent':>11s} {'score':>7s} {'not run':>8s}")
    total = Counter()
    for mod, c in sorted(per_module.items()):
        total.update(c)
        tested = c["killed"] + c["survived"]
        print(
            f"{mod:40s} {c['killed']:7d} {c['survived']:9d} {c['equivalent']:11d} "
            f"{score(c['killed'], tested)} {c['not run']:8d}"
        )
    tested = total["killed"] + total["survived"]
    print(
        f"{'all':40s} {total['killed']:7d} {total['survived']:9d} {total['equivalent']:11d} "
        f"{score(total['killed'], tested)} {total['not run']:8d}"
    )
    if total["not run"]:  # what the score is at least, whatever the mutants not run turn out to be
        print(
            f"{'all, not run counted as survived':40s} {total['killed']:7d} "
            f"{total['survived'] + total['not run']:9d} {total['equivalent']:11d} "
            f"{score(total['killed'], tested + total['not run'])}"
        )
    if stale:
        print(f"\n{len(stale)} accepted equivalents whose function changed since (judge them again):")
        print("".join(f"  {name}\n" for name in stale), end="")
    if survivors:
        print(f"\n{len(survivors)} surviving mutants (not accepted as equivalent):")
        for name, state in survivors:
            print(f"  {name} ({state})")
            if args.diffs:
                diff = subprocess.run(
                    [sys.executable, "-m", "mutmut", "show", name], capture_output=True, text=True
                )
                print("\n".join("      " + line for line in diff.stdout.splitlines()[1:]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
