"""Every bad input of `scanbot scan` gets one clear message, exit code 2, and leaves nothing."""

import json
import shutil
from pathlib import Path

import pytest
import yaml

from scanbot.cli import main
from tests.conftest import REPO, TINY


def write_scenario(tmp_path: Path, data: dict, name: str = "s.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def tiny_with(**changes) -> dict:
    data = json.loads(json.dumps(TINY))
    for key, value in changes.items():
        if isinstance(value, dict):
            data.setdefault(key, {}).update(value)
        else:
            data[key] = value
    return data


def run_cli(args, capsys):
    code = main(["scan", *map(str, args), "--quiet"])
    captured = capsys.readouterr()
    return code, captured.out + captured.err


def assert_nothing_written(tmp_path: Path, out: Path) -> None:
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_scan_writes_a_complete_directory(tmp_path, capsys):
    out = tmp_path / "scan"
    code, text = run_cli([write_scenario(tmp_path, TINY), "--out", out], capsys)
    assert code == 0, text
    assert (out / "scan.json").is_file()
    assert len(list((out / "rgb").glob("*.png"))) == TINY["trajectory"]["frames"]
    # the same scan again is fine (replaced); a different seed into the same dir is refused
    assert run_cli([write_scenario(tmp_path, TINY), "--out", out], capsys)[0] == 0
    code, text = run_cli([write_scenario(tmp_path, TINY), "--out", out, "--seed", "99"], capsys)
    assert code == 2 and "already holds a different scan" in text
    assert (out / "scan.json").is_file()


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (tiny_with(objects=[{"model": "rubber_duck"}]), "unknown object model 'rubber_duck'"),
        (tiny_with(camera={"fxx": 500}), "unknown key 'camera.fxx' (did you mean 'fx'?)"),
        (tiny_with(camera={"fx": "big"}), "'camera.fx' must be a number"),
        (tiny_with(camera={"fy": 100.0}), "must equal 'camera.fx'"),
        (tiny_with(trajectory={"keyframes": 50}), "'trajectory.keyframes' must be within 1..frames"),
        (tiny_with(trajectory={"standoff_m": 1.6}), "out of the UR5's reach"),
        (
            tiny_with(camera={"T_tool_cam": {"rpy_deg": [180.0, 0.0, 0.0]}}),
            "saw the target object in no frame",
        ),
        (tiny_with(objects=[{"model": "pvc_tee", "position_xy_m": [0.5]}]), "must be a list of 2 values"),
    ],
    ids=[
        "unknown-object",
        "unknown-key",
        "wrong-type",
        "non-square-pixels",
        "keyframes",
        "unreachable",
        "sees-nothing",
        "short-list",
    ],
)
def test_bad_scenarios_fail_cleanly(tmp_path, capsys, data, message):
    out = tmp_path / "scan"
    code, text = run_cli(
        [write_scenario(tmp_path, data), "--out", out, "--rerun", tmp_path / "r.rrd"], capsys
    )
    assert code == 2
    assert message in text
    assert "Traceback" not in text
    assert_nothing_written(tmp_path, out)
    assert not (tmp_path / "r.rrd").exists()


def test_malformed_yaml_and_missing_file(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("camera: [unclosed\n")
    code, text = run_cli([bad, "--out", tmp_path / "o"], capsys)
    assert code == 2 and "not valid YAML" in text
    code, text = run_cli([tmp_path / "nope.yaml", "--out", tmp_path / "o"], capsys)
    assert code == 2 and "does not exist" in text


def test_missing_mesh_file(tmp_path, capsys, monkeypatch):
    models = tmp_path / "models"
    shutil.copytree(REPO / "models", models)
    (models / "pvc_tee.ply").unlink()
    monkeypatch.setenv("SCANBOT_MODELS_DIR", str(models))
    out = tmp_path / "scan"
    code, text = run_cli([write_scenario(tmp_path, TINY), "--out", out], capsys)
    assert code == 2 and "pvc_tee.ply is missing" in text
    assert_nothing_written(tmp_path, out)


def test_output_directory_with_other_files_is_refused(tmp_path, capsys):
    out = tmp_path / "scan"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    code, text = run_cli([write_scenario(tmp_path, TINY), "--out", out], capsys)
    assert code == 2 and "holds no scan.json" in text
    assert [p.name for p in out.iterdir()] == ["notes.txt"]


def test_negative_seed_is_refused(tmp_path, capsys):
    code, text = run_cli([write_scenario(tmp_path, TINY), "--out", tmp_path / "o", "--seed", "-1"], capsys)
    assert code == 2 and "non-negative integer" in text
