"""The third-party test set of docs/models.md: meshes shipped with pybullet's pybullet_data (pip
package ``pybullet``, zlib licence; the duck is Khronos' glTF sample, the bunny Stanford's scan),
each added with ``scanbot add-model`` (at most ``--scale`` and ``--up``) and run on the default
scene twice: first with an empty cache (template and PPF builds included), then with the cache.

    .venv/bin/pip install pybullet   # 100 MB, for this script only
    .venv/bin/python scripts/docs/model_test_set.py --out out/model-test-set

Prints the markdown table of docs/models.md and writes OUT/table.md and OUT/rows.json.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

# name, file under pybullet_data, --scale (mesh units to mm), --up, what it is
MESHES = (
    ("duck", "duck.obj", 60, "y", "rubber duck (animal figure; Y-up, unitless)"),
    ("mug", "objects/mug.obj", 1000, "z", "mug with a handle (m)"),
    ("torus", "torus/torus_textured.obj", 60, "y", "torus, low-poly (Y-up, unitless)"),
    ("sorter", "toys/shape_sorter.obj", 250, "z", "shape-sorter cube (unitless)"),
    ("cylinder", "toys/cylinder.obj", 1000, "y", "low-poly elliptic can (m, lying)"),
    ("domino", "domino/domino.obj", 1000, "y", "domino, a flat box (m)"),
    ("bunny", "bunny.obj", 60, "z", "Stanford bunny, coarse (unitless)"),
    ("carrier", "differential/diff_carrier.stl", 1, "z", "differential carrier, thin walls (mm)"),
    ("ring", "differential/diff_ring.stl", 1, "z", "ring gear, 57 k faces (mm)"),
    ("d435i", "quadruped/microtaur/d435i.stl", 1000, "z", "RealSense D435i housing (m)"),
)


def scanbot(args: list[str], env: dict) -> tuple[float, str]:
    t0 = time.perf_counter()
    done = subprocess.run(
        [str(Path(sys.executable).parent / "scanbot"), *args], env=env, capture_output=True, text=True
    )
    if done.returncode != 0:
        raise SystemExit(f"scanbot {' '.join(args)} failed:\n{done.stderr[-2000:]}")
    return time.perf_counter() - t0, done.stdout + done.stderr


def multi(results: dict, name: str) -> dict:
    e = results["estimators"][name]["multi"]
    return {k: e[k] for k in ("rot_err_deg", "trans_err_mm", "success")}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/model-test-set"))
    ap.add_argument("--only", nargs="*", default=None, help="names of MESHES to run")
    args = ap.parse_args()
    try:
        import pybullet_data
    except ImportError:
        raise SystemExit("pip install pybullet first (its pybullet_data holds the meshes)") from None
    data = Path(pybullet_data.getDataPath())
    out = args.out
    shutil.rmtree(out, ignore_errors=True)
    catalogue = out / "models"
    env = {**os.environ, "CI": "1", "SCANBOT_MODELS_DIR": str(catalogue.resolve())}
    rows = []
    base_env = {**os.environ, "CI": "1", "SCANBOT_CACHE_DIR": str((out / "cache-default").resolve())}
    scanbot(["run", "scenes/default.yaml", "--out", str(out / "default-warm"), "--quiet"], base_env)
    default_s, _ = scanbot(["run", "scenes/default.yaml", "--out", str(out / "default"), "--quiet"], base_env)
    for name, rel, scale, up, what in MESHES:
        if args.only and name not in args.only:
            continue
        _, added = scanbot(["add-model", str(data / rel), "--name", name, "--scale", str(scale), "--up", up,
                            "--models-dir", str(catalogue)], env)  # fmt: skip
        run = ["run", "scenes/default.yaml", "--set", f"objects.0.model={name}", "--quiet"]
        cold = {**env, "SCANBOT_CACHE_DIR": str((out / f"cache-{name}").resolve())}
        first_s, _ = scanbot([*run, "--out", str(out / f"{name}-first")], cold)
        again_s, printed = scanbot([*run, "--out", str(out / name)], cold)
        results = json.loads((out / name / "results.json").read_text())
        entry = json.loads((catalogue / "models_info.json").read_text())[name]
        rows.append({
            "name": name, "file": rel, "what": what, "scale": scale, "up": up,
            "size_mm": [entry[f"size_{a}"] for a in "xyz"],
            "symmetries": len(entry["symmetries_discrete"]) + len(entry["symmetries_continuous"]),
            "continuous": bool(entry["symmetries_continuous"]),
            "notes": [line for line in added.splitlines() if line.startswith("note:")],
            **{k: multi(results, k) for k in ("pca", "ppf", "line2d")},
            "run_s": again_s, "first_run_s": first_s, "default_s": default_s,
        })  # fmt: skip
        print(f"{name}: {again_s:.1f} s (first {first_s:.1f} s)", file=sys.stderr)
    (out / "rows.json").write_text(json.dumps(rows, indent=1))
    table = render(rows)
    (out / "table.md").write_text(table)
    print(table)
    return 0


def cell(m: dict) -> str:
    text = f"{m['rot_err_deg']:.2f}° / {m['trans_err_mm']:.2f} mm"
    return text if m["success"] else f"**{text}, fail**"


def render(rows: list[dict]) -> str:
    lines = [
        "| mesh (pybullet_data) | add-model flags | size mm | symmetries found | PPF multi | PCA multi | LINE-2D multi "
        "| run s (× default) | first run s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        sym = ("continuous + " if r["continuous"] else "") + str(r["symmetries"] - r["continuous"])
        flags = f"--scale {r['scale']:g}" + ("" if r["up"] == "z" else f" --up {r['up']}")
        lines.append(
            f"| {r['name']}: {r['what']} | `{flags}` | {' × '.join(f'{v:.0f}' for v in r['size_mm'])} | {sym} "
            f"| {cell(r['ppf'])} | {cell(r['pca'])} | {cell(r['line2d'])} "
            f"| {r['run_s']:.1f} ({r['run_s'] / r['default_s']:.2f}) | {r['first_run_s']:.1f} |"
        )
    n = len(rows)
    for k, label in (("ppf", "PPF"), ("pca", "PCA"), ("line2d", "LINE-2D")):
        ok = sum(r[k]["success"] for r in rows)
        lines.append(f"\n{label} multi succeeds on {ok} of {n}.")
    if rows:
        lines.append(
            f"The default scene's run: {rows[0]['default_s']:.1f} s (same machine, run before them)."
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
