"""An ambiguous estimate in the recording and the printed table: its rival drawn where the
evidence report put it, its hypotheses listed with their evidence; nothing for a clear choice."""

from __future__ import annotations

import numpy as np
import rerun.chunk as rc
import trimesh

from scanbot.geometry.se3 import make_T, rpy_to_R
from scanbot.stages.results import ambiguity_lines
from scanbot.viz.hypotheses_log import hypotheses_markdown, log_rival
from scanbot.viz.rerun_log import RerunLog
from tests.viz.test_recording import columns

T_CHOSEN = make_T(rpy_to_R(np.radians([0.0, 0.0, 25.0])), np.array([0.55, 0.0, 0.03]))
T_RIVAL = make_T(rpy_to_R(np.radians([0.0, 0.0, 115.0])), np.array([0.54, 0.01, 0.03]))


def hypothesis(T, *, chosen, stage="fine", score=0.84, seen=0.0, rot=0.0, mm=0.0):
    return {"stage": stage, "from": "candidate 1" + ("" if chosen else " turned"), "T_base_obj": T.tolist(),
            "chosen": chosen, "fitness": score + seen, "rmse_mm": 0.22, "seen_through": seen, "score": score,
            "rotation_to_chosen_deg": rot, "translation_to_chosen_mm": mm}  # fmt: skip


def entry(ambiguous: bool) -> dict:
    rival = hypothesis(T_RIVAL, chosen=False, score=0.8402, seen=0.0003, rot=90.0, mm=14.1)
    rival["contest"] = {"points": 830, "supported": 3, "seen_through": 0, "net": 3, "decided": False,
                        "chosen": {"points": 846, "supported": 0, "seen_through": 0, "net": 0}}  # fmt: skip
    details = {
        "hypotheses": [hypothesis(T_RIVAL, chosen=False, stage="quick", score=0.77, rot=90.0, mm=14.1),
                       hypothesis(T_CHOSEN, chosen=True, score=0.841), rival],
        "ambiguous": ambiguous,
        "rival": rival if ambiguous else None,
    }  # fmt: skip
    return {"T_base_obj": T_CHOSEN.tolist(), "success": False, "details": details}


def test_the_rival_is_drawn_at_its_pose_and_a_clear_choice_draws_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv("CI", "1")
    mesh = trimesh.creation.box((0.12, 0.11, 0.05))
    rlog = RerunLog(tmp_path / "r.rrd")
    assert np.array_equal(log_rival(rlog, "ppf", "multi", entry(True), mesh, last_frame=9), T_RIVAL)
    assert log_rival(rlog, "pca", "multi", entry(False), mesh, last_frame=9) is None
    rlog.close()
    chunks = list(rc.RrdReader(tmp_path / "r.rrd").stream())
    placed = columns(chunks, "/world/estimates/ppf/multi_rival")
    translation = next(v for k, v in placed.items() if k.endswith("translation"))
    assert np.allclose(translation[0], T_RIVAL[:3, 3])
    strips = next(v for k, v in columns(chunks, "/world/estimates/ppf/multi_rival/edges").items()
                  if k.endswith("strips"))  # fmt: skip
    assert len(strips[0]) == 12  # a box's twelve feature edges
    assert not any(c.entity_path.startswith("/world/estimates/pca") for c in chunks)
    log = " ".join(str(v) for v in columns(chunks, "/log").values())
    assert "ppf multi: ambiguous: a pose 90.0 deg / 14.1 mm away" in log and "pca" not in log


def test_the_hypotheses_table_and_the_printed_warning_name_the_tie():
    table = hypotheses_markdown(entry(True))
    rows = [line for line in table.splitlines() if line.startswith("| candidate")]
    assert len(rows) == 3 and sum("**chosen**" in r for r in rows) == 1
    assert "| 0.8402 | 90.0 / 14.1 | 3 / 0 (undecided) |" in rows[2] and "**Ambiguous**" in table
    assert rows[1].endswith("|  |")  # the chosen pose is contested by others, not against itself
    assert "**Ambiguous**" not in hypotheses_markdown(entry(False))
    assert hypotheses_markdown({"details": {"frames": [0]}}) == ""  # LINE-2D's RANSAC ranks no ICP poses

    payload = {"estimators": {"ppf": {"single": entry(False), "multi": entry(True)}}}
    (line,) = ambiguity_lines(payload)
    assert line.startswith("ppf multi: ambiguous: a pose 90.0 deg / 14.1 mm away")
    assert "score 0.840, the chosen 0.841, fine ICP" in line
