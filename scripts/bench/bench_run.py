"""The main job's speed against the render yardstick, measured in the same script run.

    python scripts/bench/bench_run.py [--scenario scenes/default.yaml] [--repeats 3]

1. The yardstick: a plain ``mujoco.Renderer`` RGB pass + depth pass of example-robot-data's UR5
   (collision meshes) and a box at 640x480, as ../shared/tools/render_yardstick.py measures it
   (re-implemented here so that the benchmark runs on its own), in ms per frame; times the
   scan's frame count gives the render time of the scan.
2. ``import scanbot.cli, scanbot.commands`` in a fresh interpreter (what every command pays).
3. ``scanbot run SCENARIO`` into a new --out, every estimator and fusion strategy, caches warm
   (LINE-2D templates, PPF table, hand-eye calibration from the user cache; a warm-up run fills
   them; scanbot's bytecode compiled, as ``make setup`` does), as a subprocess: its wall time,
   the median of --repeats.
4. The per-stage breakdown of that run (results.json's "timings") and the ratio of the whole
   run to the yardstick.
The run and the per-stage figures are of the checkout this interpreter's venv installed
(editable: its ``scanbot`` command and ``import scanbot``), whichever checkout the script is
started from: compare checkouts with scripts/bench/bench_interleaved.py, which runs each from its own
directory.
Targets (issue 12): whole run <= 1.2 x the yardstick render of the scan; import <= 1 s; per
stage: PCA + ICP <= 10 ms, PPF + ICP <= 50 ms on the reconstruction, each fusion <= 100 ms,
LINE-2D <= 15 ms per frame, reconstruction of 15 keyframes <= 1 s.
"""

from __future__ import annotations

import argparse
import importlib.util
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

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from yardstick import yardstick_ms  # noqa: E402


def import_s() -> float:
    code = "import time; t = time.perf_counter(); import scanbot.cli, scanbot.commands; print(time.perf_counter() - t)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    return float(out.stdout.strip())


def run_once(scenario: Path, out: Path, env: dict) -> tuple[float, dict]:
    scanbot = Path(sys.executable).parent / "scanbot"
    t0 = time.perf_counter()
    subprocess.run([str(scanbot), "run", str(scenario), "--out", str(out), "--quiet"], check=True, env=env,
                   stdout=subprocess.DEVNULL, cwd=ROOT)  # fmt: skip
    wall = time.perf_counter() - t0
    return wall, json.loads((out / "results.json").read_text())


def isolated_stage_times(run_dir: Path, scenario_path: Path) -> dict[str, float]:
    """Each stage alone, on one core's worth of work, on the data of a finished run: the figures
    the per-stage targets speak of (in the run they overlap and share the two cores)."""
    from scanbot.calibration import load_handeye
    from scanbot.config import load_scenario
    from scanbot.estimators import EstimatorContext, get_estimator_class, model_cloud
    from scanbot.models import get_model
    from scanbot.perception.views import ViewSource
    from scanbot.scan_io import load_scan
    from scanbot.stages.estimate import EstimationSetup, fuse
    from scanbot.stages.reconstruct import reconstruct_scan
    from scanbot.stages.results import Truth

    sc = load_scenario(scenario_path)
    scan = load_scan(run_dir / "scan")
    scan.kept = {i: (f.rgb, np.rint(f.depth_m / 1e-4).astype(np.uint16), f.mask) for i, f in ((i, scan.load_frame(i)) for i in range(len(scan.frames)))}  # fmt: skip
    handeye = load_handeye(run_dir / "calibration" / "handeye.json")
    out: dict[str, float] = {}
    stage, fusion = [], []
    for _ in range(3):  # the first pays for open3d's import and warm caches
        t0 = time.perf_counter()
        rec = reconstruct_scan(scan, handeye, calibration=sc.calibration, segmentation=sc.segmentation,
                               reconstruction=sc.reconstruction)  # fmt: skip
        stage.append(time.perf_counter() - t0)
        fusion.append(rec.report["reconstruction_time_s"])
    out["reconstruction stage (load, fuse, report)"] = statistics.median(stage)
    out["reconstruction of the 15 keyframes"] = statistics.median(fusion)
    setup = EstimationSetup.of(sc)
    info = get_model(scan.target["model"])
    model = model_cloud(info, setup.estimation.model_spacing_m)
    context = EstimatorContext(scan.intrinsics, setup.standoff_m)
    views = ViewSource.of_scan(scan, T_tool_cam=rec.T_tool_cam, segmentation=sc.segmentation,
                               reconstruction=sc.reconstruction, loaded=rec.keyframes)  # fmt: skip
    truth = Truth.of(scan, model, scan.keyframes[len(scan.keyframes) // 2])
    from scanbot.fusion import ViewEstimates

    for name in setup.estimation.estimators:
        est = get_estimator_class(name)(setup.estimators[name], model=model, context=context)
        if est.multi_view == "reconstruction":
            times = []
            for _ in range(5):
                times.append(est.estimate_cloud(rec.cloud).time_s)
            out[f"{name} + ICP on the reconstruction"] = statistics.median(times)
        indices = scan.keyframes if est.views == "keyframes" else range(len(scan.frames))
        t0 = time.perf_counter()
        per_view = [(i, views.view(i), est.estimate_view(views.view(i))) for i in indices]
        out[f"{name} per view"] = (time.perf_counter() - t0) / len(per_view)
        view_estimates = [
            ViewEstimates(
                i, v.time_s, v.T_base_cam, [(T, float(np.clip(s, 0, 1))) for T, s in e.candidates[:3]]
            )
            for i, v, e in per_view
        ]
        for strategy in setup.estimation.fusion:
            out[f"fusion {name} + {strategy}"] = statistics.median(
                fuse(strategy, view_estimates, setup, truth)["time_s"] for _ in range(7)
            )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=ROOT / "scenes" / "default.yaml")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    env = {**os.environ, "CI": "1"}
    # scanbot's bytecode, as ``make setup`` compiles it (PYTHONDONTWRITEBYTECODE is set here)
    package = importlib.util.find_spec("scanbot").submodule_search_locations[0]  # the installed one
    subprocess.run([sys.executable, "-m", "compileall", "-q", package], check=True)
    work = Path(tempfile.mkdtemp(prefix="bench_run-"))
    try:
        run_once(args.scenario, work / "warmup", env)  # templates, PPF table, calibration cached
        runs, yard = [], []
        imports = [import_s() for _ in range(3)]
        for k in range(args.repeats):
            yard.append(yardstick_ms())
            runs.append(run_once(args.scenario, work / f"run{k}", env))
        yard.append(yardstick_ms())
        # the largest process the runs had (the main process or its estimation worker), before
        # this process computes anything of its own; children's peaks only, waited-for ones
        peak_rss_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        alone = isolated_stage_times(work / "run0", args.scenario)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    walls = [w for w, _ in runs]
    k = walls.index(sorted(walls)[len(walls) // 2])
    wall, results = runs[k]
    from scanbot.config import load_scenario

    n_frames = load_scenario(args.scenario).trajectory.frames
    ystick = statistics.median(yard)
    render_s = ystick * n_frames / 1000
    print(
        f"yardstick: {ystick:.1f} ms/frame (runs: {', '.join(f'{y:.1f}' for y in yard)}); x {n_frames} frames = {render_s:.2f} s"
    )
    print(f"import scanbot.cli + scanbot.commands: {statistics.median(imports):.2f} s (median of 3)")
    print(f"scanbot run {args.scenario.name}: {wall:.2f} s wall (median of {', '.join(f'{w:.2f}' for w in walls)}), "
          f"{wall / render_s:.2f} x the yardstick (target <= 1.2)")  # fmt: skip
    print(f"peak RSS of its largest process: {peak_rss_mb:.0f} MB")
    t = results["timings"]
    print("\nstage                          s")
    for key, value in t.items():
        print(f"  {key:<28}{value:7.3f}")
    rest = wall - sum(
        v
        for key, v in t.items()
        if key in ("check_s", "calibration_s", "scan_s", "reconstruction_s", "estimation_s")
    )
    print(f"  {'startup, imports, writing':<28}{rest:7.3f}")
    print("\nper-stage targets, each stage alone on the run's data")
    targets = {
        "pca + ICP on the reconstruction": 0.010,
        "ppf + ICP on the reconstruction": 0.050,
        "line2d per view": 0.015,
        "reconstruction of the 15 keyframes": 1.0,
    }
    for label, value in alone.items():
        target = targets.get(label, 0.100 if label.startswith("fusion") else None)
        unit, scale = ("s", 1.0) if label.startswith("reconstruction") else ("ms", 1000.0)
        verdict = (
            ""
            if target is None
            else f"target <= {target * scale:g} {unit}  {'ok' if value <= target else 'NOT MET'}"
        )
        print(f"  {label:<46}{value * scale:9.1f} {unit:<3} {verdict}")
    imp = statistics.median(imports)
    print(f"  {'import':<46}{imp:9.2f} s   target <= 1 s  {'ok' if imp <= 1 else 'NOT MET'}")


if __name__ == "__main__":
    main()
