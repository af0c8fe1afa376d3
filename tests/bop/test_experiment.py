"""An experiment as a BOP dataset (``export-bop EXP_DIR``), and an external method's results on it
as rows of compare's summary (``compare --bop-results``): a method that copies scanbot's own PPF
single-view estimates must get PPF's row."""

from __future__ import annotations

import json

import numpy as np
import pytest

from scanbot.bop.results_csv import HEADER, format_row
from scanbot.bop.scene import load_bop_scene
from scanbot.cli import main
from scanbot.config import scenario_from_dict
from scanbot.experiments.compare import run_compare
from scanbot.geometry.se3 import inv_T
from tests.test_cli import SMALL_RUN

FAST = {**SMALL_RUN, "estimation": {"estimators": ["ppf"], "fusion": ["ransac"]}}
STATS = ("rot_err_deg_median", "trans_err_mm_median", "add_s_mm_median", "success_rate", "ar_mssd", "ar_mspd",
         "deviation_position_m", "deviation_rotation")  # fmt: skip


@pytest.fixture(scope="module")
def experiment(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("experiment")
    scenario = scenario_from_dict(FAST, source="fast")
    run_compare([scenario], tmp / "exp", trials=2, workers=1, progress=False)
    assert main(["export-bop", str(tmp / "exp"), "--out", str(tmp / "bop"), "--quiet"]) == 0
    return scenario, tmp / "exp", tmp / "bop"


def trials(exp):
    return [json.loads(p.read_text()) for p in sorted((exp / "trials").rglob("trial_*.json"))]


def copy_of_ppf_single(exp, bop, path, *, skip_scene=None):
    """An 'external method': PPF's own single-view estimate of each trial, on that trial's
    single-view frame, in BOP19 format (in that image's true camera frame, mm)."""
    rows = []
    for scene_id, trial in enumerate(trials(exp)):
        if scene_id == skip_scene:
            continue
        scene = load_bop_scene(bop / "test" / f"{scene_id:06d}", keyframes=6)
        frame = scene.keyframes[len(scene.keyframes) // 2]
        T_cam_obj = inv_T(np.asarray(scene.frames[frame]["T_base_cam_gt"])) @ np.asarray(
            trial["estimators"]["ppf"]["single"]["T_base_obj"]
        )
        rows.append(
            format_row(scene_id, frame, 2, 0.9, T_cam_obj[:3, :3].ravel(), T_cam_obj[:3, 3] * 1000, 0.5)
        )
        rows.append(format_row(scene_id, frame, 2, 0.1, np.eye(3).ravel(), [0, 0, 500], 0.5))  # a worse guess
    path.write_text(HEADER + "\n" + "\n".join(rows) + "\n")
    return path


def test_every_trial_is_a_scene_with_its_truth(experiment):
    _, exp, bop = experiment
    export = json.loads((bop / "export.json").read_text())
    assert [(s["scene_id"], s["trial"]) for s in export["scenes"]] == [(0, 0), (1, 1)]
    assert (
        export["experiment_fingerprint"] == json.loads((exp / "experiment.json").read_text())["fingerprint"]
    )
    targets = json.loads((bop / "test_targets_bop19.json").read_text())
    assert {t["scene_id"] for t in targets} == {0, 1}
    for scene_id, trial in enumerate(trials(exp)):
        scene = load_bop_scene(bop / "test" / f"{scene_id:06d}", keyframes=6)
        np.testing.assert_allclose(scene.T_base_obj_gt, trial["T_base_obj_gt"], atol=1e-12)


def test_an_external_copy_of_ppf_gets_ppfs_row(experiment, tmp_path):
    scenario, exp, bop = experiment
    csv = copy_of_ppf_single(exp, bop, tmp_path / "copy_scanbot-test.csv")
    rows, table = run_compare(
        [scenario], exp, trials=2, workers=1, progress=False, bop_results=[csv], bop_dataset=bop
    )
    by = {(r["estimator"], r["mode"]): r for r in rows}
    ours, theirs = by[("ppf", "single")], by[("copy", "single")]
    assert theirs["trials"] == theirs["estimates"] == 2
    for key in STATS:
        assert theirs[key] == pytest.approx(ours[key], abs=1e-9), key
    assert "COPY" in table
    per_trial = json.loads((exp / "external" / "copy.json").read_text())["trials"]
    assert [t["im_id"] for t in per_trial] == [3, 3]


def test_a_trial_without_a_row_has_no_estimate(experiment, tmp_path):
    scenario, exp, bop = experiment
    csv = copy_of_ppf_single(exp, bop, tmp_path / "half_scanbot-test.csv", skip_scene=1)
    rows, _ = run_compare(
        [scenario], exp, trials=2, workers=1, progress=False, bop_results=[csv], bop_dataset=bop
    )
    (row,) = [r for r in rows if r["estimator"] == "half"]
    assert row["trials"] == 2 and row["estimates"] == 1 and row["success_rate"] <= 0.5
    per_trial = json.loads((exp / "external" / "half.json").read_text())["trials"]
    assert per_trial[1]["no_estimate_reason"] == "no row for image 3"


def test_bad_external_results_are_refused(experiment, tmp_path, capsys):
    scenario, exp, bop = experiment
    scenario_file = tmp_path / "fast.yaml"
    scenario_file.write_text(json.dumps(FAST))
    base = ["compare", str(scenario_file), "--trials", "2", "--out", str(exp), "--quiet"]
    good = copy_of_ppf_single(exp, bop, tmp_path / "copy_scanbot-test.csv")

    assert main([*base, "--bop-results", str(good)]) == 2
    assert "--bop-results and --bop-dataset go together" in capsys.readouterr().err

    clash = copy_of_ppf_single(exp, bop, tmp_path / "ppf_scanbot-test.csv")
    assert main([*base, "--bop-results", str(clash), "--bop-dataset", str(bop)]) == 2
    assert "method 'ppf' is already a row of the summary" in capsys.readouterr().err

    far = tmp_path / "far_scanbot-test.csv"
    far.write_text(good.read_text().replace("\n1,3,", "\n7,3,", 1))
    assert main([*base, "--bop-results", str(far), "--bop-dataset", str(bop)]) == 2
    assert "far_scanbot-test.csv:" in (err := capsys.readouterr().err) and "scene_id 7 is not a trial" in err

    other = tmp_path / "other"
    other.mkdir()
    (other / "export.json").write_text(json.dumps({"experiment_fingerprint": "something else", "scenes": []}))
    assert main([*base, "--bop-results", str(good), "--bop-dataset", str(other)]) == 2
    assert "is not the BOP export of this experiment" in capsys.readouterr().err


def test_an_experiment_without_its_calibration_is_not_exported(experiment, tmp_path, capsys):
    _, exp, _ = experiment
    import shutil

    copy = tmp_path / "exp"
    shutil.copytree(exp, copy, ignore=shutil.ignore_patterns("calibration"))
    assert main(["export-bop", str(copy), "--out", str(tmp_path / "bop"), "--quiet"]) == 2
    assert "handeye.json is missing" in capsys.readouterr().err
    assert not (tmp_path / "bop").exists()
