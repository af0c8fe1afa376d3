"""``scanbot add-model`` and the catalogue guidance: a raw mesh becomes a working entry (mm, +z up,
centred, its symmetries found), a size off by a round factor is named with its likely cause, a
mesh with holes or parts is named with what that costs, and a declared symmetry a coarse mesh
only approximates is accepted with its measured deviation, a wrong one refused."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import trimesh

from scanbot.add_model import add_model
from scanbot.cli import main
from scanbot.errors import ModelError, ScanbotWarning
from scanbot.models import check_models, get_model, load_mesh


def y_up_cylinder(tmp_path, *, scale=1.0, name="can.stl"):
    """A Ø60 x 100 mm can lying as a Y-up exporter writes it: its axis along y, off-centre."""
    mesh = trimesh.creation.cylinder(radius=30.0, height=100.0, sections=96)
    mesh.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))  # z -> y
    mesh.apply_translation([12.0, 80.0, -7.0])
    mesh.apply_scale(scale)
    path = tmp_path / name
    mesh.export(path)
    return path


def test_a_y_up_mesh_in_metres_becomes_an_upright_centred_entry_with_its_symmetries(tmp_path, capsys):
    mesh = y_up_cylinder(tmp_path, scale=1e-3)
    code = main(
        [
            "add-model",
            str(mesh),
            "--name",
            "can",
            "--up",
            "y",
            "--scale",
            "1000",
            "--models-dir",
            str(tmp_path / "cat"),
        ]
    )
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert "60.0 x 60.0 x 100.0 mm" in printed and "continuous about [0.0, 0.0, 1.0]" in printed
    info = get_model("can", tmp_path / "cat")
    assert np.allclose(info.size_m, [0.06, 0.06, 0.1], atol=1e-4)  # upright: its axis is z
    assert np.allclose(info.centre_m, 0, atol=1e-6)  # the origin at the bounding-box centre
    assert len(info.symmetries_continuous) == 1 and np.allclose(info.symmetries_continuous[0][0], [0, 0, 1])
    # upside down is a symmetry of a plain cylinder: the half turns about x and y were found
    flips = [np.round(S[:3, :3]).astype(int).tolist() for S in info.symmetries_discrete]
    assert [[1, 0, 0], [0, -1, 0], [0, 0, -1]] in flips and [[-1, 0, 0], [0, 1, 0], [0, 0, -1]] in flips
    with warnings.catch_warnings():
        warnings.simplefilter("error", ScanbotWarning)
        check_models(["can"], tmp_path / "cat")  # a clean entry: no warning
    assert (tmp_path / "cat" / "can.png").stat().st_size > 10_000
    mesh_m = load_mesh(info)
    assert mesh_m.is_watertight and mesh_m.volume > 0


def test_a_box_gets_its_three_half_turns_and_no_quarter_turn(tmp_path):
    trimesh.creation.box((90.0, 30.0, 20.0)).export(tmp_path / "bar.ply")
    added = add_model(tmp_path / "bar.ply", "bar", directory=tmp_path / "cat")
    turns = sorted(
        np.degrees(np.arccos((np.trace(np.reshape(S, (4, 4))[:3, :3]) - 1) / 2)).round()
        for S in added.symmetries_discrete
    )
    assert turns == [180.0, 180.0, 180.0] and added.symmetries_continuous == []


def test_a_mesh_in_metres_or_a_lost_mesh_scale_is_named_with_the_factor(tmp_path):
    mesh = y_up_cylinder(tmp_path, scale=1e-3)
    with pytest.raises(ModelError, match=r"looks in metres: times 1000 .* --scale 1000"):
        add_model(mesh, "can", directory=tmp_path / "cat")
    with pytest.raises(ModelError, match=r"looks in micrometres: times 0.001"):
        add_model(y_up_cylinder(tmp_path, scale=1000, name="um.stl"), "can", directory=tmp_path / "cat")
    assert not (tmp_path / "cat").exists()  # nothing written
    # in a catalogue: the mesh 10 x smaller than its models_info.json says (a URDF's <mesh scale="10 10 10">)
    cat = tmp_path / "cat2"
    add_model(y_up_cylinder(tmp_path), "can", directory=cat)
    trimesh.load_mesh(cat / "can.ply").apply_scale(0.1).export(cat / "can.ply")
    with pytest.raises(ModelError, match=r"times 10 it is 116.6 mm across.*<mesh scale"):
        check_models(["can"], cat)


def test_open_and_multi_part_meshes_are_named_with_what_that_costs(tmp_path):
    box = trimesh.creation.box((60.0, 40.0, 30.0))
    box.update_faces(np.arange(len(box.faces)) != 0)  # one triangle missing: a hole
    two = trimesh.util.concatenate(
        [box, trimesh.creation.icosphere(radius=8.0).apply_translation([50, 0, 0])]
    )
    two.export(tmp_path / "two.stl")
    added = add_model(tmp_path / "two.stl", "two", directory=tmp_path / "cat")
    assert any("3 open edges" in n and "2 separate parts" in n and "MSSD" in n for n in added.notes), (
        added.notes
    )
    with pytest.warns(ScanbotWarning, match=r"3 open edges \(holes in its surface\), 2 separate parts"):
        check_models(["two"], tmp_path / "cat")


def test_a_mesh_assembled_from_patches_wound_both_ways_is_written_wound_outward(tmp_path):
    # a housing as a CAD export leaves it: a box whose two ends and top were written inward
    box = trimesh.creation.box((90.0, 25.0, 25.0))
    n = box.face_normals
    inward = (np.abs(n[:, 0]) > 0.5) | (n[:, 2] > 0.5)
    faces = np.array(box.faces)
    faces[inward] = faces[inward][:, ::-1]
    trimesh.Trimesh(box.vertices, faces, process=False).export(tmp_path / "housing.stl")
    added = add_model(tmp_path / "housing.stl", "housing", directory=tmp_path / "cat")
    assert any(f"{inward.sum()} faces" in n and "wound inward: turned outward" in n for n in added.notes), (
        added.notes
    )
    written = trimesh.load_mesh(tmp_path / "cat" / "housing.ply", process=False)
    assert written.is_winding_consistent and written.volume == pytest.approx(90 * 25 * 25)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the entry it wrote needs no turning when read
        check_models(["housing"], tmp_path / "cat")


def _catalogue_with(tmp_path, mesh: trimesh.Trimesh, symmetry: dict, tolerance=None):
    cat = tmp_path / "cat"
    cat.mkdir()
    mesh.export(cat / "thing.ply")
    entry = {"obj_id": 1, "symmetries_continuous": [symmetry]} if "axis" in symmetry else {
        "obj_id": 1, "symmetries_discrete": [symmetry["T"]]}  # fmt: skip
    if tolerance is not None:
        entry["symmetry_tolerance"] = tolerance
    (cat / "models_info.json").write_text(json.dumps({"thing": entry}))
    return cat


def test_a_coarse_mesh_of_a_symmetric_object_is_accepted_with_its_deviation(tmp_path):
    # a 10-sided can declared continuous about its axis: off by up to r (1 - cos 18 deg) = 1.6 mm
    can = trimesh.creation.cylinder(radius=33.0, height=100.0, sections=10)
    cat = _catalogue_with(tmp_path, can, {"axis": [0, 0, 1], "offset": [0, 0, 0]})
    with pytest.warns(
        ScanbotWarning,
        match=r"moves its faceted surface up to 1\.\d+ mm off itself \(1\.\d % of the diameter\): accepted",
    ):
        check_models(["thing"], cat)


def test_a_clearly_wrong_symmetry_is_refused_unless_the_tolerance_is_raised(tmp_path):
    bar = trimesh.creation.box((90.0, 30.0, 20.0))
    quarter = np.round(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 0, 1]), 12).ravel().tolist()
    cat = _catalogue_with(tmp_path, bar, {"T": quarter})
    with pytest.raises(ModelError, match=r"beyond the 5 % a coarse mesh may miss by.*'symmetry_tolerance'"):
        check_models(["thing"], cat)
    (tmp_path / "b").mkdir()
    loose = _catalogue_with(tmp_path / "b", bar, {"T": quarter}, tolerance=0.5)
    with pytest.warns(ScanbotWarning, match="accepted as declared"):
        check_models(["thing"], loose)


def test_add_model_refuses_bad_input_by_name(tmp_path, capsys):
    trimesh.creation.box((60.0, 40.0, 30.0)).export(tmp_path / "box.stl")
    (tmp_path / "notes.txt").write_text("not a mesh")
    cases = [
        (["add-model", str(tmp_path / "nope.stl"), "--name", "x"], "is not a file"),
        (["add-model", str(tmp_path / "notes.txt"), "--name", "x"], "scanbot reads .ply, .stl, .obj"),
        (["add-model", str(tmp_path / "box.stl"), "--name", "a b"], "use letters, digits"),
        (
            ["add-model", str(tmp_path / "box.stl"), "--name", "x", "--scale", "-2"],
            "must be a positive factor",
        ),
    ]
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "models_info.json").write_text("{not json")
    assert (
        main(
            ["add-model", str(tmp_path / "box.stl"), "--name", "x", "--models-dir", str(tmp_path / "broken")]
        )
        == 2
    )
    assert "is not valid JSON" in capsys.readouterr().err
    for argv, message in cases:
        assert main([*argv, "--models-dir", str(tmp_path / "cat")]) == 2
        assert message in capsys.readouterr().err
    add = ["add-model", str(tmp_path / "box.stl"), "--name", "box", "--models-dir", str(tmp_path / "cat")]
    assert main(add) == 0
    capsys.readouterr()
    assert main(add) == 0 and "already has this entry, unchanged" in capsys.readouterr().out  # run again
    trimesh.creation.box((80.0, 40.0, 30.0)).export(tmp_path / "box.stl")
    assert main(add) == 2  # another mesh under that name
    err = capsys.readouterr().err
    assert "already has another entry 'box'" in err and "--replace" in err
    argv = [
        "add-model",
        str(tmp_path / "box.stl"),
        "--name",
        "box",
        "--replace",
        "--models-dir",
        str(tmp_path / "cat"),
    ]
    assert main(argv) == 0
    info = get_model("box", tmp_path / "cat")
    assert info.obj_id == 1 and np.isclose(info.size_m[0], 0.08)  # replaced, its obj_id kept
