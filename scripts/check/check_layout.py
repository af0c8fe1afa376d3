"""Check scanbot's layout: no import cycle (module- or function-level imports alike), imports only
down the layers of DESIGN.md, and no module over the line limit.

    python scripts/check/check_layout.py          # prints the import graph's violations; exit 1 if any

Run by ``make lint`` and by tests/test_layout.py.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2] / "scanbot"
MAX_LINES = 400
# bottom to top: a module may import its own layer or those below, never above
LAYERS = (
    ("scanbot", "scanbot.errors", "scanbot.io", "scanbot.progress", "scanbot.timing"),
    ("scanbot.config",),
    ("scanbot.geometry",),
    ("scanbot.models", "scanbot.robot_description", "scanbot.scenario_models"),
    ("scanbot.kinematics", "scanbot.sim", "scanbot.scan_io", "scanbot.calibration"),
    ("scanbot.perception",),
    ("scanbot.estimators", "scanbot.fusion"),
    ("scanbot.evaluation",),
    ("scanbot.viz",),
    ("scanbot.stages", "scanbot.bop", "scanbot.rosbag"),
    ("scanbot.experiments", "scanbot.commands", "scanbot.add_model"),
    ("scanbot.cli", "scanbot.cli_parser"),
)


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def layer_of(name: str) -> int:
    best, depth = None, -1
    for i, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            if (name == prefix or name.startswith(prefix + ".")) and prefix.count(".") > depth:
                best, depth = i, prefix.count(".")
    if best is None:
        raise SystemExit(f"{name} is in no layer of scripts/check/check_layout.py: add it there")
    return best


def imports_of(name: str, path: Path, known: set[str]) -> set[str]:
    """scanbot modules whose code runs when ``name`` imports what it imports: the targets, and
    the packages above them that ``name`` is not inside (their __init__ runs too)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        targets = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(
                    package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else [])
                )
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
        for target in targets:
            if not target.startswith("scanbot"):
                continue
            parts = target.split(".")
            for i in range(1, len(parts) + 1):
                step = ".".join(parts[:i])
                if step in known and step != name and not (name == step or name.startswith(step + ".")):
                    out.add(step)
    return out


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def problems() -> list[str]:
    mods = modules()
    graph = {name: imports_of(name, path, set(mods)) for name, path in mods.items()}
    found = []
    for comp in cycles(graph):
        found.append("import cycle: " + " <-> ".join(comp))
    for name, targets in sorted(graph.items()):
        for target in sorted(targets):
            if layer_of(target) > layer_of(name):
                found.append(f"{name} imports {target}, a layer above it (see LAYERS)")
    for path in sorted(mods.values()):
        lines = len(path.read_text().splitlines())
        if lines > MAX_LINES:
            found.append(f"{path.relative_to(ROOT.parent)} has {lines} lines (limit {MAX_LINES})")
    return found


def main() -> int:
    found = problems()
    for p in found:
        print(p)
    print(
        f"{len(modules())} modules: "
        + (f"{len(found)} problem(s)" if found else "no cycle, layers respected, none over the limit")
    )
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
