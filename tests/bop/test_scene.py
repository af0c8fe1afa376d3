"""A BOP scene read as a scan (``scanbot run --scan``, ``scanbot reconstruct --scan``): scanbot's own
export read back gives the original run's frames and results; bad scenes are refused by name."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from scanbot.bop.scene import load_bop_scene
from scanbot.calibration import T_tool_cam_for_pipeline
from scanbot.cli import main
from scanbot.config import scenario_from_dict
from scanbot.kinematics import ur5
from scanbot.models import check_models, get_model, load_catalog
from scanbot.scan_io import load_scan
from tests.test_cli import SMALL_RUN, verify_rrd, write_scenario

ERRORS = ("rot_err_deg", "trans_err_mm", "add_mm", "add_s_mm", "mssd_mm", "mspd_px")


def scene_of(bop):
    return bop / "test" / "000000"


def entries(results: dict):
    for name, modes in results["estimators"].items():
        for mode, entry in modes.items():
            if mode == "fusion":
                for strategy, e in entry.items():
                    yield f"{name}+{strategy}", e
            else:
                yield f"{name}-{mode}", entry


def test_the_export_read_back_is_the_scan(exported):
    run, bop = exported
    scan = load_scan(run / "scan")
    read = load_bop_scene(scene_of(bop), keyframes=len(scan.keyframes))
    assert read.keyframes == scan.keyframes and not read.has_robot
    assert read.intrinsics == scan.intrinsics
    assert read.target["model"] == "obj_000002" and read.target["instance_id"] == scan.target["instance_id"]
    scenario = scenario_from_dict(scan.meta["config"])
    handeye = json.loads((run / "calibration" / "handeye.json").read_text())
    T_tool_cam = T_tool_cam_for_pipeline(scenario.calibration, handeye)
    for i in range(len(scan.frames)):
        ours, theirs = scan.load_frame(i), read.load_frame(i)
        for image in ("rgb", "depth_m", "mask"):
            assert np.array_equal(getattr(ours, image), getattr(theirs, image)), image
        assert theirs.is_keyframe == ours.is_keyframe
        # the believed camera: what FK . T_tool_cam gave, through mm and two inversions (1e-15 relative)
        np.testing.assert_allclose(
            theirs.T_base_cam_stated, ur5().fk(ours.joints_rad) @ T_tool_cam, atol=1e-12
        )
        np.testing.assert_allclose(theirs.T_base_cam_gt, ours.T_base_cam_gt, atol=1e-12)
        np.testing.assert_allclose(theirs.T_base_obj_gt[0], ours.T_base_obj_gt[0], atol=1e-12)
    np.testing.assert_allclose(read.T_base_obj_gt, scan.T_base_obj_gt, atol=1e-12)


def test_a_bop_models_folder_is_a_catalogue(exported):
    _, bop = exported
    catalogue = load_catalog(bop / "models")
    assert list(catalogue) == ["obj_000002"]
    info, ours = catalogue["obj_000002"], get_model("pvc_tee")
    assert info.obj_id == 2 and info.mesh_path.name == "obj_000002.ply"
    assert info.diameter_m == ours.diameter_m and info.size_m == ours.size_m
    assert len(info.symmetries_discrete) == len(ours.symmetries_discrete)
    check_models(["obj_000002"], bop / "models")


def test_run_on_the_exported_scene_gives_the_runs_results(exported, tmp_path, capsys):
    run, bop = exported
    out = tmp_path / "again"
    args = ["run", str(write_scenario(tmp_path, SMALL_RUN)), "--scan", str(scene_of(bop)), "--out", str(out)]
    assert main([*args, "--quiet", "--rerun", str(tmp_path / "bop.rrd")]) == 0
    assert "the BOP scene states its camera poses" in capsys.readouterr().err
    verify_rrd(tmp_path / "bop.rrd")
    before = dict(entries(json.loads((run / "results.json").read_text())))
    after = dict(entries(json.loads((out / "results.json").read_text())))
    assert list(after) == list(before) and len(before) > 10
    for key, e in before.items():
        f = after[key]
        assert (f["T_base_obj"] is None) == (e["T_base_obj"] is None), key
        if e["T_base_obj"] is None:
            continue
        # the camera poses went through mm and two inversions: 1e-15 relative, far below 1e-6
        np.testing.assert_allclose(f["T_base_obj"], e["T_base_obj"], atol=1e-9, err_msg=key)
        for error in ERRORS:
            assert f[error] == pytest.approx(e[error], abs=1e-6), (key, error)
        assert f["success"] == e["success"], key
    # the recorded reconstruction is the same too
    rec_before = json.loads((run / "reconstruction.json").read_text())
    rec_after = json.loads((out / "reconstruction.json").read_text())
    assert rec_after["points"] == rec_before["points"]
    assert rec_after["keyframes_used"] == rec_before["keyframes_used"]


def test_reconstruct_reads_a_bop_scene(exported, tmp_path):
    _, bop = exported
    out = tmp_path / "rec"
    args = ["reconstruct", str(write_scenario(tmp_path, SMALL_RUN)), "--scan", str(scene_of(bop))]
    assert main([*args, "--out", str(out), "--quiet"]) == 0
    report = json.loads((out / "reconstruction.json").read_text())
    assert report["points"] > 100 and report["mean_surface_distance_mm"] < 1.0


@pytest.fixture
def scene_copy(exported, tmp_path):
    """A writable copy of the exported dataset (models, targets and the scene)."""
    _, bop = exported
    copy = tmp_path / "bop"
    shutil.copytree(bop, copy, ignore=shutil.ignore_patterns("results"))
    return scene_of(copy)


def edit(path, change) -> None:
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))


def refused(tmp_path, capsys, scene, *extra) -> str:
    out = tmp_path / "out"
    args = [
        "run",
        str(write_scenario(tmp_path, SMALL_RUN)),
        "--scan",
        str(scene),
        "--out",
        str(out),
        "--quiet",
    ]
    assert main([*args, *extra]) == 2
    assert not (out / "results.json").exists()
    return capsys.readouterr().err


def test_a_dataset_without_camera_poses_is_refused_by_field(scene_copy, tmp_path, capsys):
    edit(scene_copy / "scene_camera.json", lambda d: d["3"].pop("cam_t_w2c"))
    err = refused(tmp_path, capsys, scene_copy)
    assert "image 3 has no 'cam_t_w2c'" in err and "camera pose" in err


def test_a_dataset_without_scanbots_truth_uses_its_camera_poses(scene_copy):
    def plain_bop(data):
        for cam in data.values():
            cam.pop("scanbot_true_cam_R_w2c")
            cam.pop("scanbot_true_cam_t_w2c")

    edit(scene_copy / "scene_camera.json", plain_bop)
    read = load_bop_scene(scene_copy, keyframes=3)
    for i in range(len(read.frames)):
        frame = read.load_frame(i)
        np.testing.assert_array_equal(frame.T_base_cam_gt, frame.T_base_cam_stated)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            lambda d: d["2"].update(cam_R_w2c=[1, 0, 0, 0, 1, 0, 0, 0, 2]),
            "'cam_R_w2c' is not a rotation matrix",
        ),
        (lambda d: d["2"].update(cam_t_w2c=[1, 2]), "'cam_t_w2c' must be 3 finite numbers"),
        (lambda d: d["4"]["cam_K"].__setitem__(0, 300.0), "cam_K differs from image 0's"),
    ],
)
def test_bad_scene_cameras_are_refused(scene_copy, tmp_path, capsys, change, message):
    edit(scene_copy / "scene_camera.json", change)
    assert message in refused(tmp_path, capsys, scene_copy)


def test_bad_scene_ground_truth_is_refused(scene_copy, tmp_path, capsys):
    edit(scene_copy / "scene_gt.json", lambda d: d["1"][0].update(cam_R_m2c=[0] * 9))
    assert "scene_gt.json image 1: 'cam_R_m2c' is not a rotation matrix" in refused(
        tmp_path, capsys, scene_copy
    )
    edit(scene_copy / "scene_gt.json", lambda d: d.pop("5"))
    assert "has no entry for image 5" in refused(tmp_path, capsys, scene_copy)


def test_the_target_is_chosen_or_asked_for(scene_copy, tmp_path, capsys):
    (scene_copy.parent.parent / "test_targets_bop19.json").unlink()  # the scene's one object
    assert load_bop_scene(scene_copy, keyframes=3).target["model"] == "obj_000002"

    def two_objects(data):
        for gts in data.values():
            gts.append({**gts[0], "obj_id": 5})

    edit(scene_copy / "scene_gt.json", two_objects)
    assert "shows objects 2, 5: choose the target with --obj-id" in refused(tmp_path, capsys, scene_copy)
    assert "obj_id 7 appears 0 times" in refused(tmp_path, capsys, scene_copy, "--obj-id", "7")


def test_missing_images_and_masks_are_refused(scene_copy, tmp_path, capsys):
    (scene_copy / "depth" / "000004.png").unlink()
    assert "depth/000004.png is missing" in refused(tmp_path, capsys, scene_copy)
    (scene_copy / "mask_visib" / "000002_000000.png").unlink()  # image 2 comes first
    err = refused(tmp_path, capsys, scene_copy)
    assert "mask_visib/000002_000000.png is missing" in err and "calc_gt_masks.py" in err


def test_a_scan_directory_takes_no_obj_id(exported, tmp_path, capsys):
    run, _ = exported
    err = refused(tmp_path, capsys, run / "scan", "--obj-id", "2")
    assert "--obj-id chooses the target of a BOP scene" in err
