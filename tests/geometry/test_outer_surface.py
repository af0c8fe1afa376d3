"""Only the surface a camera could see is sampled for a mesh that hides parts inside, and the
inside of an open bore counts as seen."""

import json

import numpy as np
import pytest
import trimesh

from scanbot.errors import ScanbotWarning
from scanbot.estimators import model_cloud
from scanbot.geometry.outer_surface import fibonacci_sphere, outer_samples
from scanbot.models import get_model


def housing_with_a_board_inside() -> trimesh.Trimesh:
    """A 90 x 25 x 25 mm box with a 60 x 15 x 2 mm board floating inside it: two parts."""
    housing = trimesh.creation.box((90.0, 25.0, 25.0))
    board = trimesh.creation.box((60.0, 15.0, 2.0))
    return trimesh.util.concatenate([housing, board])


def samples(mesh: trimesh.Trimesh, count: int = 4000):
    points, face = trimesh.sample.sample_surface_even(mesh, count, seed=0)
    return np.asarray(points), np.asarray(mesh.face_normals[face])


def test_directions_are_unit_and_spread_over_the_sphere():
    d = fibonacci_sphere(64)
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0)
    assert abs(d.mean(axis=0)).max() < 0.02  # balanced: no hemisphere favoured
    assert (d @ d.T - 2 * np.eye(64)).max() < 0.97  # no two nearly alike


def test_a_board_inside_a_housing_is_not_outer_and_the_housing_is():
    mesh = housing_with_a_board_inside()
    points, normals = samples(mesh)
    inside = np.all(np.abs(points) < [30.01, 7.51, 1.01], axis=1)
    outer = outer_samples(mesh, points, normals)
    assert inside.sum() > 100
    assert not outer[inside].any()
    assert outer[~inside].all()


def test_the_inner_wall_of_an_open_tube_is_seen_through_its_ends():
    outer_wall = trimesh.creation.cylinder(radius=20.0, height=60.0, sections=64)
    bore = trimesh.creation.cylinder(radius=15.0, height=60.0, sections=64)
    bore.invert()  # its normals face the axis: the tube's inner wall, open at both ends
    keep = np.abs(outer_wall.face_normals[:, 2]) < 0.5  # the side walls only: an open tube
    tube = trimesh.util.concatenate(
        [trimesh.Trimesh(m.vertices, m.faces[keep_m], process=False)
         for m, keep_m in ((outer_wall, keep), (bore, np.abs(bore.face_normals[:, 2]) < 0.5))]
    )  # fmt: skip
    points, normals = samples(tube)
    assert outer_samples(tube, points, normals).mean() == pytest.approx(1.0)


def test_the_model_cloud_of_a_mesh_with_hidden_parts_samples_its_outside_only(tmp_path):
    mesh = housing_with_a_board_inside()
    mesh.export(tmp_path / "housing.ply")
    entry = {"obj_id": 1, "symmetries_discrete": [], "symmetries_continuous": []}
    (tmp_path / "models_info.json").write_text(json.dumps({"housing": entry}))
    with pytest.warns(ScanbotWarning, match="has no diameter"):  # the entry leaves the sizes out
        cloud = model_cloud(get_model("housing", tmp_path))
    inside = np.all(np.abs(cloud.points * 1000) < [30.01, 7.51, 1.01], axis=1)
    assert not inside.any()
    housing_area_m2 = 2 * (90 * 25 + 90 * 25 + 25 * 25) * 1e-6
    assert cloud.area_m2 == pytest.approx(housing_area_m2, rel=0.05)
    assert np.all((cloud.normals * cloud.points).sum(axis=1) > 0)  # every normal faces outward


@pytest.mark.parametrize("name", ["pvc_tee", "can"])
def test_a_closed_catalogue_mesh_keeps_every_sample(name):
    info = get_model(name)
    cloud = model_cloud(info)
    mesh = trimesh.load_mesh(info.mesh_path, process=False)
    assert cloud.area_m2 == pytest.approx(mesh.area * 1e-6, rel=1e-12)
