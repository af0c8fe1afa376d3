"""The LINE-2D template library against renders of its own stored poses: every template's
rotation, distance and aim point, put back into the renderer, must give the mask it stored. The
in-plane turns, their sign, the upright camera and the view sampling follow from that; so does the
cache's refusal of a damaged file."""

import numpy as np
import pytest

from scanbot.config import Line2DSpec
from scanbot.estimators.line2d_library import load_or_build_library, view_directions
from scanbot.geometry.se3 import inv_T, make_T
from scanbot.models import get_model
from tests.estimators.test_line2d import INTR, render

STEP_DEG = 45.0  # 8 in-plane turns per view: the odd ones are resampled, the even ones exact
SPEC = Line2DSpec(subdivisions=0, min_elevation_deg=20.0, inplane_step_deg=STEP_DEG)


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SCANBOT_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


@pytest.fixture(scope="module")
def tee_library(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SCANBOT_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))
        return load_or_build_library(get_model("pvc_tee"), INTR, SPEC, (0.45,), progress=False)


def _render_template(info, lib, i):
    """The object at template i's stored pose: its bounding-box centre on the optical axis at the
    stored distance (where the camera aimed), turned by the stored rotation."""
    R, d = lib.R_cam_obj[i], lib.distance_m[i]
    T_cam_obj = make_T(R, np.array([0.0, 0.0, d]) - R @ lib.anchor_obj)
    return render(info, inv_T(T_cam_obj))


def test_every_template_renders_its_own_mask_at_its_stored_pose(tee_library):
    info, lib = get_model("pvc_tee"), tee_library
    turns = int(360 / STEP_DEG)
    assert len(lib) == len(view_directions(SPEC.subdivisions, SPEC.min_elevation_deg)) * turns
    assert np.allclose(lib.anchor_obj, info.centre_m) and np.all(lib.distance_m == 0.45)
    for i in range(len(lib)):
        _, depth = _render_template(info, lib, i)
        x, y, w, h = lib.boxes[i]
        rendered = (depth > 0)[y : y + h, x : x + w]
        stored = lib.masks[i]
        assert stored.shape == (h, w)
        iou = (rendered & stored).sum() / (rendered | stored).sum()
        # quarter turns move whole pixels; the others are resampled (nearest), a pixel at the rim
        exact = (i % turns) % 2 == 0
        assert iou >= (0.995 if exact else 0.96), (i, iou)
        # the aim point is the principal point, whatever the turn (turns are about it)
        assert np.allclose(lib.anchor_px[i] + (x, y), (INTR.cx, INTR.cy))
        offset = lib.distance_m[i] - np.median(depth[depth > 0])
        assert abs(offset - lib.anchor_depth_offset_m[i]) < (1e-6 if exact else 1e-3)


def test_a_views_turns_are_exact_multiples_of_the_step_from_an_upright_camera(tee_library):
    lib, turns = tee_library, int(360 / STEP_DEG)
    z_obj = np.array([0.0, 0.0, 1.0])
    for first in range(0, len(lib), turns):
        R0 = lib.R_cam_obj[first]
        # upright: the unturned camera's x axis (the image rows) is horizontal
        assert abs(R0[0] @ z_obj) < 1e-9
        for k in range(turns):
            rel = lib.R_cam_obj[first + k] @ R0.T  # a turn about the optical axis
            assert np.allclose(rel[2], [0, 0, 1], atol=1e-9)
            # an image turned counter-clockwise is the camera turned clockwise about its axis
            angle = np.degrees(np.arctan2(rel[1, 0], rel[0, 0]))
            assert np.isclose((angle + k * STEP_DEG + 180) % 360 - 180, 0.0, atol=1e-9), (k, angle)


def test_a_view_from_straight_above_keeps_the_camera_rows_along_the_object_x_axis():
    # icosphere subdivision 1 has a vertex at the pole; above 80 degrees it is the only one
    spec = Line2DSpec(subdivisions=1, min_elevation_deg=80.0, inplane_step_deg=90.0)
    assert len(view_directions(1, 80.0)) == 1
    lib = load_or_build_library(get_model("pvc_tee"), INTR, spec, (0.45,), progress=False)
    assert len(lib) == 4
    R0 = lib.R_cam_obj[0]
    assert np.allclose(R0[2], [0.0, 0.0, -1.0], atol=1e-9)  # looking down
    assert np.isclose(abs(R0[1] @ [1.0, 0.0, 0.0]), 1.0, atol=1e-9)


def test_view_directions_keep_a_vertex_exactly_at_the_minimum_elevation_and_none_below():
    v = view_directions(1, 0.0)
    assert np.allclose(np.linalg.norm(v, axis=1), 1.0)
    elevations = np.degrees(np.arcsin(v[:, 2]))
    for e in np.unique(np.round(elevations[elevations > 0], 9)):
        for limit in (float(e), float(e) + 0.5):
            kept = np.degrees(np.arcsin(view_directions(1, limit)[:, 2]))
            assert len(kept) == np.sum(elevations >= limit - 1e-6), limit
            assert np.all(kept >= limit - 1e-6)


def test_building_shows_a_progress_bar_and_times_itself_and_the_cache_keeps_the_time(capsys, status_lines):
    import time

    info = get_model("pvc_elbow")
    spec = Line2DSpec(subdivisions=0, min_elevation_deg=20.0, inplane_step_deg=180.0)
    t0 = time.perf_counter()
    built = load_or_build_library(info, INTR, spec, (0.45,))  # a bar unless told otherwise
    elapsed = time.perf_counter() - t0
    bar = capsys.readouterr().err
    assert "templates pvc_elbow" in bar and "view" in bar
    assert 0.0 < built.build_s <= elapsed
    loaded = load_or_build_library(info, INTR, spec, (0.45,), progress=True)
    assert loaded.from_cache and loaded.build_s == built.build_s
    # nothing to build, no bar: one status line saying where the library came from
    assert capsys.readouterr().err.startswith("scanbot: LINE-2D templates of pvc_elbow: 8 reused from ")


def test_a_cache_whose_masks_do_not_add_up_is_rebuilt(cache, capsys):
    info = get_model("pvc_elbow")
    spec = Line2DSpec(subdivisions=0, min_elevation_deg=20.0, inplane_step_deg=180.0)
    built = load_or_build_library(info, INTR, spec, (0.45,), progress=False)
    assert "view/s" not in capsys.readouterr().err  # no bar when told so
    meta = next((cache / "line2d").iterdir()) / "meta.npz"
    with np.load(meta) as z:
        fields = {k: z[k] for k in z.files}
    fields["mask_lengths"] = fields["mask_lengths"][:-1]  # one mask fewer than templates
    np.savez_compressed(meta, **fields)
    rebuilt = load_or_build_library(info, INTR, spec, (0.45,), progress=False)
    assert not rebuilt.from_cache and len(rebuilt.masks) == len(rebuilt) == len(built)


def catalogue(folder, entries: dict[str, str]):
    """A catalogue in ``folder``: each name an entry of the repository's catalogue (its mesh
    copied under the new name)."""
    import json
    import shutil

    from scanbot.models import models_dir

    folder.mkdir()
    source = json.loads((models_dir() / "models_info.json").read_text())
    info = {}
    for k, (name, of) in enumerate(entries.items(), start=1):
        shutil.copyfile(models_dir() / source[of]["file"], folder / f"{name}.ply")
        info[name] = {**source[of], "obj_id": k, "file": f"{name}.ply"}
    (folder / "models_info.json").write_text(json.dumps(info))
    return folder


def test_the_library_is_keyed_by_the_mesh_not_its_name(cache, tmp_path, status_lines, capsys):
    from scanbot.bop.export import write_models

    spec = Line2DSpec(subdivisions=0, min_elevation_deg=20.0, inplane_step_deg=180.0)
    built = load_or_build_library(get_model("pvc_elbow"), INTR, spec, (0.45,), progress=False)
    assert "LINE-2D templates of pvc_elbow: rendering" in capsys.readouterr().err
    # the same mesh as a BOP export writes it (obj_000001.ply), and under a name of the user's
    write_models(tmp_path / "bop_models", [get_model("pvc_elbow")])
    renamed = catalogue(tmp_path / "mine", {"my_elbow": "pvc_elbow", "other": "pvc_tee"})
    for info in (get_model("obj_000001", tmp_path / "bop_models"), get_model("my_elbow", renamed)):
        again = load_or_build_library(info, INTR, spec, (0.45,), progress=False)
        assert again.from_cache and np.array_equal(again.R_cam_obj, built.R_cam_obj)
        assert f"LINE-2D templates of {info.name}: {len(built)} reused from" in capsys.readouterr().err
    assert len(list((cache / "line2d").iterdir())) == 1
    # another mesh under a name used before is built anew
    swapped = catalogue(tmp_path / "swapped", {"my_elbow": "pvc_tee"})
    other = load_or_build_library(get_model("my_elbow", swapped), INTR, spec, (0.45,), progress=False)
    assert not other.from_cache and len(list((cache / "line2d").iterdir())) == 2
