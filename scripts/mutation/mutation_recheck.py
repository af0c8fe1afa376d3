"""Second pass of the mutation run: re-checks mutants in a fresh interpreter each.

mutmut forks every mutant's test run from a process that has already imported scanbot, so code
that runs at import time (the config's rule factories such as ``at_least(2)``, field defaults,
registries) is never run mutated: such mutants come out "survived" or "no tests" although a test
would catch them. Pass 1 also let through mutants that their own tests fail when run on them
(Table 1's, whose tests are parametrized with ids such as ``test_table1_row[(1.0, -1.0, 1.0)-row2]``;
not traced further). This pass runs pytest
in ``mutants/`` with ``MUTANT_UNDER_TEST`` set before anything is imported, on whole test files of
the mutant's module (the current tests/, copied into mutants/ first), for every mutant pass 1
did not kill, including those it never reached; it records killed/survived with the hash of the
mutated function's source (mutmut's, from its .meta files): a result counts on resuming only
while the function is unchanged, and a survivor only while the tests are too (``--unjudged-only``
keeps older survivors, to finish a pass).

    python scripts/mutation/mutation_recheck.py mutants/results.txt --out mutants/recheck.txt
    python scripts/mutation/mutation_recheck.py mutants/results.txt --out mutants/recheck.txt --modules 'scanbot.config.*'

scripts/mutation/mutation_report.py reads --out beside mutmut's results (a recheck overrides pass 1).
"""

from __future__ import annotations

import argparse
import fnmatch
import hashlib
import json
import os
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
# the tests that judge each package's mutants (the golden values see every default and formula)
GOLDEN = "tests/test_golden.py::test_result_equals_the_stored_one"
TESTS = {
    "scanbot.config": [
        "tests/test_config.py",
        "tests/test_config_rules.py",
        "tests/test_config_loading.py",
        "tests/test_presets.py",
    ],
    "scanbot.geometry": ["tests/geometry", "tests/test_properties.py", "tests/evaluation"],
    # a module's own tests where the package's take a minute a mutant (the longest prefix wins)
    "scanbot.estimators": ["tests/estimators", "tests/test_golden.py"],
    "scanbot.estimators.pca": [
        "tests/estimators/test_pca.py",
        "tests/estimators/test_coarse.py",
        "tests/estimators/test_shapes.py",
        f"{GOLDEN}[estimator/pca/pvc_tee]",
    ],
    "scanbot.estimators.ppf": [
        "tests/estimators/test_ppf.py",
        "tests/estimators/test_coarse.py",
        "tests/estimators/test_shapes.py",
        f"{GOLDEN}[estimator/ppf/pvc_elbow]",
        f"{GOLDEN}[estimator/ppf/pvc_valve]",
    ],
    "scanbot.estimators.line2d": ["tests/estimators/test_line2d.py"],
    "scanbot.estimators.line2d_library": [
        "tests/estimators/test_line2d_library.py",
        "tests/estimators/test_line2d.py",
    ],
    "scanbot.estimators.refine": [
        "tests/estimators/test_refine.py",
        "tests/estimators/test_shapes.py",
        "tests/estimators/test_coarse.py",
        f"{GOLDEN}[estimator/ppf/pvc_elbow]",
    ],
    "scanbot.fusion": ["tests/fusion", "tests/test_properties.py", "tests/test_golden.py"],
    "scanbot.evaluation": [
        "tests/evaluation",
        "tests/test_properties.py",
        f"{GOLDEN}[metrics/tee]",
        f"{GOLDEN}[surface/aligned-tee]",
    ],
    "scanbot.sim.noise": [
        "tests/sim/test_noise.py",
        f"{GOLDEN}[noise/depth]",
        f"{GOLDEN}[noise/depth-realistic]",
        f"{GOLDEN}[noise/depth-holes]",
        f"{GOLDEN}[noise/rgb]",
    ],
}
# the order of the pass: packages with quick tests first, so that an interrupted pass has judged most
ORDER = ["scanbot.config", "scanbot.geometry", "scanbot.evaluation", "scanbot.sim", "scanbot.fusion"]


def order_key(mutant: str) -> tuple:
    """Packages in ORDER first; within a package every fourth mutant of each function first, then
    the next fourth: an interrupted pass has judged an even sample of every module."""
    rank = next((i for i, p in enumerate(ORDER) if mutant.startswith(p + ".")), len(ORDER))
    number = int(mutant.rsplit("__mutmut_", 1)[1]) if "__mutmut_" in mutant else 0
    return rank, number % 4, mutant


def tree_digest(root: Path) -> str:
    """Hash of the .py and data files under root (not caches)."""
    h = hashlib.sha256()
    for path in sorted(p for p in root.rglob("*") if p.is_file() and "__pycache__" not in p.parts):
        h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes())
    return h.hexdigest()


def tests_for(mutant: str) -> list[str]:
    for prefix in sorted(TESTS, key=len, reverse=True):
        if mutant.startswith(prefix + "."):
            return TESTS[prefix]
    return ["tests"]


def function_hashes() -> dict[str, str]:
    """mutant name prefix (module.function) -> mutmut's hash of that function's source now."""
    out = {}
    for meta in (REPO / "mutants").rglob("*.py.meta"):
        module = ".".join(meta.relative_to(REPO / "mutants").with_suffix("").with_suffix("").parts)
        for func, digest in json.loads(meta.read_text()).get("hash_by_function_name", {}).items():
            out[f"{module}.{func}"] = digest
    return out


def function_of(mutant: str) -> str:
    """scanbot.fusion.means.x_karcher_mean__mutmut_3 -> scanbot.fusion.means.x_karcher_mean"""
    return mutant.rsplit("__mutmut_", 1)[0]


def current_results(path: Path, hashes: dict[str, str], tests: str | None = None) -> dict[str, str]:
    """mutant -> state of the lines ``name: state @hash [#tests]`` in ``path`` whose function is
    unchanged since (its hash is today's). With ``tests`` (the digest of the tests now), a mutant
    that was not killed counts only if it was judged by these same tests: stronger tests may kill it."""
    out = {}
    for line in path.read_text().splitlines():
        name, sep, rest = line.strip().rpartition(": ")
        state, _, tail = rest.partition(" @")
        digest, _, judged_by = tail.partition(" #")
        if not (sep and digest and digest == hashes.get(function_of(name))):
            continue
        if tests is None or state == "killed" or judged_by == tests:
            out[name] = state
    return out


def recheck(mutant: str, timeout_s: float) -> str:
    env = dict(os.environ, MUTANT_UNDER_TEST=mutant, CI="1", MUJOCO_GL="egl")
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests_for(mutant)]
    try:
        run = subprocess.run(cmd, cwd=REPO / "mutants", env=env, capture_output=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return "timeout"
    # pytest: 0 all passed, 1 a test failed, 2-4 interrupted/usage/internal error (a mutant that
    # breaks the import counts as caught, as in mutmut)
    return "survived" if run.returncode == 0 else "killed"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", type=Path, help="`mutmut results --all true` output")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--modules", default="scanbot.*", help="mutant name globs to recheck, comma-separated")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--timeout-s", type=float, default=600.0)
    ap.add_argument(
        "--unjudged-only",
        action="store_true",
        help="leave survivors judged by older tests as they are; judge only mutants with no result yet",
    )
    args = ap.parse_args()
    todo = []
    for line in args.results.read_text().splitlines():
        name, sep, state = line.strip().rpartition(": ")
        if (
            sep
            and state in ("survived", "no tests", "not checked")
            and any(fnmatch.fnmatch(name, g) for g in args.modules.split(","))
        ):
            todo.append(name)
    hashes = function_hashes()
    tests_digest = tree_digest(REPO / "tests")
    tests = tests_digest[:12]
    judged_by = None if args.unjudged_only else tests
    done = current_results(args.out, hashes, judged_by) if args.out.exists() else {}  # resume
    from mutation_report import equivalents  # (it imports this module)

    accepted, _ = equivalents(hashes)  # judged equivalent: no test can kill them
    todo = [n for n in todo if n not in done and n not in accepted]
    todo.sort(key=order_key)
    if tests_digest != tree_digest(REPO / "mutants" / "tests"):  # judge with today's tests
        shutil.rmtree(REPO / "mutants" / "tests", ignore_errors=True)
        shutil.copytree(REPO / "tests", REPO / "mutants" / "tests")
    print(f"{len(todo)} mutants to recheck ({len(done)} done before)", flush=True)
    with ThreadPoolExecutor(args.jobs) as pool, args.out.open("a") as out:
        for i, (name, state) in enumerate(
            zip(todo, pool.map(lambda n: recheck(n, args.timeout_s), todo), strict=True), 1
        ):
            out.write(f"{name}: {state} @{hashes.get(function_of(name), '')} #{tests}\n")
            out.flush()
            print(f"{i}/{len(todo)} {name}: {state}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
