"""Every 3D view of a run's recording opens readable: the stored layout gives it an eye framed on
what it shows, and no two labels it draws cover each other at any frame. Read back from the .rrd
(the stored blueprint and the logged labels), not from the code that wrote them."""

from __future__ import annotations

import json
from collections import defaultdict

import numpy as np
import pytest
import rerun.chunk as rc

from scanbot.viz.framing import FOV_Y_RAD, VIEW_HEIGHT_PX, Eye, Framing, label_box_px, overlaps, place_labels
from tests.viz.test_recording import recording  # noqa: F401  (the module's recorded run)


def stored_views(rrd) -> dict[str, dict]:
    """The stored blueprint's views: class, name, origin, content rules and eye, by view id."""
    reader = rc.RrdReader(rrd)
    views: dict[str, dict] = defaultdict(dict)
    for chunk in reader.stream(store=reader.blueprints()[0]):
        parts = chunk.entity_path.strip("/").split("/")
        if parts[0] != "view":
            continue
        batch = chunk.to_record_batch()
        row = {n.split(":")[-1]: batch.column(n).to_pylist()[-1] for n in batch.schema.names if ":" in n}
        views[parts[1]].update(
            {("eye_" if parts[2:] == ["EyeControls3D"] else "") + k: v for k, v in row.items()}
        )
    return dict(views)


def first(value):
    while isinstance(value, list):
        value = value[0]
    return value


def eye_of(view: dict) -> Eye:
    assert "eye_position" in view and "eye_look_target" in view, f"{view['display_name']} has no eye"
    return Eye(np.asarray(view["eye_position"][0], float), np.asarray(view["eye_look_target"][0], float))


def included(rules: list[str], entity: str) -> bool:
    """Rerun's entity filter: the most specific matching rule decides (`path/**` is the path and
    everything under it)."""
    best, verdict = -1, False
    for rule in rules:
        sign, path = rule.split(" ", 1)
        subtree = path.endswith("/**")
        root = path[:-3] if subtree else path
        hit = entity == root or (subtree and (root in ("", "/") or entity.startswith(root + "/")))
        weight = len(root) * 2 + (0 if subtree else 1)
        if hit and weight > best:
            best, verdict = weight, sign == "+"
    return verdict


def labelled_points(chunks) -> dict[str, list[tuple[int | None, np.ndarray, list[str]]]]:
    """Per entity, its rows of labelled 3D points that show their labels: (frame or None for
    static, positions, labels)."""
    out: dict[str, list] = defaultdict(list)
    for c in chunks:
        batch = c.to_record_batch()
        names = batch.schema.names
        if "Points3D:labels" not in names:
            continue
        frames = batch.column("frame").to_pylist() if "frame" in names else [None] * batch.num_rows
        positions = batch.column("Points3D:positions").to_pylist()
        labels = batch.column("Points3D:labels").to_pylist()
        shown = batch.column("Points3D:show_labels").to_pylist() if "Points3D:show_labels" in names else None
        for k in range(batch.num_rows):
            if labels[k] and not (shown and first(shown[k]) is False):
                out[c.entity_path].append((frames[k], np.asarray(positions[k], float), labels[k]))
    return out


def at_frame(rows: list, frame: int) -> tuple[np.ndarray, list[str]] | None:
    """Latest-at: the static row, or the last row logged at or before ``frame``."""
    static = [r for r in rows if r[0] is None]
    timed = [r for r in rows if r[0] is not None and r[0] <= frame]
    if timed:
        last = max(timed, key=lambda r: r[0])
        return last[1], last[2]
    return (static[-1][1], static[-1][2]) if static else None


def test_every_3d_view_opens_with_an_eye_on_what_it_shows(recording):  # noqa: F811
    rrd, out, _ = recording
    views = [v for v in stored_views(rrd).values() if first(v.get("class_identifier")) == "3D"]
    names = {first(v["display_name"]) for v in views}
    assert {"pca", "ppf", "line2d"} <= names and any(n.startswith("scene") for n in names)
    scan = json.loads((out / "scan" / "scan.json").read_text())
    centre = np.asarray(scan["objects"][0]["T_base_obj_gt"])[:3, 3]
    cameras = np.array([np.asarray(f["T_base_cam_gt"])[:3, 3] for f in scan["frames"]])
    for v in views:
        eye = eye_of(v)
        assert first(v["space_origin"]) == "/world"
        # what the view is about lies inside its field of view
        wanted = [centre] + (
            [cameras, np.zeros((1, 3))] if first(v["display_name"]).startswith("scene") else []
        )
        px = eye.project_px(np.vstack(wanted))
        assert np.all(np.abs(px[:, 1]) < VIEW_HEIGHT_PX / 2), first(v["display_name"])
        if not first(v["display_name"]).startswith("scene"):  # the estimator tabs: close on the object
            assert np.linalg.norm(eye.target - centre) < 0.03
            distance = np.linalg.norm(eye.position - eye.target)
            assert distance < 0.5, f"the eye is {distance:.2f} m from the object"


def test_no_two_labels_of_a_view_cover_each_other_at_any_frame(recording):  # noqa: F811
    rrd, out, chunks = recording
    labels = labelled_points(chunks)
    assert any(e.startswith("/world/views/") for e in labels), "the candidates' labels are there"
    frames = range(len(json.loads((out / "scan" / "scan.json").read_text())["frames"]))
    checked = 0
    for v in stored_views(rrd).values():
        if first(v.get("class_identifier")) != "3D":
            continue
        eye = eye_of(v)
        rules = v["query"]
        mine = {e: rows for e, rows in labels.items() if included(rules, e)}
        for frame in frames:
            shown = [(p, t) for rows in mine.values() if (row := at_frame(rows, frame))
                     for p, t in zip(row[0], row[1], strict=True)]  # fmt: skip
            px = eye.project_px(np.array([p for p, _ in shown])) if shown else []
            for i in range(len(shown)):
                for j in range(i):
                    assert not overlaps(px[i], shown[i][1], px[j], shown[j][1]), (
                        f"view {first(v['display_name'])!r}, frame {frame}: {shown[i][1]!r} covers {shown[j][1]!r}"
                    )
            checked += len(shown)
    assert checked > 0


def test_the_eye_projects_as_the_viewer_does():
    """The target at the centre; a point at half the field of view's height at the view's edge."""
    eye = Eye(position=np.array([0.0, -1.0, 0.0]), target=np.zeros(3))
    assert np.allclose(eye.project_px(np.zeros(3)), 0.0)
    edge = np.array([0.0, 0.0, np.tan(FOV_Y_RAD / 2)])  # 1 m away, at the top of the field
    assert np.allclose(eye.project_px(edge), [[0.0, VIEW_HEIGHT_PX / 2]])
    assert eye.project_px(np.array([0.1, 0.0, 0.0]))[0, 0] > 0  # +x is to the right seen from -y
    assert eye.metres_per_px(np.zeros(3)) == pytest.approx(2 * np.tan(FOV_Y_RAD / 2) / VIEW_HEIGHT_PX)


def test_labels_on_one_spot_are_raised_apart_and_clear_of_those_taken():
    eye = Framing(np.array([0.5, 0.0, 0.05]), 0.1, np.array([[0.3, -0.2, 0.4]]), True).object_eye
    spot = np.array([0.5, 0.0, 0.05])
    texts = ["single FAIL 89.7 deg 3.0 mm", "hmm FAIL 89.7 deg 3.0 mm", "ransac FAIL 89.6 deg 3.1 mm"]
    taken = [(spot, "0.99 / 1.00")]
    placed = place_labels(eye, [spot] * 3, texts, taken=taken)
    everything = [*taken, *zip(placed, texts, strict=True)]
    px = eye.project_px(np.array([p for p, _ in everything]))
    for i in range(len(everything)):
        for j in range(i):
            assert not overlaps(px[i], everything[i][1], px[j], everything[j][1])
    # raised no further than the labels need: three label heights at most
    rise_px = px[1:, 1] - px[0, 1]
    assert np.all(rise_px > 0) and rise_px.max() < 4 * (label_box_px("x")[1] + 2) / np.cos(0.7)
    assert np.allclose(place_labels(eye, [spot], ["alone"]), [spot])  # nothing in the way: unmoved
