"""Distractors dropped around the target and settled by MuJoCo: seeded, resting on the table or
on each other and inside nothing (checked on the meshes themselves, not on the hulls MuJoCo
collides), in the scan's truth (poses, instance masks, visib_fract), and refused before any work
when they cannot be placed."""

import json

import numpy as np
import pytest
import rerun.chunk as rc

from scanbot.cli import main
from scanbot.config import load_scenario
from scanbot.models import get_model, load_mesh
from scanbot.sim.clutter import drop_poses, settle
from scanbot.sim.world import resting_pose
from tests.conftest import REPO
from tests.test_cli import SMALL_RUN, tiny_with, verify_rrd, write_scenario

PILE = ["clutter.count=4", "clutter.spread_m=0.12", "clutter.clearance_m=-0.04"]  # leaning on the tee


def scenario_with(*settings: str, seed: int = 0):
    return load_scenario(REPO / "scenes" / "default.yaml", settings=[*settings, f"seed={seed}"])


def target_pose(scenario) -> np.ndarray:
    t = scenario.target
    return resting_pose(get_model(t.model), t.position_xy_m, t.rpy_deg)


def posed_mesh(info, T):
    mesh = load_mesh(info).copy()
    mesh.apply_transform(T)
    return mesh


def deepest_inside_m(a, b) -> float:
    """How deep the vertices of mesh ``a`` lie inside the closed mesh ``b`` (0: none inside)."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(b.vertices, np.float32)), o3d.core.Tensor(np.asarray(b.faces, np.uint32))
    )
    signed = scene.compute_signed_distance(o3d.core.Tensor(np.asarray(a.vertices, np.float32))).numpy()
    return float(max(0.0, -signed.min()))


@pytest.fixture(scope="module")
def pile():
    scenario = scenario_with(*PILE)
    return scenario, settle(scenario, target_pose(scenario))


def test_no_clutter_is_no_distractor_and_the_scan_fingerprint_of_before():
    scenario = scenario_with()
    assert settle(scenario, target_pose(scenario)) == []
    # the section's defaults leave the scan's fingerprint as it was before the section existed
    from scanbot.config.scenario import SCAN_SECTIONS
    from scanbot.io import digest

    d = scenario.to_dict()
    assert scenario.scan_fingerprint() == digest({k: d[k] for k in SCAN_SECTIONS if k != "clutter"})
    assert scenario_with("clutter.count=1").scan_fingerprint() != scenario.scan_fingerprint()


def test_the_same_seed_gives_the_same_pile_and_another_seed_another(pile):
    scenario, settled = pile
    again = settle(scenario, target_pose(scenario))
    assert [d.info.name for d in again] == [d.info.name for d in settled]
    assert all(np.array_equal(a.T_base_obj, b.T_base_obj) for a, b in zip(again, settled, strict=True))
    other = scenario_with(*PILE, seed=1)
    drops = drop_poses(other, target_pose(other))
    assert not np.allclose(drops[0][1], drop_poses(scenario, target_pose(scenario))[0][1])


def test_settled_distractors_rest_on_the_table_and_inside_nothing(pile):
    scenario, settled = pile
    assert len(settled) == 4
    target = posed_mesh(get_model(scenario.target.model), target_pose(scenario))
    meshes = [posed_mesh(d.info, d.T_base_obj) for d in settled]
    for d, mesh in zip(settled, meshes, strict=True):
        assert mesh.vertices[:, 2].min() > -0.001, d.info.name  # not sunk into the table
        assert mesh.vertices[:, 2].min() < 0.03, d.info.name  # fallen, not hanging where dropped
        centre = mesh.bounds.mean(axis=0)[:2]
        assert np.linalg.norm(centre - target.bounds.mean(axis=0)[:2]) < 0.3  # none rolled away
    everything = [target, *meshes]
    for i, a in enumerate(everything):
        for j, b in enumerate(everything):
            if i != j:
                assert deepest_inside_m(a, b) < 0.0015, (i, j)
    # a pile: something touches or leans on the target
    gaps = [target.bounds[0, :2] - m.bounds[1, :2] for m in meshes] + [
        m.bounds[0, :2] - target.bounds[1, :2] for m in meshes
    ]
    assert min(float(np.max(g)) for g in gaps) < 0.01


def test_the_scan_records_every_object_and_how_much_of_the_target_is_hidden(tmp_path, capsys):
    data = tiny_with(**SMALL_RUN, clutter={"count": 4, "spread_m": 0.12, "clearance_m": -0.04})
    path = write_scenario(tmp_path, {**data, "seed": 0})
    rrd = tmp_path / "scan.rrd"
    assert main(["scan", str(path), "--out", str(tmp_path / "scan"), "--rerun", str(rrd)]) == 0
    verify_rrd(rrd)  # the distractors are in the recording, each with its colour
    entities = {c.entity_path for c in rc.RrdReader(rrd).stream()}
    assert sum(e.startswith("/world/objects/") and e.count("/") == 3 for e in entities) == 5, sorted(entities)
    meta = json.loads((tmp_path / "scan" / "scan.json").read_text())
    assert [o["instance_id"] for o in meta["objects"]] == [1, 2, 3, 4, 5]
    from scanbot.scan_io import load_scan

    scan = load_scan(tmp_path / "scan")
    for f, entry in zip((scan.load_frame(i) for i in range(len(scan.frames))), meta["frames"], strict=True):
        assert set(np.unique(f.mask)) <= {0, 1, 2, 3, 4, 5}
        assert len(entry["T_base_obj_gt"]) == 5
        visible = int((f.mask == 1).sum())
        assert entry["target_pixels"] == visible <= entry["target_silhouette_pixels"]
        assert entry["visib_fract"] == pytest.approx(visible / entry["target_silhouette_pixels"])
    assert min(e["visib_fract"] for e in meta["frames"]) < 1.0  # the pile hides some of the tee


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        (
            ["clutter.count=2", "clutter.models=[pvc_tee, no_such_part]"],
            "'clutter.models[1]' names an unknown model 'no_such_part'",
        ),
        (["clutter.count=40", "clutter.spread_m=0.1"], "finds no spot within clutter.spread_m = 0.1 m"),
        (["clutter.count=1", "clutter.settle_s=0.1"], "'clutter.settle_s' must be within [0.5, 30]"),
    ],
)
def test_clutter_that_cannot_be_placed_is_refused_before_any_work(tmp_path, capsys, settings, message):
    path = write_scenario(tmp_path, SMALL_RUN)
    sets = [arg for s in settings for arg in ("--set", s)]
    code = main(["scan", str(path), *sets, "--out", str(tmp_path / "scan")])
    text = capsys.readouterr()
    assert code != 0 and message in text.out + text.err
    assert not (tmp_path / "scan").exists()


def test_truth_segmentation_takes_the_targets_visible_pixels_and_colour_does_not_know_them(tmp_path, capsys):
    import cv2

    from scanbot.config import SegmentationSpec
    from scanbot.perception.views import ViewSource
    from scanbot.scan_io import load_scan

    data = tiny_with(**SMALL_RUN, clutter={"count": 4, "spread_m": 0.12, "clearance_m": -0.04})
    path = write_scenario(tmp_path, {**data, "seed": 0})
    assert main(["scan", str(path), "--out", str(tmp_path / "scan")]) == 0, capsys.readouterr().out
    scan = load_scan(tmp_path / "scan")
    scenario = load_scenario(path)
    for method in ("truth", "colour"):
        views = ViewSource.of_scan(
            scan,
            T_tool_cam=np.eye(4),
            segmentation=SegmentationSpec(method=method),
            reconstruction=scenario.reconstruction,
        )
        for i in range(len(scan.frames)):
            frame, view = scan.load_frame(i), views.view(i)
            k = 2 * scenario.reconstruction.mask_erosion_px + 1
            truth = cv2.erode(
                ((frame.mask == 1) & (frame.depth_m > 0)).astype(np.uint8), np.ones((k, k), np.uint8)
            )
            if method == "truth":
                assert np.array_equal(view.mask, truth.astype(bool))
            else:  # the other parts are as bright as the target: colour takes one of them, or several
                assert view.mask is not None and not np.array_equal(view.mask, truth.astype(bool))


def test_a_sweep_to_more_distractors_than_fit_is_refused_before_any_work(tmp_path, capsys):
    # the base scenario has no clutter; the variant of the sweep asks for too much, and the
    # trials' drops are checked before the calibration and the scans
    path = write_scenario(tmp_path, SMALL_RUN)
    out = tmp_path / "experiment"
    args = [
        "compare",
        str(path),
        "--trials",
        "2",
        "--sweep",
        "clutter.count=0,40",
        "--set",
        "clutter.spread_m=0.1",
    ]
    assert main([*args, "--out", str(out)]) == 2
    assert "finds no spot within clutter.spread_m = 0.1 m" in capsys.readouterr().err
    assert not out.exists()


def test_depth_segmentation_finds_the_target_in_a_pile_where_colour_takes_its_neighbours(tmp_path, capsys):
    # the tee with parts leaning on it, all of one colour: colour segmentation takes the biggest
    # bright blob (tee and neighbours); depth segmentation lifts the pixels off the table, splits
    # them at depth steps and keeps the part the camera aims at
    from scanbot.config import SegmentationSpec
    from scanbot.perception.segment import mask_iou
    from scanbot.perception.views import ViewSource
    from scanbot.scan_io import load_scan

    data = tiny_with(**SMALL_RUN, clutter={"count": 4, "spread_m": 0.12, "clearance_m": -0.04})
    path = write_scenario(tmp_path, {**data, "seed": 0})
    assert main(["scan", str(path), "--out", str(tmp_path / "scan")]) == 0, capsys.readouterr().out
    scan = load_scan(tmp_path / "scan")
    T_tool_cam = np.asarray(json.loads((tmp_path / "scan" / "scan.json").read_text())["T_tool_cam_true"])
    scenario = load_scenario(path)
    iou = {}
    for method in ("colour", "depth"):
        views = ViewSource.of_scan(
            scan, T_tool_cam=T_tool_cam, segmentation=SegmentationSpec(method=method),
            reconstruction=scenario.reconstruction,
        )  # fmt: skip
        iou[method] = [
            mask_iou(views.view(i).mask, scan.load_frame(i).truth_mask & (scan.load_frame(i).depth_m > 0))
            for i in range(len(scan.frames))
        ]
    assert np.median(iou["depth"]) > 0.7, iou
    assert np.median(iou["depth"]) > np.median(iou["colour"]) + 0.2, iou


def test_depth_segmentation_sees_nothing_on_an_empty_table():
    from scanbot.config import SegmentationSpec
    from scanbot.geometry.camera import Intrinsics
    from scanbot.geometry.se3 import look_at
    from scanbot.perception.depth_segment import segment_by_depth

    intr = Intrinsics(width=160, height=120, fx=150.0, fy=150.0, cx=79.5, cy=59.5)
    T_base_cam = look_at(np.array([0.3, 0.0, 0.4]), np.array([0.55, 0.0, 0.0]))
    # the table plane z = 0 rendered exactly: depth along each pixel's ray to z = 0
    u, v = np.meshgrid(np.arange(160.0), np.arange(120.0))
    rays = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], axis=-1)
    dz = rays @ T_base_cam[2, :3]  # base-frame z per unit of camera depth
    depth = np.where(dz < 0, -T_base_cam[2, 3] / np.minimum(dz, -1e-9), 0.0).astype(np.float32)
    assert not segment_by_depth(depth, T_base_cam, intr, SegmentationSpec(method="depth")).any()
    # a 30 mm block on it, under the image centre, is found
    block = (np.abs(u - 80) < 15) & (np.abs(v - 60) < 15)
    depth[block] -= 0.03 / np.abs(dz[block])
    found = segment_by_depth(depth, T_base_cam, intr, SegmentationSpec(method="depth"))
    assert mask_iou_of(found, block) > 0.9


def mask_iou_of(a, b) -> float:
    return float((a & b).sum() / (a | b).sum())
