"""What a recording shows of an estimate's ranked hypotheses (scanbot.estimators.refine's
evidence_report): the multi-view estimate's hypotheses with their evidence in the estimator's
tab, and an ambiguous estimate's rival pose in 3D, as amber edges beside the estimate."""

from __future__ import annotations

import numpy as np

from scanbot.estimators.hypotheses import AMBIGUOUS_MARGIN
from scanbot.viz.outline import EdgeModel
from scanbot.viz.rerun_log import BASE_FRAME, RerunLog, rr, transform

RIVAL = (255, 190, 40)  # the pose an ambiguous estimate tied with
RIVAL_TEXT = (255, 215, 120)  # its label's text: the amber, lighter, readable on the dark box


def log_rival(rlog: RerunLog, name: str, mode: str, e: dict, mesh, last_frame: int) -> np.ndarray | None:
    """An ambiguous estimate's rival (a distinct pose its ranking tied with: evidence_report of
    scanbot.estimators.refine), drawn as amber edges beside the estimate, with a warning saying so.
    Returns the rival's T_base_obj, or None for an estimate that is not ambiguous."""
    details = e.get("details") or {}
    rival = details.get("rival")
    if not details.get("ambiguous") or rival is None:
        return None
    path, frame = f"world/estimates/{name}/{mode}_rival", f"estimate_{name}_{mode}_rival"
    rlog.log(path, transform(np.asarray(rival["T_base_obj"]), BASE_FRAME, frame), static=True)
    # its feature edges, not a mesh: the rival often lies where the truth's opaque model does
    edges = EdgeModel.of(mesh)
    segments = edges.vertices[edges.edges[edges.sharp]]
    rlog.log(
        f"{path}/edges",
        rr.CoordinateFrame(frame),
        rr.LineStrips3D(
            segments, colors=RIVAL, radii=0.0006, labels=[f"{name} {mode}: rival"], show_labels=False
        ),
        static=True,
    )
    rlog.text(
        f"{name} {mode}: ambiguous: a pose {rival['rotation_to_chosen_deg']:.1f} deg / "
        f"{rival['translation_to_chosen_mm']:.1f} mm away (amber) explains the views nearly as well "
        f"(fitness {rival['fitness']:.4f}, seen through {_share(rival['seen_through'])})",
        level="WARN",
        frame=last_frame,
    )
    return np.asarray(rival["T_base_obj"])


def _share(value: float | None) -> str:
    return "not judged" if value is None else f"{value:.4f}"


def hypotheses_markdown(multi: dict) -> str:
    """The multi-view estimate's ranked hypotheses with their evidence (none for an estimator that
    ranks no ICP hypotheses), and whether the choice was ambiguous."""
    details = multi.get("details") or {}
    if "hypotheses" not in details:
        return ""
    rows = [
        "| hypothesis | ICP | fitness | seen through | score | from the chosen (deg / mm) | contest: its / chosen |",
        "|---|---|---|---|---|---|---|",
    ]
    for h in details["hypotheses"]:
        mark = " **chosen**" if h["chosen"] else ""
        c = h.get("contest")
        contest = (
            "" if c is None else f"{c['net']} / {c['chosen']['net']}{'' if c['decided'] else ' (undecided)'}"
        )
        rows.append(
            f"| {h['from']}{mark} | {h['stage']} | {h['fitness']:.4f} | {_share(h['seen_through'])} | "
            f"{h['score']:.4f} | {h['rotation_to_chosen_deg']:.1f} / {h['translation_to_chosen_mm']:.1f} | "
            f"{contest} |"
        )
    verdict = (
        f"**Ambiguous**: a distinct pose (amber in 3D) scored within {AMBIGUOUS_MARGIN} of the chosen "
        "one, and no contest decided between them."
        if details.get("ambiguous")
        else f"No distinct pose scored within {AMBIGUOUS_MARGIN} of the chosen one."
    )
    return (
        "Multi view: the hypotheses ICP judged (score: fitness less the share of the seen side "
        "the depth images saw through; contest: for a pose tied with the chosen one, the depth "
        "images' supported less seen-through hits on the surface each has and the other lacks)."
        "\n\n" + "\n".join(rows) + f"\n\n{verdict}\n\n"
    )
