"""``scanbot export-bop`` on a real run: the files, fields, units and key types as
bop_toolkit_lib reads them (inout.load_scene_camera / load_scene_gt / load_bop_results, with
keys_to_int), checked against the scan they came from."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from scanbot.calibration import T_tool_cam_for_pipeline
from scanbot.cli import main
from scanbot.config import scenario_from_dict
from scanbot.kinematics import ur5

BOP_HEADER = "scene_id,im_id,obj_id,score,R,t,time"


def load_json_int_keys(path):
    """inout.load_json(path, keys_to_int=True): every key must be an integer's text."""
    return {int(k): v for k, v in json.loads(path.read_text()).items()}


def test_scene_files_hold_what_the_toolkit_reads(exported):
    run, bop = exported
    scan = json.loads((run / "scan" / "scan.json").read_text())
    scene = bop / "test" / "000000"
    camera = json.loads((bop / "camera.json").read_text())
    assert set(camera) == {"cx", "cy", "depth_scale", "fx", "fy", "height", "width"}
    # depth PNG value x depth_scale = mm; the scan stores units of depth_scale_m metres
    assert camera["depth_scale"] == pytest.approx(scan["depth_scale_m"] * 1000)
    scene_camera = load_json_int_keys(scene / "scene_camera.json")
    scene_gt = load_json_int_keys(scene / "scene_gt.json")
    gt_info = load_json_int_keys(scene / "scene_gt_info.json")
    assert sorted(scene_camera) == sorted(scene_gt) == sorted(gt_info) == [f["index"] for f in scan["frames"]]
    scenario = scenario_from_dict(scan["config"])
    T_tool_cam = T_tool_cam_for_pipeline(
        scenario.calibration, json.loads((run / "calibration" / "handeye.json").read_text())
    )
    for f in scan["frames"]:
        im_id = f["index"]
        cam = scene_camera[im_id]
        np.testing.assert_allclose(np.reshape(cam["cam_K"], (3, 3)), scan["intrinsics"]["K"])
        # the believed pose: FK of the encoder readings and the calibrated hand-eye, world = base, mm
        T_cam_base = np.linalg.inv(ur5().fk(np.asarray(f["joints_rad"])) @ T_tool_cam)
        np.testing.assert_allclose(np.reshape(cam["cam_R_w2c"], (3, 3)), T_cam_base[:3, :3], atol=1e-12)
        np.testing.assert_allclose(cam["cam_t_w2c"], T_cam_base[:3, 3] * 1000, atol=1e-9)
        # the ground truth: inv(T_base_cam_gt) T_base_obj_gt, in mm
        (gt,) = scene_gt[im_id]
        T_cam_obj = np.linalg.inv(np.asarray(f["T_base_cam_gt"])) @ np.asarray(f["T_base_obj_gt"][0])
        assert gt["obj_id"] == 2 and isinstance(gt["obj_id"], int)  # pvc_tee in models_info.json
        np.testing.assert_allclose(np.reshape(gt["cam_R_m2c"], (3, 3)), T_cam_obj[:3, :3], atol=1e-12)
        np.testing.assert_allclose(gt["cam_t_m2c"], T_cam_obj[:3, 3] * 1000, atol=1e-9)
        # the depth: the same uint16 values, so the same millimetres
        ours = cv2.imread(str(run / "scan" / f["depth"]), cv2.IMREAD_UNCHANGED)
        theirs = cv2.imread(str(scene / "depth" / f"{im_id:06d}.png"), cv2.IMREAD_UNCHANGED)
        assert theirs.dtype == np.uint16 and np.array_equal(theirs, ours)
        # masks: visible = the renderer's instance mask; amodal (ray cast alone) holds it
        instances = cv2.imread(str(run / "scan" / f["mask"]), cv2.IMREAD_UNCHANGED)
        visib = cv2.imread(str(scene / "mask_visib" / f"{im_id:06d}_000000.png"), cv2.IMREAD_UNCHANGED) > 0
        amodal = cv2.imread(str(scene / "mask" / f"{im_id:06d}_000000.png"), cv2.IMREAD_UNCHANGED) > 0
        assert np.array_equal(visib, instances == 1)
        assert (visib & ~amodal).sum() <= 0.01 * visib.sum()  # edge pixels: renderer vs ray cast
        (info,) = gt_info[im_id]
        assert info["px_count_visib"] == visib.sum() > 0
        assert info["px_count_valid"] == (ours[amodal] > 0).sum()
        assert info["visib_fract"] == pytest.approx(info["px_count_visib"] / info["px_count_all"])
        ys, xs = np.nonzero(visib)  # BOP's calc_2d_bbox: w = x_max - x_min
        assert info["bbox_visib"] == [xs.min(), ys.min(), xs.max() - xs.min(), ys.max() - ys.min()]
    targets = json.loads((bop / "test_targets_bop19.json").read_text())
    assert targets == [
        {"im_id": f["index"], "inst_count": 1, "obj_id": 2, "scene_id": 0} for f in scan["frames"]
    ]


def test_models_are_in_mm_and_keyed_by_obj_id(exported):
    _, bop = exported
    import trimesh

    info = load_json_int_keys(bop / "models" / "models_info.json")
    assert list(info) == [2]
    mesh = trimesh.load(bop / "models" / "obj_000002.ply")
    extent = mesh.vertices.max(0) - mesh.vertices.min(0)
    np.testing.assert_allclose(extent, [info[2]["size_x"], info[2]["size_y"], info[2]["size_z"]], atol=0.5)
    assert 100 < info[2]["diameter"] < 200  # mm: the tee is 131 mm across


def read_bop_results(path):
    """inout.load_bop_results, version bop19: a header, then 7 comma-separated fields."""
    lines = path.read_text().splitlines()
    assert lines[0] == BOP_HEADER
    rows = []
    for line in lines[1:]:
        e = line.split(",")
        assert len(e) == 7, line
        rows.append(
            {
                "scene_id": int(e[0]),
                "im_id": int(e[1]),
                "obj_id": int(e[2]),
                "score": float(e[3]),
                "R": np.array(e[4].split(), float).reshape(3, 3),
                "t": np.array(e[5].split(), float).reshape(3, 1),
                "time": float(e[6]),
            }
        )
    return rows


def test_result_csvs_hold_every_estimate_in_each_frames_true_camera(exported):
    run, bop = exported
    results = json.loads((run / "results.json").read_text())
    scan = json.loads((run / "scan" / "scan.json").read_text())
    cameras = {f["index"]: np.asarray(f["T_base_cam_gt"]) for f in scan["frames"]}
    expected = set()
    for estimator, modes in results["estimators"].items():
        entries = {"single": modes["single"], "multi": modes["multi"], **modes.get("fusion", {})}
        for mode, entry in entries.items():
            if entry.get("T_base_obj") is not None:
                expected.add(f"{estimator}-{mode}_tiny-test.csv")
    assert {p.name for p in (bop / "results").iterdir()} == expected and expected
    for name in expected:
        estimator, mode = name.split("_")[0].split("-")
        entry = results["estimators"][estimator][mode] if mode in ("single", "multi") else (
            results["estimators"][estimator]["fusion"][mode]
        )  # fmt: skip
        rows = read_bop_results(bop / "results" / name)
        frames = [results["single_frame"]] if mode == "single" else sorted(cameras)
        assert [r["im_id"] for r in rows] == frames
        for r in rows:
            assert (r["scene_id"], r["obj_id"]) == (0, 2)
            np.testing.assert_allclose(r["R"] @ r["R"].T, np.eye(3), atol=1e-9)
            T_cam_obj = np.eye(4)
            T_cam_obj[:3, :3], T_cam_obj[:3, 3] = r["R"], r["t"].ravel() / 1000  # mm -> m
            # back in the base frame through the frame's true camera: the run's own estimate
            np.testing.assert_allclose(cameras[r["im_id"]] @ T_cam_obj, entry["T_base_obj"], atol=1e-9)
            assert r["time"] == pytest.approx(entry["time_s"])


def test_a_scan_exports_without_results_and_bad_input_is_refused(exported, tmp_path, capsys):
    run, _ = exported
    assert main(["export-bop", str(run / "scan"), "--out", str(tmp_path / "scan_only")]) == 0
    assert "no result CSVs" in capsys.readouterr().out
    assert not (tmp_path / "scan_only" / "results").exists()
    assert (tmp_path / "scan_only" / "test" / "000000" / "scene_gt.json").is_file()

    assert main(["export-bop", str(tmp_path), "--out", str(tmp_path / "x")]) == 2
    assert "holds neither scan.json nor scan/scan.json" in capsys.readouterr().err
    assert main(["export-bop", str(run), "--out", str(tmp_path / "y"), "--dataset", "my_set"]) == 2
    assert "must be letters and digits only" in capsys.readouterr().err
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    assert main(["export-bop", str(run), "--out", str(foreign)]) == 2
    assert "holds files that are not a BOP export's" in capsys.readouterr().err
    assert sorted(p.name for p in foreign.iterdir()) == ["notes.txt"]
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()
