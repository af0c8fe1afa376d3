"""ROS 2 bags in and out: a run exported with ``export-rosbag`` and run again from the bag gives
the same estimates (both storages); the MCAP opens with the ``mcap`` library and holds the topics
and schemas docs/rosbag.md lists; a bag written independently (realsense2_camera names, JPEG
colour, 32FC1 depth, joint states at 125 Hz with a tf prefix, a two-link /tf_static chain, no
ground truth) runs and recovers the known pose; and every bad bag is refused by name, leaving
nothing behind."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import rerun.chunk as rc

from scanbot.cli import main
from scanbot.config import load_scenario
from scanbot.errors import BagError
from scanbot.evaluation.metrics import pose_errors
from scanbot.models import get_model, load_mesh
from scanbot.rosbag.read import import_rosbag
from scanbot.stages.results import estimate_poses
from tests.rosbag.realsense_bag import write_realsense_bag
from tests.test_cli import SMALL_RUN, verify_rrd, write_scenario

DOCS = Path(__file__).resolve().parents[2] / "docs" / "rosbag.md"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    import os

    tmp = tmp_path_factory.mktemp("bag")
    os.environ["SCANBOT_CACHE_DIR"] = str(tmp / "cache")
    scenario = write_scenario(tmp, SMALL_RUN)
    assert main(["run", str(scenario), "--out", str(tmp / "run"), "--quiet"]) == 0
    return tmp, scenario


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_run_exported_and_run_from_its_bag_gives_the_same_estimates(run, storage, capsys):
    tmp, scenario = run
    bag = tmp / f"run-{storage}.bag"  # a folder named *.bag, which rosbags would take for ROS 1
    assert main(["export-rosbag", str(tmp / "run"), "--out", str(bag), "--format", storage]) == 0
    printed = capsys.readouterr().out
    assert "/joint_states" in printed and "/tf_static" in printed
    assert (
        main(["run", str(scenario), "--scan", str(bag), "--out", str(tmp / f"again-{storage}"), "--quiet"])
        == 0
    )
    assert "the bag's /tf_static" in capsys.readouterr().err
    original = json.loads((tmp / "run" / "results.json").read_text())
    again = json.loads((tmp / f"again-{storage}" / "results.json").read_text())
    a, b = estimate_poses(original), estimate_poses(again)
    assert a.keys() == b.keys() and len(a) > 10
    worst = max(np.abs(a[k] - b[k]).max() for k in a)
    assert worst < 1e-9, f"estimates differ by {worst:.2e}"
    # with the simulator's truth topics the errors are there too, equal to the original's
    for name in ("pca", "ppf"):
        assert again["estimators"][name]["multi"]["rot_err_deg"] == pytest.approx(
            original["estimators"][name]["multi"]["rot_err_deg"], abs=1e-6
        )


def test_the_joint_stream_runs_at_the_controllers_rate_stamped_on_arrival(run):
    tmp, scenario = run
    spec = load_scenario(scenario).encoders
    frames = json.loads((tmp / "run" / "scan" / "scan.json").read_text())["frames"]
    rows = np.concatenate([np.asarray(f["joint_stream"]).reshape(-1, 7) for f in frames])
    stamps = rows[:, 0]
    assert np.allclose(np.diff(stamps), 1 / spec.rate_hz)  # one sample per controller tick
    ticks = (stamps - spec.latency_s) * spec.rate_hz
    assert np.allclose(ticks, np.round(ticks))  # each stamped a latency after its tick
    previous = -np.inf
    for f in frames:  # each frame holds what arrived since the previous image
        mine = np.asarray(f["joint_stream"]).reshape(-1, 7)[:, 0]
        assert np.all((mine > previous) & (mine <= f["time_s"] + 1e-12))
        previous = f["time_s"]
    # the readings follow the arm: near the true angles interpolated between the images
    times = np.array([f["time_s"] for f in frames])
    true = np.array([f["joints_true_rad"] for f in frames])
    inside = (stamps - spec.latency_s >= times[0]) & (stamps - spec.latency_s <= times[-1])
    for j in range(6):
        expected = np.interp(stamps[inside] - spec.latency_s, times, true[:, j])
        assert np.abs(rows[inside, 1 + j] - expected).max() < 2e-3


def test_the_mcap_opens_with_the_mcap_reader_and_holds_the_documented_topics(run):
    from mcap.reader import make_reader

    tmp, _ = run
    bag = tmp / "bag-doc"
    assert main(["export-rosbag", str(tmp / "run"), "--out", str(bag)]) == 0
    (storage,) = bag.glob("*.mcap")
    with storage.open("rb") as f:
        summary = make_reader(f).get_summary()
    found = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    documented = dict(re.findall(r"^\| `(/[^`]+)` \| `([a-z0-9_]+/msg/\w+)` \|", DOCS.read_text(), re.M))
    assert documented, "docs/rosbag.md lists the topics in a table"
    assert found == documented
    assert summary.statistics.message_count > 0
    assert all(c.message_encoding == "cdr" for c in summary.channels.values())


@pytest.fixture(scope="module")
def realsense(run):
    tmp, scenario = run
    handeye = json.loads((tmp / "run" / "calibration" / "handeye.json").read_text())
    bag = write_realsense_bag(tmp / "run" / "scan", np.asarray(handeye["T_tool_cam"]), tmp / "realsense")
    return bag, np.asarray(handeye["T_tool_cam"])


def test_a_bag_recorded_by_a_real_cell_runs_without_ground_truth_and_finds_the_object(run, realsense, capsys):
    tmp, scenario = run
    bag, _ = realsense
    out, rrd = tmp / "from-realsense", tmp / "from-realsense.rrd"
    assert (
        main(["run", str(scenario), "--scan", str(bag), "--out", str(out), "--rerun", str(rrd), "--quiet"])
        == 0
    )
    captured = capsys.readouterr()
    verify_rrd(rrd)  # the recording of a run without truth is whole, with no truth in it
    entities = {c.entity_path for c in rc.RrdReader(rrd).stream()}
    assert "/world/camera_gt" not in entities and not any(e.startswith("/world/objects") for e in entities)
    assert any(e.startswith("/world/estimates/ppf/multi") for e in entities)
    assert "no ground truth" in captured.out and "no ground truth" in captured.err
    results = json.loads((out / "results.json").read_text())
    assert results["ground_truth"] is False
    multi = results["estimators"]["ppf"]["multi"]
    assert multi["rot_err_deg"] is None and multi["success"] is None
    # the pose it found is the one the scan was made with (a truth the bag never saw)
    truth = json.loads((tmp / "run" / "scan" / "scan.json").read_text())["objects"][0]
    info = get_model(truth["model"], None)
    errors = pose_errors(np.asarray(multi["T_base_obj"]), np.asarray(truth["T_base_obj_gt"]),
                         points_obj=load_mesh(info).vertices, symmetries=info.symmetries(),
                         diameter_m=info.diameter_m)  # fmt: skip
    assert errors.success, (errors.rot_err_deg, errors.trans_err_mm)
    # the joints interpolated at 125 Hz at the images' stamps are the scan's readings
    scan = json.loads((out / "scan" / "scan.json").read_text())
    original = json.loads((tmp / "run" / "scan" / "scan.json").read_text())
    got = np.array([f["joints_rad"] for f in scan["frames"]])
    want = np.array([f["joints_rad"] for f in original["frames"]])
    # (the bag's stream is the controller's own, so they differ by its noise and quantization;
    # the last image lies past the recorded stream, where the builder holds the last reading)
    assert got.shape == want.shape and np.abs(got - want)[:-1].max() < 3e-4


def test_a_run_without_truth_is_refused_by_export_bop_and_evaluate(run, realsense, capsys):
    tmp, scenario = run
    out = tmp / "from-realsense"  # the run of the test above, or made here
    if not (out / "results.json").is_file():
        assert main(["run", str(scenario), "--scan", str(realsense[0]), "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["export-bop", str(out), "--out", str(tmp / "bop-none")]) == 2
    assert "without ground truth" in capsys.readouterr().err and not (tmp / "bop-none").exists()
    csv = tmp / "any.csv"
    csv.write_text("scene_id,im_id,obj_id,score,R,t,time\n")
    assert main(["evaluate", str(out), "--bop-results", str(csv)]) == 2
    assert "without ground truth" in capsys.readouterr().err


def test_reconstruct_reads_a_bag_too(run, realsense, capsys):
    tmp, scenario = run
    bag, _ = realsense
    out = tmp / "reconstructed"
    assert main(["reconstruct", str(scenario), "--scan", str(bag), "--out", str(out), "--quiet"]) == 0
    assert "no ground truth to measure it against" in capsys.readouterr().out
    report = json.loads((out / "reconstruction.json").read_text())
    assert report["points"] > 100 and report["mean_surface_distance_mm"] is None


def _refused(bag: Path, scenario: Path, tmp: Path, *words: str, changes: dict | None = None) -> str:
    out = tmp / "refused" / bag.name
    spec = load_scenario(scenario)
    if changes:
        spec = spec.replace(rosbag=spec.rosbag.__class__(**{**vars(spec.rosbag), **changes}))
    with pytest.raises(BagError) as caught:
        import_rosbag(bag, spec, out)
    message = str(caught.value)
    for word in words:
        assert word in message, message
    assert not out.exists() and not any(out.parent.glob(f".{out.name}*")), "nothing is left behind"
    return message


@pytest.mark.parametrize(
    ("variant", "words"),
    [
        ({"drop_topics": ("/camera/camera/aligned_depth_to_color/image_raw",)},
         ("no depth image topic", "/camera/camera/color/image_raw/compressed", "rosbag.depth_topic")),
        ({"depth_delay_s": 0.015}, ("out of step", "15.0 ms", "max_depth_offset_s")),
        ({"joint_gap": "around the middle image"}, ("gap", "max_joint_gap_s")),
        ({"joint_names": ["a", "b", "c", "d", "e", "f"]}, ("not the UR's", "shoulder_pan_joint")),
        ({"depth_encoding": "8UC1"}, ("depth encoding '8UC1' is not supported", "32FC1")),
        ({"drop_topics": ("/tf_static",)}, ("no static transform chain", "tool0")),
        ({"drop_topics": ("/camera/camera/color/camera_info",)}, ("no camera info topic",)),
    ],
    ids=["missing-topic", "unsynchronised", "joint-gap", "joint-names", "encoding", "no-hand-eye", "no-camera-info"],
)  # fmt: skip
def test_a_bad_bag_is_refused_naming_the_cause(run, realsense, variant, words):
    tmp, scenario = run
    _, T_tool_cam = realsense
    name = "-".join(f"{k}" for k in variant)
    if variant.get("joint_gap"):  # 60 ms without joint states around the middle image
        frames = json.loads((tmp / "run" / "scan" / "scan.json").read_text())["frames"]
        middle = frames[len(frames) // 2]["time_s"]
        variant = {"joint_gap": (middle - 0.03, middle + 0.03)}
    bag = write_realsense_bag(
        tmp / "run" / "scan", T_tool_cam, tmp / f"bad-{name}-{abs(hash(str(variant)))}", **variant
    )
    _refused(bag, scenario, tmp, *words)


def test_a_named_topic_the_bag_lacks_is_refused_listing_its_topics(run, realsense):
    tmp, scenario = run
    bag, _ = realsense
    message = _refused(bag, scenario, tmp, "no topic '/camera/rgb/image_raw'", "/joint_states (sensor_msgs/msg/JointState)",
                       changes={"colour_topic": "/camera/rgb/image_raw"})  # fmt: skip
    assert "/tf_static" in message


def test_what_is_no_bag_is_refused_by_the_cli(run, tmp_path, capsys):
    _, scenario = run
    fake = tmp_path / "fake.mcap"
    fake.write_bytes(b"not a bag at all")
    assert main(["run", str(scenario), "--scan", str(fake), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert "does not open as a ROS 2 bag" in capsys.readouterr().err
    assert not (tmp_path / "out" / "scan").exists()
    assert main(["export-rosbag", str(tmp_path), "--out", str(tmp_path / "bag")]) == 2
    assert "neither a scan" in capsys.readouterr().err and not (tmp_path / "bag").exists()


def test_export_refuses_an_existing_folder_and_a_bad_format(run, tmp_path, capsys):
    tmp, _ = run
    (tmp_path / "there").mkdir()
    (tmp_path / "there" / "mine.txt").write_text("a user's file")
    assert main(["export-rosbag", str(tmp / "run"), "--out", str(tmp_path / "there")]) == 2
    assert "exists and is no bag" in capsys.readouterr().err
    assert (tmp_path / "there" / "mine.txt").is_file()
    # a bag there before is replaced whole (the same command run again)
    bag = tmp_path / "again.bag"
    assert main(["export-rosbag", str(tmp / "run"), "--out", str(bag), "--format", "sqlite3"]) == 0
    assert main(["export-rosbag", str(tmp / "run"), "--out", str(bag)]) == 0
    assert sorted(p.suffix for p in bag.iterdir()) == [".mcap", ".yaml"]
    with pytest.raises(SystemExit):
        main(["export-rosbag", str(tmp / "run"), "--out", str(tmp_path / "x"), "--format", "zip"])


def test_compressed_depth_and_millimetre_depth_decode_to_metres():
    """compressedDepth as image_transport writes it: the 12-byte header, then the PNG; 16UC1 in
    mm, 32FC1 as quantized inverse depth (value = A / depth + B)."""
    import struct

    import cv2
    from rosbags.typesys import Stores, get_typestore

    from scanbot.rosbag.images import depth_m

    store = get_typestore(Stores.ROS2_HUMBLE)
    t = store.types
    header = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="")
    mm = np.array([[0, 500], [1234, 3000]], np.uint16)
    png = cv2.imencode(".png", mm)[1].tobytes()
    msg = t["sensor_msgs/msg/CompressedImage"](header=header, format="16UC1; compressedDepth png",
                                               data=np.frombuffer(struct.pack("<iff", 0, 0, 0) + png, np.uint8))  # fmt: skip
    assert np.allclose(depth_m(msg, "/d"), mm / 1000.0)
    quant_a, quant_b = (
        100.0 * 101.0,
        1 - 100.0 * 101.0 / 10.0,
    )  # the transport's defaults (quantization 100, max 10 m)
    metres = np.array([[0.0, 0.5], [1.234, 3.0]])
    inverse = (
        np.where(metres > 0, quant_a / np.where(metres > 0, metres, 1) + quant_b, 0).round().astype(np.uint16)
    )
    png = cv2.imencode(".png", inverse)[1].tobytes()
    msg = t["sensor_msgs/msg/CompressedImage"](header=header, format="32FC1; compressedDepth png",
                                               data=np.frombuffer(struct.pack("<iff", 0, quant_a, quant_b) + png, np.uint8))  # fmt: skip
    got = depth_m(msg, "/d")
    assert got[0, 0] == 0 and np.allclose(got[metres > 0], metres[metres > 0], rtol=2e-3)


def test_truth_segmentation_of_a_bag_without_truth_is_refused_naming_the_way_out(run, realsense, capsys):
    tmp, scenario = run
    out = tmp / "truth-of-a-recording"
    args = ["run", str(scenario), "--scan", str(realsense[0]), "--set", "segmentation.method=truth"]
    assert main([*args, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "segmentation.method: truth" in err and "has none (a recording)" in err and "colour" in err
    assert not (out / "results.json").exists()
