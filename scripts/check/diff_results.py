"""Compare two results.json files bit for bit, timings aside.

    python scripts/check/diff_results.py out/before/results.json out/after/results.json

Keys that hold wall-clock times (``time_s`` and every key ending in ``_s`` that names a duration)
are skipped; everything else, floats included, must be equal exactly. Prints each difference with
its dotted path and exits 1 when there is any.
"""

from __future__ import annotations

import argparse
import json
import sys

TIMING_KEYS = {"time_s", "ransac_s", "template_build_s", "match_time_per_frame_s", "load_time_s", "timings"}
TIMING_SUFFIXES = ("_time_s", "time_per_frame_s")


def is_timing(key: str) -> bool:
    return key in TIMING_KEYS or key.endswith(TIMING_SUFFIXES)


def differences(a, b, path: str = "", ignore: frozenset[str] = frozenset()) -> list[str]:
    if path in ignore:
        return []
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in sorted(set(a) | set(b)):
            sub = f"{path}.{key}" if path else key
            if is_timing(key) or sub in ignore:
                continue
            if key not in a:
                out.append(f"{sub}: only in the second")
            elif key not in b:
                out.append(f"{sub}: only in the first")
            else:
                out.extend(differences(a[key], b[key], sub, ignore))
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: {len(a)} items vs {len(b)}"]
        return [
            d
            for i, (x, y) in enumerate(zip(a, b, strict=True))
            for d in differences(x, y, f"{path}[{i}]", ignore)
        ]
    if a != b or type(a) is not type(b):
        return [f"{path}: {a!r} != {b!r}"]
    return []


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("first")
    parser.add_argument("second")
    parser.add_argument("--ignore", action="append", default=[], help="a dotted path to skip (repeatable)")
    args = parser.parse_args()
    with open(args.first) as f1, open(args.second) as f2:
        diffs = differences(json.load(f1), json.load(f2), ignore=frozenset(args.ignore))
    for d in diffs:
        print(d)
    print(f"{len(diffs)} difference(s)" if diffs else "identical (timings aside)")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
