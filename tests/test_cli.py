"""Every bad input of `scanbot scan` gets one clear message, exit code 2, and leaves nothing."""

import json
import shutil
from pathlib import Path

import pytest
import yaml

from scanbot.cli import main
from scripts.check.diff_results import differences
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
    assert code == 2 and "--seed: 'seed' must be at least 0, got -1" in text


SMALL_RUN = tiny_with(
    camera={"width": 320, "height": 240, "fx": 285.15, "fy": 285.15},
    calibration={"poses": 6},
    trajectory={"frames": 6, "keyframes": 6},
    estimators={"line2d": {"subdivisions": 1, "inplane_step_deg": 20.0, "similarity_threshold": 70.0}},
    fusion={"ransac": {"min_inliers": 2}},
)


def verify_rrd(path: Path) -> None:
    import subprocess
    import sys

    rerun = Path(sys.executable).parent / "rerun"
    result = subprocess.run(
        [str(rerun), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr


def test_calibrate_and_reconstruct_end_to_end(tmp_path, capsys):
    scenario = write_scenario(tmp_path, SMALL_RUN)
    code = main(
        ["calibrate", str(scenario), "--out", str(tmp_path / "cal"), "--rerun", str(tmp_path / "cal.rrd")]
    )
    text = capsys.readouterr().out
    assert code == 0, text
    handeye = json.loads((tmp_path / "cal" / "handeye.json").read_text())
    for key in ("T_tool_cam", "method", "per_pose", "error_translation_mm", "error_rotation_deg", "methods"):
        assert key in handeye
    assert "daniilidis" in text and "<- used" in text
    verify_rrd(tmp_path / "cal.rrd")

    out = tmp_path / "rec"
    args = [
        "reconstruct",
        str(scenario),
        "--out",
        str(out),
        "--handeye",
        str(tmp_path / "cal" / "handeye.json"),
        "--rerun",
        str(tmp_path / "rec.rrd"),
        "--quiet",
    ]
    assert main(args) == 0, capsys.readouterr().err
    report = json.loads((out / "reconstruction.json").read_text())
    for key in (
        "mean_surface_distance_mm",
        "p95_surface_distance_mm",
        "completeness_2mm",
        "camera_pose_error",
        "time_per_frame_s",
        "per_frame",
    ):
        assert key in report
    assert report["mean_surface_distance_mm"] < 1.0
    assert (out / "reconstruction.ply").stat().st_size > 1000
    verify_rrd(tmp_path / "rec.rrd")
    # the same run again reuses the scan and replaces the result; no staging files remain
    assert main(args) == 0
    assert "reusing the scan" in capsys.readouterr().err
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []


def test_reconstruct_bad_inputs(tmp_path, capsys):
    scenario = write_scenario(tmp_path, SMALL_RUN)
    bad = tmp_path / "handeye.json"
    bad.write_text("{}")
    code = main(
        ["reconstruct", str(scenario), "--out", str(tmp_path / "r1"), "--handeye", str(bad), "--quiet"]
    )
    assert code == 2 and "not a handeye.json" in capsys.readouterr().err
    foreign = tmp_path / "r2"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("x")
    code = main(["reconstruct", str(scenario), "--out", str(foreign), "--quiet"])
    assert code == 2 and "not a reconstruction's" in capsys.readouterr().err


def test_reconstruct_with_nothing_segmented_exits_2(tmp_path, capsys):
    data = tiny_with(**SMALL_RUN, segmentation={"hsv_low": [0, 0, 0], "hsv_high": [0, 0, 1]})
    code = main(["reconstruct", str(write_scenario(tmp_path, data)), "--out", str(tmp_path / "r"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "no keyframe holds object pixels" in err
    assert not (tmp_path / "r" / "reconstruction.json").exists()


def test_run_end_to_end(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("SCANBOT_CACHE_DIR", str(tmp_path / "cache"))
    scenario = write_scenario(tmp_path, SMALL_RUN)
    out = tmp_path / "run"
    code = main(["run", str(scenario), "--out", str(out), "--rerun", str(tmp_path / "run.rrd"), "--quiet"])
    text = capsys.readouterr().out
    assert code == 0, text
    results = json.loads((out / "results.json").read_text())
    assert set(results["estimators"]) == {"pca", "ppf", "line2d"}
    for name in ("pca", "ppf", "line2d"):
        for mode in ("single", "multi"):
            entry = results["estimators"][name][mode]
            for key in (
                "T_base_obj",
                "T_base_obj_gt",
                "rot_err_deg",
                "trans_err_mm",
                "add_mm",
                "add_s_mm",
                "mssd_mm",
                "success",
                "time_s",
            ):
                assert key in entry
    assert results["estimators"]["ppf"]["multi"]["success"]
    assert "ppf       multi" in text and "line2d    multi" in text
    seg = results["segmentation"]
    assert (
        f"segmentation (colour): target IoU median {seg['target_iou_median']:.2f} over the keyframes" in text
    )
    line2d = results["estimators"]["line2d"]["multi"]
    # LINE-2D's multi view is its RANSAC fusion, computed once: the same entry as fusion.ransac
    assert {"frames", "views", "views_with_estimates", "templates"} <= set(line2d)
    assert line2d["T_base_obj"] == results["estimators"]["line2d"]["fusion"]["ransac"]["T_base_obj"]
    assert line2d["frames"] == line2d["details"]["frames"] and line2d["details"]["ransac_inliers"] >= 2
    assert results["handeye"]["source"] == "calibration/handeye.json (computed)"  # no machine path
    verify_rrd(tmp_path / "run.rrd")

    # the same command again into the same --out: the caches that match are reused, results replaced
    code = main(["run", str(scenario), "--out", str(out), "--rerun", str(tmp_path / "run.rrd"), "--quiet"])
    notes = capsys.readouterr().err
    assert code == 0, notes
    assert "reusing the scan" in notes and "calibration/handeye.json (reused)" in notes
    again = json.loads((out / "results.json").read_text())
    assert differences(results, again, ignore=frozenset({"handeye.source"})) == []
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []
    # the worker process the command spawns before its imports gives the results of none
    alone = tmp_path / "alone"
    argv = ["run", str(scenario), "--out", str(alone), "--set", "estimation.processes=0", "--quiet"]
    assert main(argv) == 0
    capsys.readouterr()
    in_process = json.loads((alone / "results.json").read_text())
    assert differences(results, in_process, ignore=frozenset({"handeye.source"})) == []
    # a new --out takes the calibration from the user cache
    argv = ["run", str(scenario), "--out", str(tmp_path / "run2"), "--estimators", "pca", "--fusion", "none"]
    assert main([*argv, "--quiet"]) == 0
    assert "calibration/handeye.json (from the user cache)" in capsys.readouterr().err
    pca = json.loads((tmp_path / "run2" / "results.json").read_text())["estimators"]["pca"]
    assert {"single", "multi"} <= set(pca) and not pca.get("fusion")  # --fusion none: no strategy ran
    # another scenario into the same --out replaces the stale scan and results
    code = main(["run", str(scenario), "--out", str(out), "--estimators", "pca", "--seed", "5", "--quiet"])
    assert code == 0 and "was made with other settings: scanned again" in capsys.readouterr().err
    assert json.loads((out / "results.json").read_text())["seed"] == 5


def test_run_unknown_estimator_lists_the_known_ones(tmp_path, capsys):
    code = main(
        [
            "run",
            str(write_scenario(tmp_path, SMALL_RUN)),
            "--out",
            str(tmp_path / "r"),
            "--estimators",
            "pca,sift",
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and "unknown estimator(s) sift: choose from line2d, pca, ppf" in err
    assert not (tmp_path / "r").exists()


def test_a_scan_made_with_other_settings_is_refused_naming_them(tmp_path, capsys):
    """The scan is SMALL_RUN's ('tiny', seed 3); a scenario of another name, seed and object may
    not claim it."""
    tiny_scan_dir = tmp_path / "scan"
    assert (
        main(
            [
                "scan",
                str(write_scenario(tmp_path, SMALL_RUN, "small.yaml")),
                "--out",
                str(tiny_scan_dir),
                "--quiet",
            ]
        )
        == 0
    )
    other = write_scenario(
        tmp_path, {**SMALL_RUN, "name": "other", "seed": 4, "objects": [{"model": "pvc_elbow"}]}
    )
    for command in ("run", "reconstruct"):
        out = tmp_path / command
        code = main([command, str(other), "--out", str(out), "--scan", str(tiny_scan_dir), "--quiet"])
        err = capsys.readouterr().err
        assert code == 2, err
        assert f"--scan {tiny_scan_dir} was made with other scan settings (scenario 'tiny', seed 3)" in err
        assert "than 'other', seed 4" in err
        assert (
            "seed: 3 in the scan, 4 here" in err
            and "objects[0].model: pvc_tee in the scan, pvc_elbow here" in err
        )
        assert "--use-scan-settings" in err and "Traceback" not in err
        assert not out.exists()
    # the same scan settings under another name and other estimators are the scan's own
    same = write_scenario(
        tmp_path, {**SMALL_RUN, "name": "renamed", "estimators": {"ppf": {"angle_bins": 24}}}, "same.yaml"
    )
    argv = [
        "reconstruct",
        str(same),
        "--out",
        str(tmp_path / "same"),
        "--scan",
        str(tiny_scan_dir),
        "--quiet",
    ]
    assert main(argv) == 0, capsys.readouterr().err
    assert json.loads((tmp_path / "same" / "reconstruction.json").read_text())["scenario"] == "renamed"
    capsys.readouterr()
    # --use-scan-settings: the scan's settings, name and seed win, and every report carries them
    out = tmp_path / "as-scanned"
    argv = ["run", str(other), "--out", str(out), "--scan", str(tiny_scan_dir), "--use-scan-settings"]
    code = main([*argv, "--estimators", "pca", "--fusion", "none", "--quiet"])
    text = capsys.readouterr()
    assert code == 0, text.err
    results = json.loads((out / "results.json").read_text())
    assert (results["scenario"], results["seed"], results["object"]) == ("tiny", 3, "pvc_tee")
    reconstruction = json.loads((out / "reconstruction.json").read_text())
    assert (reconstruction["scenario"], reconstruction["seed"]) == ("tiny", 3)
    assert "'tiny' (seed 3), object pvc_tee" in text.out
    assert "other scan settings" not in text.err  # no note: the scan's own settings were used


def test_config_checks_the_models(tmp_path, capsys):
    scenario = write_scenario(tmp_path, TINY)
    assert main(["config", str(scenario), "--set", "objects.0.model=rubber_duck"]) == 2
    err = capsys.readouterr().err
    assert "unknown object model 'rubber_duck'" in err and "known models are" in err
    assert main(["config", str(scenario)]) == 0
    assert "model: pvc_tee" in capsys.readouterr().out


def test_version_and_every_option_has_help(capsys):
    import argparse

    from scanbot import __version__
    from scanbot.cli_parser import build_parser

    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0 and capsys.readouterr().out == f"scanbot {__version__}\n"
    parser = build_parser()
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert set(commands.choices) == {
        "scan", "calibrate", "reconstruct", "run", "compare", "config", "export-bop", "evaluate",
        "export-rosbag", "add-model",
    }  # fmt: skip
    for name, sub in commands.choices.items():
        for action in sub._actions:
            assert action.help and action.help != argparse.SUPPRESS, f"{name} {action.dest} has no help"
        reads_scenario = any(a.dest in ("scenario", "scenarios") for a in sub._actions)
        has = {a.dest for a in sub._actions}
        assert not reads_scenario or {"settings", "seed"} <= has, f"{name} lacks --set or --seed"


def test_compare_seed_is_the_first_trials_seed_and_no_cache_shares_nothing(tmp_path, monkeypatch, capsys):
    import scanbot.experiments.compare as compare

    seen = {}

    def fake_run_compare(scenarios, out_dir, **kwargs):
        seen["seeds"] = [s.seed for s in scenarios]
        seen["share"] = kwargs["share"]
        return [], "table"

    monkeypatch.setattr(compare, "run_compare", fake_run_compare)
    scenario = write_scenario(tmp_path, TINY)
    argv = ["compare", str(scenario), str(scenario), "--trials", "2", "--out", str(tmp_path / "c")]
    assert main([*argv, "--seed", "11"]) == 0 and seen["seeds"] == [11, 11] and seen["share"]
    assert main([*argv, "--no-cache"]) == 0 and seen["seeds"] == [TINY["seed"]] * 2 and not seen["share"]
    capsys.readouterr()


def _children(pid: int) -> set[int]:
    """The live child processes of ``pid`` (Linux /proc)."""
    out = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out |= {int(c) for c in (task / "children").read_text().split()}
        except OSError:
            pass
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


def test_sigterm_stops_the_run_and_its_worker_process_and_leaves_nothing_half_written(tmp_path, monkeypatch):
    import os
    import signal
    import subprocess
    import sys
    import time

    scanbot = Path(sys.executable).parent / "scanbot"
    out = tmp_path / "run"
    argv = [str(scanbot), "run", str(write_scenario(tmp_path, SMALL_RUN)), "--out", str(out), "--quiet"]
    env = {**os.environ, "SCANBOT_CACHE_DIR": str(tmp_path / "cache")}
    # SIGTERM's default action in the child, whatever this process inherited (a shell may ignore it)
    log = tmp_path / "stderr.txt"  # a file, not a pipe: an orphaned worker would hold a pipe open
    proc = subprocess.Popen(
        argv, stdout=subprocess.DEVNULL, stderr=log.open("w"), env=env,
        preexec_fn=lambda: signal.signal(signal.SIGTERM, signal.SIG_DFL),
    )  # fmt: skip
    deadline = time.monotonic() + 60
    while not _children(proc.pid) and time.monotonic() < deadline:  # the worker process, spawned first
        time.sleep(0.1)
    while not list(tmp_path.glob("run/.scan.tmp-*")) and time.monotonic() < deadline:
        time.sleep(0.05)  # mid-scan: the scan's frames are being written to their hidden folder
    children = _children(proc.pid)
    assert children and proc.poll() is None, (children, proc.poll())
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=60)
    err = log.read_text()
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "interrupted (SIGTERM)" in err and "Traceback" not in err
    deadline = time.monotonic() + 10
    while any(_alive(c) for c in children) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_alive(c) for c in children), "a worker process outlived the run"
    assert not (out / "results.json").exists()
    hidden = [p for p in tmp_path.rglob(".*") if ".tmp-" in p.name]
    assert hidden == [], hidden
    # what it leaves (the calibration) is whole: the next run into the folder accepts and reuses it
    monkeypatch.setenv("SCANBOT_CACHE_DIR", env["SCANBOT_CACHE_DIR"])
    assert main(argv[1:]) == 0
    assert (out / "results.json").is_file()


def test_an_interrupt_inside_an_import_counts_as_the_interrupt():
    from scanbot.cli import Terminated, _interrupt_in

    try:
        try:
            raise Terminated()
        except Terminated as inner:
            raise ImportError("initialization failed") from inner  # as pybind reports it
    except ImportError as exc:
        assert isinstance(_interrupt_in(exc), Terminated)
    assert _interrupt_in(ValueError("x")) is None
    loop = ValueError("a")
    loop.__context__ = loop
    assert _interrupt_in(loop) is None
