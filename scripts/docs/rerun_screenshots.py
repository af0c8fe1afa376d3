"""Screenshots of a recording in the Rerun viewer (headless, software Vulkan) at a given frame with
given tabs open, for docs/rerun.md; and what the viewer reports: each view's problems (broken
transform paths) and its warnings.

    python scripts/docs/rerun_screenshots.py out/default.rrd --out docs/rerun \\
        --shot first:70 --shot ppf-fusion:100:ppf --shot masks:70:"masks (truth, segmentation)|log"

A shot is NAME:FRAME[:TAB|TAB...]: the tabs (view names of the stored layout) to bring to the
front. Needs `apt-get install mesa-vulkan-drivers libvulkan1`. Writes NAME.png per shot and
reports.txt with every view's reports and the viewer's warnings.
"""

from __future__ import annotations

import argparse
import copy
import os
import sys
import time
from pathlib import Path

LAVAPIPE = "/usr/share/vulkan/icd.d/lvp_icd.x86_64.json"


def with_tabs(blueprint: dict, tabs: list[str]) -> dict:
    """The layout with the named views (or named containers: an estimator's tab) brought to the
    front of their tab containers."""
    bp = copy.deepcopy(blueprint)
    names = {
        path: (v.get("ViewBlueprint") or v.get("ContainerBlueprint") or {}).get("display_name")
        for path, v in bp.items()
    }
    for value in bp.values():
        container = value.get("ContainerBlueprint")
        if container and container.get("container_kind") == "Tabs":
            for child in container.get("contents", []):
                if names.get(child) in tabs:
                    container["active_tab"] = child
    return bp


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rrd", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--shot", action="append", required=True, help="NAME:FRAME[:TAB|TAB...]")
    ap.add_argument(
        "--wait", type=float, default=20.0, help="seconds per shot to let the viewer load and draw"
    )
    ap.add_argument("--port", type=int, default=9878)
    args = ap.parse_args()
    if not Path(LAVAPIPE).exists():
        print("software Vulkan missing: apt-get install -y mesa-vulkan-drivers libvulkan1", file=sys.stderr)
        return 2
    os.environ.setdefault("WGPU_BACKEND", "vulkan")
    os.environ.setdefault("VK_ICD_FILENAMES", LAVAPIPE)
    os.environ["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"
    from rerun.experimental import ViewerClient

    args.out.mkdir(parents=True, exist_ok=True)
    viewer = ViewerClient.spawn(headless=True, port=args.port, hide_welcome_screen=True)
    reports: list[str] = []
    try:
        for shot, spec in enumerate(args.shot):
            name, frame, *rest = spec.split(":", 2)
            # the viewer streams a file's chunks to the views it shows; a tab brought forward
            # later never gets its data, so each shot opens the file with its own layout
            if shot:
                viewer.close("all")
            viewer.open(str(args.rrd.resolve()))
            time.sleep(3)
            stored = viewer.get_blueprint().blueprint
            viewer.set_blueprint(with_tabs(stored, rest[0].split("|") if rest else []), of="recording")
            viewer.set_time("frame", sequence=int(frame))
            time.sleep(args.wait)
            # once more: a recording still streaming in can move the time cursor to its end
            viewer.set_time("frame", sequence=int(frame))
            time.sleep(3)
            viewer.save_screenshot(str(args.out / f"{name}.png"))
            for view in viewer.get_state().views:
                for report in view.reports:
                    reports.append(f"{name}: view '{view.name}': {report.severity}: {report.summary}")
        logs = [str(e) for e in viewer.get_logs() if getattr(e, "level", "") in ("WARN", "ERROR")]
        logs = [line for line in logs if "oftware rasterizer" not in line]  # this machine has no GPU
        lines = reports + [f"viewer: {line}" for line in logs]
        (args.out / "reports.txt").write_text(
            "\n".join(lines) + "\n" if lines else "no view reports, no warnings\n"
        )
        print("\n".join(lines) or "no view reports, no warnings")
    finally:
        viewer.quit()
    print(f"screenshots in {args.out}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
