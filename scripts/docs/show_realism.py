"""One frame of the default scan under both presets: the colour images, and the realistic depth's
error against the rendered truth beside the device's distortion pattern (docs/realism.md).

    python scripts/docs/show_realism.py [--frame 70] [--out docs/realism/frames.png]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from scanbot.config import load_scenario  # noqa: E402
from scanbot.sim.scan import Scanner  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def frame_of(scenario, index: int):
    """The noisy frame ``index`` and the exact depth rendered at the same instant."""
    scanner = Scanner(scenario)
    for frame in scanner.frames():
        if frame.index == index:
            break
    return scanner, frame


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frame", type=int, default=70)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "realism" / "frames.png")
    args = ap.parse_args()
    ideal = load_scenario(ROOT / "scenes" / "default.yaml")
    real = load_scenario(ROOT / "scenes" / "default.yaml", settings=["preset=realistic"])
    _, f_ideal = frame_of(ideal, args.frame)
    scanner, f_real = frame_of(real, args.frame)
    # the exact depth of the realistic frame: render its scene again, without noise
    off = dataclasses.replace(
        real.noise.depth,
        axial=False,
        lateral=False,
        quantization=False,
        edge_dropout=False,
        grazing_dropout=False,
        distortion_m=0.0,
        flying_pixels=0.0,
    )
    exact = real.replace(noise=dataclasses.replace(real.noise, depth=off))  # same motion, same instant
    _, f_exact = frame_of(exact, args.frame)
    err_mm = np.where(
        (f_real.depth_m > 0) & (f_exact.depth_m > 0), (f_real.depth_m - f_exact.depth_m) * 1000, np.nan
    )
    z_m = real.trajectory.standoff_m  # the pattern at the scan's distance (it scales as z^2)
    pattern_mm = scanner.device.distortion_pattern * real.noise.depth.distortion_m * z_m**2 * 1000

    fig, ax = plt.subplots(2, 2, figsize=(11, 8.2))
    ax[0, 0].imshow(f_ideal.rgb)
    ax[0, 0].set_title("ideal: colour")
    ax[0, 1].imshow(f_real.rgb)
    ax[0, 1].set_title("realistic: colour (grey table, glossier PVC)")
    lim = float(np.nanpercentile(np.abs(err_mm), 99))
    im = ax[1, 0].imshow(err_mm, cmap="coolwarm", vmin=-lim, vmax=lim)
    ax[1, 0].set_title("realistic: depth - exact depth (mm)")
    fig.colorbar(im, ax=ax[1, 0], fraction=0.035, label="mm")
    im = ax[1, 1].imshow(pattern_mm, cmap="coolwarm")
    ax[1, 1].set_title(f"the device's fixed distortion at {z_m:g} m (mm)")
    fig.colorbar(im, ax=ax[1, 1], fraction=0.035, label="mm")
    for a in ax.ravel():
        a.set_xlabel("u (px)")
        a.set_ylabel("v (px)")
    fig.suptitle(f"default scan, frame {args.frame}", fontsize=11)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=100)
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
