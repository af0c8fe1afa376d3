"""Inward-wound patches are found by ray parity and turned outward, whole patches at a time;
meshes wound right are left exactly as they are."""

import numpy as np
import pytest
import trimesh

from scanbot.geometry.winding import inward_votes, orient_outward, wound_patches
from scanbot.models import get_model, load_mesh_file


def turned(mesh: trimesh.Trimesh, faces: np.ndarray) -> trimesh.Trimesh:
    """A copy with the given faces' winding reversed (their normals point inward)."""
    out = mesh.copy()
    f = np.array(out.faces)
    f[faces] = f[faces][:, ::-1]
    out.faces = f
    return out


def cap(mesh: trimesh.Trimesh, axis: int, above: float) -> np.ndarray:
    """Indices of the faces whose centres lie above ``above`` along ``axis``."""
    return np.nonzero(mesh.triangles_center[:, axis] > above)[0]


@pytest.mark.parametrize("name", ["pvc_tee", "pvc_junction_box", "carton", "profile"])
def test_a_catalogue_mesh_wound_right_is_left_as_it_is(name):
    mesh = load_mesh_file(get_model(name).mesh_path).copy()
    faces = np.array(mesh.faces)
    assert not inward_votes(mesh).any()
    assert orient_outward(mesh) == (0, 0.0)
    assert np.array_equal(mesh.faces, faces)


def test_an_inward_cap_of_a_sphere_is_turned_back():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=40.0)
    top = cap(sphere, 2, 25.0)
    broken = turned(sphere, top)
    assert not broken.is_winding_consistent
    count, share = orient_outward(broken)
    assert count == len(top)
    assert share == pytest.approx(sphere.area_faces[top].sum() / sphere.area, rel=1e-9)
    assert np.array_equal(broken.faces, sphere.faces)
    assert broken.is_winding_consistent and broken.volume > 0


def test_patches_join_faces_across_edges_that_run_opposite_ways():
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=40.0)
    assert len(set(wound_patches(sphere.faces, sphere.vertices))) == 1
    top = cap(sphere, 2, 30.0)
    label = wound_patches(turned(sphere, top).faces, sphere.vertices)
    assert (
        len(set(label[top])) == 1 and len(set(label)) == 2 and label[top[0]] not in set(np.delete(label, top))
    )


def test_an_stl_with_repeated_vertices_and_a_hole_is_oriented_by_patch(tmp_path):
    # a box without its top face, one side wound inward, written as STL (every vertex repeated)
    box = trimesh.creation.box(extents=(60.0, 40.0, 30.0))
    open_box = trimesh.Trimesh(box.vertices, box.faces[box.face_normals[:, 2] < 0.5], process=False)
    side = np.nonzero(open_box.face_normals[:, 0] > 0.5)[0]
    broken = turned(open_box, side)
    path = tmp_path / "open_box.stl"
    broken.export(path)
    read = trimesh.load_mesh(path, process=False)
    assert len(read.vertices) == 3 * len(read.faces)  # no shared vertices
    count, _ = orient_outward(read)
    assert count == len(side)
    # every face's normal points away from the box's centre again
    assert np.all((read.face_normals * read.triangles_center).sum(axis=1) > 0)


def test_a_mesh_whose_faces_all_point_inward_is_turned_whole():
    box = trimesh.creation.box(extents=(50.0, 50.0, 20.0))
    inverted = box.copy()
    inverted.invert()
    count, share = orient_outward(inverted)
    assert count == len(box.faces) and share == pytest.approx(1.0)
    assert inverted.volume > 0
