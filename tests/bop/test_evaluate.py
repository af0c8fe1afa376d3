"""``scanbot evaluate``: an external method's BOP19 CSV scored with run's own metrics, and every
kind of broken CSV refused with its line and field named."""

from __future__ import annotations

import json

import numpy as np
import pytest

from scanbot.bop.results_csv import HEADER, format_row
from scanbot.cli import main


def test_the_exported_multi_view_csv_reproduces_the_runs_errors(exported, tmp_path, capsys):
    run, bop = exported
    results = json.loads((run / "results.json").read_text())
    for estimator in results["estimators"]:
        entry = results["estimators"][estimator]["multi"]
        csv = bop / "results" / f"{estimator}-multi_tiny-test.csv"
        if entry["T_base_obj"] is None:
            assert not csv.exists()
            continue
        out = tmp_path / estimator
        assert main(["evaluate", str(run), "--bop-results", str(csv), "--out", str(out)]) == 0
        assert f"{estimator}-multi" in capsys.readouterr().out
        ev = json.loads((out / "evaluation.json").read_text())
        assert ev["images"] == len(json.loads((run / "scan" / "scan.json").read_text())["frames"])
        for image in ev["per_image"]:  # the same pose in every frame: the run's own errors
            assert image["rot_err_deg"] == pytest.approx(entry["rot_err_deg"], abs=0.01)
            assert image["trans_err_mm"] == pytest.approx(entry["trans_err_mm"], abs=0.01)
            assert image["add_s_mm"] == pytest.approx(entry["add_s_mm"], abs=0.01)
        assert ev["median"]["rot_err_deg"] == pytest.approx(entry["rot_err_deg"], abs=0.01)
    # single view: one image, its own
    csv = bop / "results" / "ppf-single_tiny-test.csv"
    assert main(["evaluate", str(run), "--bop-results", str(csv)]) == 0
    ev = json.loads((run / "evaluation" / "ppf-single_tiny-test" / "evaluation.json").read_text())
    assert ev["images"] == 1 and ev["per_image"][0]["im_id"] == results["single_frame"]
    assert ev["per_image"][0]["trans_err_mm"] == pytest.approx(
        results["estimators"]["ppf"]["single"]["trans_err_mm"], abs=0.01
    )


def test_the_best_scored_estimate_of_an_image_is_judged(exported, tmp_path, capsys):
    run, bop = exported
    scan = json.loads((run / "scan" / "scan.json").read_text())
    f = scan["frames"][0]
    T_cam_obj = np.linalg.inv(np.asarray(f["T_base_cam_gt"])) @ np.asarray(f["T_base_obj_gt"][0])
    off = T_cam_obj.copy()
    off[:3, 3] += [0.01, 0.0, 0.0]  # 10 mm off, scored lower
    csv = tmp_path / "mine_tiny-test.csv"
    rows = [
        format_row(0, 0, 2, 0.9, T_cam_obj[:3, :3], T_cam_obj[:3, 3] * 1000, 0.5),
        format_row(0, 0, 2, 0.3, off[:3, :3], off[:3, 3] * 1000, 0.5),
    ]
    csv.write_text(HEADER + "\n" + "\n".join(rows) + "\n")
    assert main(["evaluate", str(run), "--bop-results", str(csv), "--out", str(tmp_path / "ev")]) == 0
    assert "1 rows ignored" in capsys.readouterr().out
    ev = json.loads((tmp_path / "ev" / "evaluation.json").read_text())
    assert ev["images"] == 1 and ev["per_image"][0]["trans_err_mm"] < 1e-6
    assert ev["images_without_estimate"] == len(scan["frames"]) - 1
    assert ev["ar_mssd"] == pytest.approx(1 / len(scan["frames"]))  # the others count as wrong


def good_row(run) -> list[str]:
    scan = json.loads((run / "scan" / "scan.json").read_text())
    f = scan["frames"][1]
    T = np.linalg.inv(np.asarray(f["T_base_cam_gt"])) @ np.asarray(f["T_base_obj_gt"][0])
    return format_row(0, 1, 2, 1.0, T[:3, :3], T[:3, 3] * 1000, 0.1).split(","), T


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda r, T: r[:6], "x.csv:2: 6 comma-separated fields, BOP19 wants 7"),
        (lambda r, T: [r[0], "one", *r[2:]], "x.csv:2: im_id 'one' is not an integer"),
        (lambda r, T: [*r[:4], "1 0 0 0 1 0", *r[5:]], "x.csv:2: R holds 6 numbers, wants 9"),
        (lambda r, T: [*r[:4], "1 0 0 0 1 0 0 0 -1", *r[5:]], "x.csv:2: R is not a rotation"),
        (lambda r, T: [*r[:4], "2 0 0 0 2 0 0 0 2", *r[5:]], "x.csv:2: R is not a rotation"),
        (
            lambda r, T: [*r[:5], " ".join(repr(float(x)) for x in T[:3, 3]), r[6]],
            "BOP wants t in mm, not metres",
        ),
        (
            lambda r, T: [r[0], r[1], "7", *r[3:]],
            "x.csv:2: obj_id 7 is not an object of the scan (known: 2 = pvc_tee)",
        ),
        (lambda r, T: [r[0], "999", *r[2:]], "x.csv:2: im_id 999 is not a frame of the scan"),
        (lambda r, T: ["3", *r[1:]], "x.csv:2: scene_id 3: a scanbot scan is scene 0"),
        (lambda r, T: [*r[:3], "nan", *r[4:]], "x.csv:2: score is nan, not a finite number"),
    ],
)
def test_a_broken_csv_is_refused_naming_the_line_and_the_field(exported, tmp_path, capsys, edit, message):
    run, _ = exported
    row, T = good_row(run)
    csv = tmp_path / "x.csv"
    csv.write_text(HEADER + "\n" + ",".join(edit(row, T)) + "\n")
    assert main(["evaluate", str(run), "--bop-results", str(csv), "--out", str(tmp_path / "ev")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "ev").exists()


def test_an_empty_or_missing_csv_is_refused(exported, tmp_path, capsys):
    run, _ = exported
    (tmp_path / "empty.csv").write_text(HEADER + "\n")
    assert main(["evaluate", str(run), "--bop-results", str(tmp_path / "empty.csv")]) == 2
    assert "holds no estimates" in capsys.readouterr().err
    assert main(["evaluate", str(run), "--bop-results", str(tmp_path / "none.csv")]) == 2
    assert "none.csv does not exist" in capsys.readouterr().err


@pytest.mark.parametrize(
    "first_line",
    [None, "scene_id,im_id,obj_id,score,R,t", "scene_id;im_id;obj_id;score;R;t;time"],
    ids=["no-header", "short-header", "semicolons"],
)
def test_a_csv_without_the_bop19_header_is_refused_naming_it(exported, tmp_path, capsys, first_line):
    run, _ = exported
    row, _ = good_row(run)
    csv = tmp_path / "x.csv"
    lines = [",".join(row)] if first_line is None else [first_line, ",".join(row)]
    csv.write_text("\n".join(lines) + "\n")
    assert main(["evaluate", str(run), "--bop-results", str(csv), "--out", str(tmp_path / "ev")]) == 2
    err = capsys.readouterr().err
    assert "x.csv:1 is '" in err and "not the BOP19 header" in err
    assert f"must start with the line '{HEADER}'" in err and "Traceback" not in err
    assert not (tmp_path / "ev").exists()
    # the header with a byte-order mark or spaces after the commas is the header
    csv.write_text("\ufeff" + HEADER.replace(",", ", ") + "\n" + ",".join(row) + "\n")
    assert main(["evaluate", str(run), "--bop-results", str(csv), "--out", str(tmp_path / "ev")]) == 0
    capsys.readouterr()


def test_a_run_directory_keeps_its_evaluation_when_run_again(exported, tmp_path, capsys):
    """docs/bop.md's order: run, evaluate (into RUN_DIR/evaluation/ by default), run again."""
    import shutil

    from tests.test_cli import SMALL_RUN, write_scenario

    source, bop = exported
    run = tmp_path / "run"
    shutil.copytree(source, run)
    shutil.rmtree(run / "evaluation", ignore_errors=True)  # another test's, in the shared run
    csv = bop / "results" / "ppf-multi_tiny-test.csv"
    assert main(["evaluate", str(run), "--bop-results", str(csv)]) == 0
    evaluation = run / "evaluation" / "ppf-multi_tiny-test" / "evaluation.json"
    kept = evaluation.read_bytes()
    before = json.loads((run / "results.json").read_text())
    argv = ["run", str(write_scenario(tmp_path, SMALL_RUN)), "--out", str(run), "--estimators", "ppf"]
    assert main([*argv, "--fusion", "none", "--quiet"]) == 0, capsys.readouterr().err
    assert evaluation.read_bytes() == kept
    after = json.loads((run / "results.json").read_text())
    assert after["estimators"]["ppf"]["multi"]["T_base_obj"] == before["estimators"]["ppf"]["multi"]["T_base_obj"]
    # anything else in it is still refused
    (run / "notes.txt").write_text("mine")
    assert main([*argv, "--quiet"]) == 2
    assert "holds files that are not a run's (notes.txt)" in capsys.readouterr().err
