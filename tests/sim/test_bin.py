"""The clutter's bin: walls around the target that the distractors settle inside, that hide part
of the target (visib_fract), that the recording draws, and that are refused when the target does
not fit; and each frame's segmentation IoU in results.json."""

import json

import numpy as np
import pytest
import rerun.chunk as rc

from scanbot.cli import main
from scanbot.sim.clutter import bin_walls, settle, target_vertices
from tests.sim.test_clutter import deepest_inside_m, posed_mesh, scenario_with, target_pose
from tests.test_cli import SMALL_RUN, tiny_with, write_scenario

BIN = [
    "clutter.bin_size_xy_m=[0.42, 0.34]",
    "clutter.count=4",
    "clutter.spread_m=0.12",
    "clutter.clearance_m=-0.04",
]


def bin_box_meshes(scenario):
    import trimesh

    placed = target_vertices(scenario, target_pose(scenario))
    centre = (placed[:, :2].min(axis=0) + placed[:, :2].max(axis=0)) / 2
    walls = bin_walls(scenario.clutter, centre)
    return centre, [trimesh.creation.box(extents=2 * h, transform=_at(c)) for c, h in walls]


def _at(centre):
    T = np.eye(4)
    T[:3, 3] = centre
    return T


def test_the_walls_stand_on_the_table_around_the_target_at_the_given_inner_size():
    scenario = scenario_with(*BIN)
    centre, walls = bin_box_meshes(scenario)
    lo = np.min([w.bounds[0] for w in walls], axis=0)
    hi = np.max([w.bounds[1] for w in walls], axis=0)
    t = scenario.clutter.bin_wall_thickness_m
    assert lo[2] == pytest.approx(0.0) and hi[2] == pytest.approx(scenario.clutter.bin_wall_height_m)
    np.testing.assert_allclose(hi[:2] - lo[:2], np.array([0.42, 0.34]) + 2 * t)
    np.testing.assert_allclose((lo[:2] + hi[:2]) / 2, centre)
    # the walls close the rectangle: every corner column is covered by a wall
    for sx in (-1, 1):
        for sy in (-1, 1):
            corner = centre + np.array([sx * (0.21 + t / 2), sy * (0.17 + t / 2)])
            assert any(np.all(w.bounds[0, :2] <= corner) and np.all(corner <= w.bounds[1, :2]) for w in walls)


def test_distractors_settle_inside_the_bin_and_inside_no_wall():
    scenario = scenario_with(*BIN)
    settled = settle(scenario, target_pose(scenario))
    centre, walls = bin_box_meshes(scenario)
    inner_lo, inner_hi = centre - np.array([0.21, 0.17]), centre + np.array([0.21, 0.17])
    for d in settled:
        mesh = posed_mesh(d.info, d.T_base_obj)
        assert np.all(mesh.vertices[:, :2] > inner_lo - 0.0015), d.info.name
        assert np.all(mesh.vertices[:, :2] < inner_hi + 0.0015), d.info.name
        assert mesh.vertices[:, 2].min() > -0.001, d.info.name
        for wall in walls:
            assert deepest_inside_m(mesh, wall) < 0.0015, d.info.name
    again = settle(scenario, target_pose(scenario))  # seeded
    assert all(np.array_equal(a.T_base_obj, b.T_base_obj) for a, b in zip(again, settled, strict=True))


def test_a_bin_changes_the_scan_fingerprint_even_without_distractors():
    plain = scenario_with()
    assert scenario_with("clutter.bin_size_xy_m=[0.42, 0.34]").scan_fingerprint() != plain.scan_fingerprint()


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        (
            ["clutter.bin_size_xy_m=[0.08, 0.3]"],
            "clutter.bin_size_xy_m = [0.08, 0.3] m is smaller than the target",
        ),
        (["clutter.bin_size_xy_m=[0.3, 0.0]"], "'clutter.bin_size_xy_m' must all be positive"),
        (
            ["clutter.bin_size_xy_m=[0.2, 0.2]", "clutter.count=6"],
            "inside clutter.bin_size_xy_m = [0.2, 0.2] m: lower clutter.count",
        ),
    ],
)
def test_a_bin_that_cannot_hold_the_scene_is_refused_before_any_work(tmp_path, capsys, settings, message):
    path = write_scenario(tmp_path, SMALL_RUN)
    sets = [arg for s in settings for arg in ("--set", s)]
    code = main(["run", str(path), *sets, "--out", str(tmp_path / "run")])
    text = capsys.readouterr()
    assert code != 0 and message in text.out + text.err, text
    assert "Traceback" not in text.out + text.err
    assert not (tmp_path / "run").exists()


def test_a_run_in_a_bin_records_the_walls_and_each_frames_segmentation_iou(tmp_path, capsys):
    clutter = {"count": 4, "spread_m": 0.14, "clearance_m": -0.04, "bin_size_xy_m": [0.5, 0.4]}
    data = tiny_with(**SMALL_RUN, clutter=clutter)
    path = write_scenario(tmp_path, {**data, "seed": 0, "estimation": {"estimators": ["pca"]}})
    ious = {}
    for method in ("truth", "depth"):
        out = tmp_path / method
        rrd = tmp_path / f"{method}.rrd"
        args = [
            "run",
            str(path),
            "--set",
            f"segmentation.method={method}",
            "--out",
            str(out),
            "--fusion",
            "none",
        ]
        assert main([*args, "--rerun", str(rrd), "--quiet"]) == 0, capsys.readouterr()
        results = json.loads((out / "results.json").read_text())
        seg = results["segmentation"]
        assert seg["method"] == method
        frames = results_frames(out)
        assert [f["index"] for f in seg["per_frame"]] == frames
        ious[method] = [f["target_iou"] for f in seg["per_frame"]]
        assert seg["target_iou_median"] == pytest.approx(np.median(ious[method]))
        scan_frames = json.loads((out / "scan" / "scan.json").read_text())["frames"]
        assert [f["visib_fract"] for f in seg["per_frame"]] == [scan_frames[i]["visib_fract"] for i in frames]
        entities = {c.entity_path for c in rc.RrdReader(rrd).stream()}
        assert "/world/bin" in entities
    # the truth mask is the target's visible pixels with depth, exactly; depth finds most of them
    assert ious["truth"] == [1.0] * len(ious["truth"])
    assert 0.8 < np.median(ious["depth"]) < 1.0


def results_frames(out) -> list[int]:
    rec = json.loads((out / "reconstruction.json").read_text())
    return [f["index"] for f in rec["per_frame"]]


def test_no_bin_no_walls_in_the_recording(tmp_path, capsys):
    path = write_scenario(tmp_path, {**SMALL_RUN, "estimation": {"estimators": ["pca"]}})
    rrd = tmp_path / "run.rrd"
    assert main(["scan", str(path), "--out", str(tmp_path / "scan"), "--rerun", str(rrd)]) == 0
    assert "/world/bin" not in {c.entity_path for c in rc.RrdReader(rrd).stream()}
