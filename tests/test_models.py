import json
import shutil

import numpy as np
import pytest
import trimesh

from scanbot.config import scenario_from_dict
from scanbot.errors import ModelError
from scanbot.models import get_model, load_catalog, load_mesh
from scanbot.sim.world import build_world
from tests.conftest import REPO


def test_catalog_holds_the_four_paper_objects_and_the_four_hard_shapes():
    catalog = load_catalog()
    assert set(catalog) == {
        "pvc_elbow", "pvc_tee", "pvc_valve", "pvc_junction_box", "carton", "can", "profile", "freeform"
    }  # fmt: skip
    assert sorted(i.obj_id for i in catalog.values()) == list(range(1, 9))
    for info in catalog.values():
        mesh = load_mesh(info)
        lo, hi = mesh.bounds
        assert np.allclose((lo + hi) / 2, 0, atol=1e-9)  # BOP: origin at the bounding-box centre
        assert np.allclose(hi - lo, info.size_m, atol=1e-6)
        assert np.allclose(lo, info.min_m, atol=1e-6)
        assert mesh.is_watertight
        assert 0.05 < info.diameter_m < 0.3


@pytest.mark.parametrize(("name", "count"), [("pvc_elbow", 1), ("pvc_tee", 1), ("carton", 3), ("profile", 7)])
def test_declared_symmetries_map_the_surface_onto_itself(name, count):
    info = get_model(name)
    mesh = load_mesh(info)
    assert len(info.symmetries_discrete) == count
    points = mesh.sample(2000, seed=0) if hasattr(mesh, "sample") else mesh.vertices
    for T in info.symmetries_discrete:
        moved = points @ T[:3, :3].T + T[:3, 3]
        _, dist, _ = trimesh.proximity.closest_point_naive(mesh, moved[:300])
        assert dist.max() < 1e-4


def test_the_cans_declared_axis_holds_but_for_its_seam():
    # the axis lies 0.5 mm off the bounding-box centre (the seam widens the box on one side);
    # turned about it, the surface moves by at most the seam's 1 mm (declared away)
    info = get_model("can")
    ((axis, offset),) = info.symmetries_continuous
    assert np.allclose(axis, [0, 0, 1]) and np.allclose(offset, [-0.0005, 0, 0])
    mesh = load_mesh(info)
    points = mesh.sample(2000, seed=0)
    for angle in (0.5, 2.0, 3.5):
        T = trimesh.transformations.rotation_matrix(angle, axis, point=offset)
        _, dist, _ = trimesh.proximity.closest_point_naive(mesh, (points @ T[:3, :3].T + T[:3, 3])[:300])
        assert 0.0 < dist.max() < 0.0011
    # the true body is a cylinder about that axis: 33 mm radius
    body = points[np.abs(points[:, 2]) < 0.04]
    radius = np.hypot(body[:, 0] - offset[0], body[:, 1])
    assert np.median(radius) == pytest.approx(0.033, abs=1e-4)


def test_build_models_writes_the_catalogue_as_committed(tmp_path):
    import subprocess
    import sys

    subprocess.run([sys.executable, str(REPO / "scripts" / "setup" / "build_models.py"), "--out", str(tmp_path)],
                   check=True, capture_output=True)  # fmt: skip
    for path in (REPO / "models").iterdir():
        assert (tmp_path / path.name).read_bytes() == path.read_bytes(), path.name


def test_a_user_added_stl_works_without_code_changes(tmp_path, monkeypatch):
    models = tmp_path / "models"
    shutil.copytree(REPO / "models", models)
    box = trimesh.creation.box(extents=[60.0, 40.0, 30.0])  # millimetres, centred
    box.export(models / "crate.stl")
    info = json.loads((models / "models_info.json").read_text())
    info["crate"] = {
        "obj_id": 9,
        "file": "crate.stl",
        "diameter": float(np.linalg.norm([60, 40, 30])),
        "min_x": -30.0,
        "min_y": -20.0,
        "min_z": -15.0,
        "size_x": 60.0,
        "size_y": 40.0,
        "size_z": 30.0,
        "symmetries_discrete": [],
        "symmetries_continuous": [],
    }
    (models / "models_info.json").write_text(json.dumps(info))
    monkeypatch.setenv("SCANBOT_MODELS_DIR", str(models))
    world = build_world(scenario_from_dict({"objects": [{"model": "crate", "position_xy_m": [0.5, 0.1]}]}))
    # resting on the table: the box centre sits half its height above z = 0
    assert np.allclose(world.target.T_base_obj[:3, 3], [0.5, 0.1, 0.015])


def test_bad_catalogue_entries(tmp_path):
    (tmp_path / "models_info.json").write_text(json.dumps({"thing": {"diameter": 1.0}}))
    with pytest.raises(ModelError, match="thing.ply is missing"):  # the extents would come from it
        load_catalog(tmp_path)
    (tmp_path / "models_info.json").write_text(json.dumps({"thing": {"diameter": "wide"}}))
    with pytest.raises(ModelError, match="'diameter' must be a finite number in mm, got 'wide'"):
        get_model("thing", tmp_path)
    (tmp_path / "models_info.json").write_text("{not json")
    with pytest.raises(ModelError, match="not valid JSON"):
        load_catalog(tmp_path)
    with pytest.raises(ModelError, match="models_info.json is missing"):
        load_catalog(tmp_path / "empty")
