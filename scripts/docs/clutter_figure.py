"""The figure of docs/clutter.md: a cluttered frame, its instance mask and what each segmentation
takes as the target.

    python scripts/docs/clutter_figure.py [--scene scenes/clutter_pvc_junction_box.yaml]
        [--seed 0] [--frame 50] [--out docs/clutter/frame.png]

Scans the scene (default: the junction box in a bin under five other parts) into a temporary
folder and draws frame ``--frame``: the colour image, the simulator's instance mask (the target
red) with its visib_fract, and the target mask of ``segmentation.method: colour``, ``depth`` and
``truth``, each with its IoU against the target's visible pixels (the masks before the views
erode them, as results.json's ``segmentation`` judges them).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from scanbot.cli import main as scanbot
from scanbot.config import SegmentationSpec, load_scenario
from scanbot.perception.segment import mask_iou
from scanbot.perception.views import ViewSource
from scanbot.scan_io import load_scan

ROOT = Path(__file__).resolve().parents[2]
PALETTE = np.array([[0, 0, 0], [230, 60, 60], [70, 190, 90], [70, 110, 230], [230, 190, 50], [190, 80, 200],
                    [80, 200, 200], [240, 240, 240]], np.uint8)  # fmt: skip


def panel(image: np.ndarray, title: str) -> Image.Image:
    im = Image.fromarray(image).resize((480, 360))
    ImageDraw.Draw(im).rectangle((0, 0, 480, 22), fill=(0, 0, 0))
    ImageDraw.Draw(im).text((6, 5), title, fill=(255, 255, 255))
    return im


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "clutter" / "frame.png")
    parser.add_argument("--scene", type=Path, default=ROOT / "scenes" / "clutter_pvc_junction_box.yaml")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--frame", type=int, default=50)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="clutter_figure-") as tmp:  # the scan is drawn from, then dropped
        draw(args, Path(tmp))


def draw(args, tmp: Path) -> None:
    sets = ["--set", f"seed={args.seed}"]
    if scanbot(["scan", str(args.scene), *sets, "--out", str(tmp / "scan"), "--quiet"]):
        raise SystemExit("the scan failed")
    scan = load_scan(tmp / "scan")
    frame = scan.load_frame(args.frame)
    entry = scan.frames[args.frame]
    scenario = load_scenario(args.scene, settings=[f"seed={args.seed}"])
    truth = frame.truth_mask & (frame.depth_m > 0)
    T_tool_cam = np.asarray(scan.meta["T_tool_cam_true"])
    masks = {}
    for method in ("colour", "depth", "truth"):  # each segmentation's own mask, before the erosion
        views = ViewSource.of_scan(scan, T_tool_cam=T_tool_cam, segmentation=SegmentationSpec(method=method),
                                   reconstruction=scenario.reconstruction)  # fmt: skip
        seen = views.view(args.frame).segmentation()
        masks[method] = np.zeros_like(truth) if seen is None else seen[4]
    shown = []
    for method, tint in (("colour", (255, 160, 0)), ("depth", (60, 200, 220)), ("truth", (230, 60, 60))):
        im = frame.rgb.copy()
        im[masks[method]] = (0.45 * im[masks[method]] + 0.55 * np.array(tint)).astype(np.uint8)
        shown.append(panel(im, f"segmentation.method: {method}, IoU {mask_iou(masks[method], truth):.2f}"))
    panels = [
        panel(frame.rgb, f"{scenario.name}, seed {args.seed}, frame {args.frame}: the {scan.target['model']} among {len(scan.meta['objects']) - 1} others"),
        panel(PALETTE[np.minimum(frame.mask, 7)], f"instance mask (target red), visib_fract {entry['visib_fract']:.2f}"),
        *shown,
    ]  # fmt: skip
    sheet = Image.new("RGB", (1440, 720))
    for k, p in enumerate(panels):
        sheet.paste(p, ((k % 3) * 480, (k // 3) * 360))
    legend = [
        "IoU: each method's mask against the target's",
        "visible pixels with depth (instance mask).",
        "",
        "colour: the largest bright blob",
        "depth: above the table, split at depth steps",
        "       and folds; the fragment under the image",
        "       centre, joined by the fragments next to",
        "       it while it stays the target's size",
        "truth: the instance mask itself",
    ]
    ImageDraw.Draw(sheet).multiline_text((980, 400), "\n".join(legend), fill=(230, 230, 230), spacing=8)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    sheet.quantize(256).save(args.out)
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
