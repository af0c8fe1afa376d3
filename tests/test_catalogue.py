"""Every classic catalogue mistake gets a clear answer before any work is done, through the CLI
(scan, run, compare): the exit status, the message, and nothing left behind on an error."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import trimesh

from scanbot.cli import main
from scanbot.errors import ScanbotWarning
from scanbot.models import check_models, get_model, load_mesh
from tests.conftest import REPO
from tests.test_cli import SMALL_RUN, write_scenario

LENGTHS = ("diameter", "min_x", "min_y", "min_z", "size_x", "size_y", "size_z")


@pytest.fixture
def catalogue(tmp_path, monkeypatch):
    """A copy of models/ that a test may break; scanbot reads it through SCANBOT_MODELS_DIR."""
    models = tmp_path / "models"
    shutil.copytree(REPO / "models", models)
    monkeypatch.setenv("SCANBOT_MODELS_DIR", str(models))
    monkeypatch.setenv("SCANBOT_CACHE_DIR", str(tmp_path / "cache"))
    return models


def edit_info(models: Path, name: str, change) -> None:
    info = json.loads((models / "models_info.json").read_text())
    change(info[name])
    (models / "models_info.json").write_text(json.dumps(info))


def edit_mesh(models: Path, name: str, change) -> None:
    mesh = trimesh.load_mesh(models / f"{name}.ply", process=False)
    change(mesh)
    mesh.export(models / f"{name}.ply")


def command(kind: str, scenario: Path, out: Path, *extra: str) -> list[str]:
    if kind == "compare":
        return [
            "compare",
            str(scenario),
            "--trials",
            "1",
            "--workers",
            "1",
            "--out",
            str(out),
            "--quiet",
            *extra,
        ]
    return [kind, str(scenario), "--out", str(out), "--quiet", *extra]


def run_cli(capsys, args) -> tuple[int, str]:
    code = main(args)
    captured = capsys.readouterr()
    return code, captured.out + captured.err


def metres_info(models):
    edit_info(models, "pvc_tee", lambda e: e.update({k: e[k] * 1e-3 for k in LENGTHS}))


def metres_mesh(models):
    edit_mesh(models, "pvc_tee", lambda m: m.apply_scale(1e-3))


def truncated_stl(models):
    mesh = trimesh.load_mesh(models / "pvc_tee.ply", process=False)
    data = mesh.export(file_type="stl")
    (models / "pvc_tee.stl").write_bytes(data[: len(data) // 2])
    edit_info(models, "pvc_tee", lambda e: e.update(file="pvc_tee.stl"))


def wrong_extent(models):
    edit_info(models, "pvc_tee", lambda e: e.update(size_y=e["size_y"] * 1.05))


ERRORS = [
    (
        metres_info,
        "models_info.json says pvc_tee is 0.1309 mm across, the mesh is 130.9 mm: models_info.json must be in mm",
    ),
    (metres_mesh, "the mesh of pvc_tee (pvc_tee.ply) is 0.1309 mm across"),
    (metres_mesh, "the mesh must be in mm. The mesh looks in metres: times 1000 it is 130.9 mm across"),
    (truncated_stl, "pvc_tee.stl cannot be read (truncated?): the header promises"),
    (wrong_extent, "'size_y' of pvc_tee is 87.15 mm, the mesh's is 83 mm"),
]


@pytest.mark.parametrize("kind", ["scan", "run", "compare"])
@pytest.mark.parametrize(
    ("mistake", "message"), ERRORS, ids=["info-in-m", "mesh-in-m", "mesh-in-m-hint", "truncated", "extent"]
)
def test_catalogue_mistakes_stop_before_any_work(tmp_path, catalogue, capsys, kind, mistake, message):
    mistake(catalogue)
    out = tmp_path / "out"
    code, text = run_cli(capsys, command(kind, write_scenario(tmp_path, SMALL_RUN), out))
    assert code == 2 and message in text and "Traceback" not in text
    assert not out.exists()  # no calibration, no scan, no results
    assert not (tmp_path / "cache" / "handeye").exists()


@pytest.mark.parametrize("kind", ["scan", "run", "compare"])
def test_nan_or_inf_anywhere_in_a_scenario_names_the_key(tmp_path, capsys, kind):
    path = tmp_path / "s.yaml"
    path.write_text("camera:\n  T_tool_cam:\n    translation_m: [0.0, .nan, 0.035]\n")
    code, text = run_cli(capsys, command(kind, path, tmp_path / "out"))
    assert code == 2 and "'camera.T_tool_cam.translation_m[1]' must be a finite number, got nan" in text
    path.write_text("encoders:\n  latency_s: .inf\n")
    code, text = run_cli(capsys, command(kind, path, tmp_path / "out"))
    assert code == 2 and "'encoders.latency_s' must be a finite number, got inf" in text
    assert not (tmp_path / "out").exists()


def test_an_inside_out_mesh_is_turned_right_with_a_warning(tmp_path, catalogue, capsys):
    original = load_mesh(get_model("pvc_tee"))
    edit_mesh(catalogue, "pvc_tee", lambda m: m.invert())
    with pytest.warns(ScanbotWarning, match="is inside out"):
        check_models(["pvc_tee"])
    fixed = load_mesh(get_model("pvc_tee"))
    assert fixed.volume > 0 and np.allclose(fixed.face_normals, original.face_normals)
    scenario = write_scenario(tmp_path, SMALL_RUN)
    for args in (
        command("scan", scenario, tmp_path / "scan"),
        command("compare", scenario, tmp_path / "compare", "--estimators", "ppf", "--fusion", "ransac"),
    ):
        code, text = run_cli(capsys, args)
        assert code == 0 and "warning: mesh file" in text and "is inside out" in text, text


def test_a_mesh_with_inward_wound_patches_is_turned_outward_with_a_warning(tmp_path, catalogue, capsys):
    original = load_mesh(get_model("pvc_tee"))

    def turn_one_end(mesh):  # the faces of one branch's end, wound inward as a CAD export may leave them
        faces = np.array(mesh.faces)
        end = mesh.triangles_center[:, 0] > mesh.bounds[1, 0] - 1.0
        faces[end] = faces[end][:, ::-1]
        mesh.faces = faces

    edit_mesh(catalogue, "pvc_tee", turn_one_end)
    with pytest.warns(
        ScanbotWarning, match=r"has \d+ of 1976 faces \(\d+\.\d% of its surface\) wound inward"
    ):
        check_models(["pvc_tee"])
    fixed = load_mesh(get_model("pvc_tee"))
    assert np.allclose(fixed.face_normals, original.face_normals) and fixed.is_winding_consistent
    code, text = run_cli(capsys, command("scan", write_scenario(tmp_path, SMALL_RUN), tmp_path / "scan"))
    assert code == 0 and "wound inward" in text and "scanbot turned them outward" in text, text


def offset_origin(models):
    """The tee's mesh moved 40 / -25 / 10 mm off its origin, models_info.json to match (the
    bounding box moves, and each symmetry S becomes shift . S . shift^-1)."""
    shift = np.eye(4)
    shift[:3, 3] = [40.0, -25.0, 10.0]

    def move(entry):
        entry.update(
            {k: entry[k] + d for k, d in zip(("min_x", "min_y", "min_z"), shift[:3, 3], strict=True)}
        )
        entry["symmetries_discrete"] = [
            (shift @ np.reshape(S, (4, 4)) @ np.linalg.inv(shift)).ravel().tolist()
            for S in entry["symmetries_discrete"]
        ]

    edit_mesh(models, "pvc_tee", lambda m: m.apply_translation(shift[:3, 3]))
    edit_info(models, "pvc_tee", move)


def test_any_origin_works_and_poses_stay_in_the_users_model_frame(tmp_path, catalogue, capsys):
    offset_origin(catalogue)
    check_models(["pvc_tee"])
    out = tmp_path / "run"
    code, text = run_cli(capsys, command("run", write_scenario(tmp_path, SMALL_RUN), out))
    assert code == 0, text
    results = json.loads((out / "results.json").read_text())
    T_gt = np.asarray(results["estimators"]["ppf"]["multi"]["T_base_obj_gt"])
    # the user's frame: the bounding-box centre lies where the scenario put it, 40 mm off the origin
    centre = T_gt[:3, :3] @ get_model("pvc_tee").centre_m + T_gt[:3, 3]
    assert np.allclose(
        centre[:2], SMALL_RUN.get("objects", [{"position_xy_m": [0.55, 0.0]}])[0]["position_xy_m"], atol=1e-9
    )
    assert np.linalg.norm(T_gt[:3, 3] - centre) > 0.04
    for name in ("pca", "ppf"):  # as with the tee centred on its origin (tests/test_cli.py)
        assert results["estimators"][name]["multi"]["success"], (name, results["estimators"][name]["multi"])
    assert (
        results["estimators"]["line2d"]["multi"]["add_s_mm"] < 6.0
    )  # 4.5 mm centred, at this coarse sampling


def test_a_symmetry_that_does_not_map_the_mesh_onto_itself_is_refused(tmp_path, catalogue, capsys):
    # the mesh moved off its origin but the symmetry left about the old one
    edit_mesh(catalogue, "pvc_tee", lambda m: m.apply_translation([40.0, -25.0, 10.0]))
    edit_info(
        catalogue,
        "pvc_tee",
        lambda e: e.update(min_x=e["min_x"] + 40, min_y=e["min_y"] - 25, min_z=e["min_z"] + 10),
    )
    code, text = run_cli(capsys, command("run", write_scenario(tmp_path, SMALL_RUN), tmp_path / "out"))
    assert code == 2 and "symmetries_discrete[0] of pvc_tee moves its surface up to" in text
    assert not (tmp_path / "out").exists()


def test_an_entry_without_diameter_blocks_no_other_model_and_is_computed(tmp_path, catalogue, capsys):
    edit_info(catalogue, "pvc_valve", lambda e: [e.pop(k) for k in ("diameter", "size_x")])
    edit_info(catalogue, "pvc_elbow", lambda e: e.update(symmetries_discrete="broken"))
    code, text = run_cli(capsys, command("scan", write_scenario(tmp_path, SMALL_RUN), tmp_path / "tee"))
    assert code == 0 and "warning" not in text  # the tee does not care about the valve or the elbow
    valve = {**SMALL_RUN, "objects": [{"model": "pvc_valve"}]}
    code, text = run_cli(
        capsys, command("scan", write_scenario(tmp_path, valve, "v.yaml"), tmp_path / "valve")
    )
    assert (
        code == 0
        and "entry 'pvc_valve' has no diameter, size_x: computed from the mesh (diameter 146.0 mm, size_x 125.0 mm)"
        in text
    )
    elbow = {**SMALL_RUN, "objects": [{"model": "pvc_elbow"}]}
    code, text = run_cli(
        capsys, command("scan", write_scenario(tmp_path, elbow, "e.yaml"), tmp_path / "elbow")
    )
    assert code == 2 and "entry 'pvc_elbow': symmetries must be flattened 4x4 matrices" in text


def test_all_fusion_weights_zero_is_no_estimate_with_the_reason(tmp_path, catalogue, capsys):
    # a normal agreement no correspondence can meet: every ICP fitness is 0
    args = command("run", write_scenario(tmp_path, SMALL_RUN), tmp_path / "run", "--estimators", "ppf")
    code, text = run_cli(capsys, [*args, "--set", "estimators.ppf.icp.max_normal_angle_deg=1e-4"])
    assert code == 0, text
    fusion = json.loads((tmp_path / "run" / "results.json").read_text())["estimators"]["ppf"]["fusion"]
    for strategy, e in fusion.items():
        assert e["T_base_obj"] is None and "scores 0" in e["no_estimate_reason"], strategy
    assert "no estimate: every per-view estimate scores 0" in text
