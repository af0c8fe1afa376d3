"""The run's Rerun recording, read back (rerun.chunk.RrdReader): what a user opens must hold the
scan, the per-view estimates, the fusion and the final estimates, on the ``frame`` timeline only,
in a transform tree where every camera and estimate reaches the world."""

from __future__ import annotations

import json
from collections import defaultdict

import numpy as np
import pytest
import rerun.chunk as rc

from scanbot.cli import main
from tests.test_cli import SMALL_RUN, verify_rrd, write_scenario


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rec")
    import os

    os.environ["SCANBOT_CACHE_DIR"] = str(tmp / "cache")
    out, rrd = tmp / "run", tmp / "run.rrd"
    assert (
        main(["run", str(write_scenario(tmp, SMALL_RUN)), "--out", str(out), "--rerun", str(rrd), "--quiet"])
        == 0
    )
    chunks = list(rc.RrdReader(rrd).stream())
    return rrd, out, chunks


def columns(chunks, entity: str) -> dict[str, list]:
    """Every column of an entity's chunks, concatenated."""
    out: dict[str, list] = defaultdict(list)
    for c in chunks:
        if c.entity_path == entity:
            batch = c.to_record_batch()
            for name in batch.schema.names:
                if name not in ("log_time", "scan_time", "rerun.controls.RowId"):  # timestamps, ids
                    out[name].extend(batch.column(name).to_pylist())
    return out


def test_the_recording_verifies_and_holds_its_layout_and_properties(recording):
    rrd, _, chunks = recording
    verify_rrd(rrd)
    reader = rc.RrdReader(rrd)
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1
    props = columns(chunks, "/__properties/scanbot")
    assert props and any("run" in str(v) for v in props.values())
    assert rrd.stat().st_size < 100e6


def test_the_archetypes_a_user_needs_are_there(recording):
    _, _, chunks = recording
    kinds = {name.split(":")[0] for c in chunks for name in c.to_record_batch().schema.names if ":" in name}
    for archetype in (
        "Pinhole", "EncodedImage", "DepthImage", "SegmentationImage", "AnnotationContext", "Mesh3D", "Points3D",
        "LineStrips2D", "Boxes2D", "Arrows3D", "Scalars", "TextDocument", "TextLog", "Transform3D",
    ):  # fmt: skip
        assert archetype in kinds, archetype
    entities = {c.entity_path for c in chunks}
    for name in ("pca", "ppf", "line2d"):
        assert (
            f"/world/estimates/{name}/multi/mesh" in entities
            and f"/world/estimates/{name}/single/mesh" in entities
        )
        assert (
            f"/world/estimates/{name}/ransac/mesh" in entities
            or f"/world/estimates/{name}/ransac" not in entities
        )
        assert f"/metrics/{name}/rot_err_deg" in entities
    assert {
        "/metrics/ppf/icp_fitness",
        "/metrics/pca/icp_fitness",
        "/metrics/reconstruction/icp_rmse_mm",
    } <= entities
    assert (
        "/world/fusion/ppf/particle/particles" in entities and "/world/fusion/line2d/ransac/votes" in entities
    )
    summary = columns(chunks, "/summary")["TextDocument:text"]
    assert summary and "| ppf | multi |" in summary[0][0]


def test_one_rgb_per_frame_and_keyframe_data_only_on_keyframes(recording):
    _, out, chunks = recording
    scan = json.loads((out / "scan" / "scan.json").read_text())
    frames, keyframes = list(range(len(scan["frames"]))), scan["keyframes"]
    assert sorted(columns(chunks, "/world/camera/image/rgb")["frame"]) == frames
    assert sorted(columns(chunks, "/world/camera/image/depth")["frame"]) == keyframes
    for entity in (
        "/world/reconstruction/refined",
        "/world/camera/image/segmentation",
        "/world/views/pca/candidates",
    ):
        stamps = set(columns(chunks, entity)["frame"])
        assert stamps and stamps <= set(keyframes), entity
    assert set(columns(chunks, "/world/camera/image/overlay/line2d/boxes")["frame"]) == set(frames)


def test_no_timeline_but_frame_and_scan_time_and_no_leaked_stamps(recording):
    _, _, chunks = recording
    timelines = {t for c in chunks for t in c.timeline_names}
    assert timelines <= {"frame", "scan_time", "log_time"}, timelines
    for c in chunks:  # static data carries no stamp; temporal data always a frame
        if not c.is_static and c.entity_path != "/__properties":
            assert "frame" in c.timeline_names, c.entity_path


def test_every_camera_and_estimate_reaches_the_world(recording):
    _, _, chunks = recording
    parent: dict[str, str] = {}
    used: set[str] = set()
    for c in chunks:
        batch = c.to_record_batch()
        names = batch.schema.names
        for kind in ("Transform3D", "Pinhole"):
            if f"{kind}:child_frame" in names:
                for child, par in zip(batch.column(f"{kind}:child_frame").to_pylist(), batch.column(f"{kind}:parent_frame").to_pylist(), strict=True):  # fmt: skip
                    if child and par:
                        parent[child[0]] = par[0]
        if "CoordinateFrame:frame" in names:
            used.update(f[0] for f in batch.column("CoordinateFrame:frame").to_pylist() if f)
    for frame in (
        used | {"camera_image", "camera_gt_image"} | {f for f in parent if f.startswith("estimate_")}
    ):
        seen, f = [], frame
        while f != "world":
            assert f in parent and f not in seen, f"{frame}: no path to the world (stuck at {f})"
            seen.append(f)
            f = parent[f]
    assert any(f.startswith("estimate_ppf_") for f in parent)


def test_coordinate_frames_are_static_so_every_time_has_a_transform_path(recording):
    # a CoordinateFrame logged only at one frame leaves the entity without a path at the others
    _, _, chunks = recording
    temporal = {c.entity_path for c in chunks if not c.is_static and "CoordinateFrame:frame" in c.to_record_batch().schema.names}  # fmt: skip
    assert temporal == set()
    static = {c.entity_path for c in chunks if c.is_static and "CoordinateFrame:frame" in c.to_record_batch().schema.names}  # fmt: skip
    assert {
        "/world/camera/image/rgb",
        "/world/views/ppf/candidates",
        "/world/fusion/ppf/particle/particles",
    } <= static


def test_masks_and_outlines_draw_over_the_rgb(recording):
    _, _, chunks = recording

    def order(entity: str, archetype: str) -> float:
        values = [v for v in columns(chunks, entity)[f"{archetype}:draw_order"] if v]
        assert values, f"{entity}: no draw order"
        return values[0][0]

    rgb = order("/world/camera/image/rgb", "EncodedImage")
    assert rgb < order("/world/camera/image/mask", "SegmentationImage")
    assert rgb < order("/world/camera/image/segmentation", "SegmentationImage")
    assert order("/world/camera/image/mask", "SegmentationImage") < 10.0  # Boxes2D default (LineStrips2D: 20)


def test_outlines_project_a_known_pose_onto_its_image(recording):
    # the truth's outline at frame 0 lies around the object's true projection
    _, out, chunks = recording
    cols = columns(chunks, "/world/camera/image/overlay/truth")
    strips = cols["LineStrips2D:strips"][cols["frame"].index(0)]
    pts = np.array([p for strip in strips for p in strip])
    scan = json.loads((out / "scan" / "scan.json").read_text())
    i = scan["intrinsics"]
    assert np.all(np.isfinite(pts)) and len(pts) > 20
    assert 0 < np.median(pts[:, 0]) < i["width"] and 0 < np.median(pts[:, 1]) < i["height"]
