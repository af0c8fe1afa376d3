"""The estimation stage through its registries: a plug-in estimator and a plug-in fusion
strategy, each one file and one registry entry, run like the built-in ones."""

import importlib

import numpy as np
import pytest

from scanbot.config import ESTIMATOR_SPECS, FUSION_SPECS, with_setting
from scanbot.estimators import ESTIMATORS, register
from scanbot.fusion import STRATEGIES
from scanbot.fusion.base import register as register_strategy
from scanbot.stages.estimate import EstimationSetup, estimate_all
from scanbot.stages.reconstruct import reconstruct_scan
from scanbot.stages.scan import capture_scan
from tests.conftest import tiny_scenario

SMALL = {"width": 320, "height": 240, "fx": 285.15, "fy": 285.15}


@pytest.fixture
def plugins():
    """Import the plug-ins (their decorators register them); unregister them afterwards so that
    other tests see the built-in registries only."""
    centroid = importlib.import_module("tests.plugins.centroid")
    best_view = importlib.import_module("tests.plugins.best_view")
    if "centroid" not in ESTIMATORS:  # imported by an earlier test, then unregistered
        register(centroid.CentroidEstimator)
        register_strategy(best_view.BestViewFusion)
    yield
    for table in (ESTIMATORS, ESTIMATOR_SPECS):
        table.pop("centroid", None)
    for table in (STRATEGIES, FUSION_SPECS):
        table.pop("best_view", None)


@pytest.fixture(scope="module")
def scanned():
    scenario = tiny_scenario(
        camera=SMALL,
        objects=[{"model": "pvc_tee", "rpy_deg": [0.0, 0.0, 25.0]}],
        trajectory={"frames": 6, "keyframes": 3},
        calibration={"use_truth": True},
    )
    scan = capture_scan(scenario)
    T = scan.meta["T_tool_cam_true"]
    rec = reconstruct_scan(
        scan,
        {"T_tool_cam": T, "T_tool_cam_true": T},
        calibration=scenario.calibration,
        segmentation=scenario.segmentation,
        reconstruction=scenario.reconstruction,
    )
    return scenario, scan, rec


def test_a_plugin_estimator_and_strategy_run_like_the_built_in_ones(plugins, scanned):
    base, scan, rec = scanned
    scenario = with_setting(base, "estimation.estimators", ["centroid"])
    scenario = with_setting(scenario, "estimation.fusion", ["ransac", "best_view"])
    scenario = with_setting(scenario, "estimators.centroid.yaw_deg", 25.0)  # its spec is a scenario section
    results = estimate_all(scan, rec, EstimationSetup.of(scenario))
    entries = results["centroid"]
    assert set(entries) == {"single", "multi", "fusion"} and set(entries["fusion"]) == {"ransac", "best_view"}
    assert entries["single"]["frames"] == [scan.keyframes[1]]
    assert entries["multi"]["frames"] == [s.index for s in rec.reconstruction.steps]
    diameter_mm = 1000 * 0.15  # the tee is about 150 mm across
    for entry in (entries["single"], entries["multi"], entries["fusion"]["best_view"]):
        # the yaw is the truth's: no rotation error; the centroid of the seen surface is near the centre
        assert entry["rot_err_deg"] == pytest.approx(0.0, abs=1e-6)
        assert entry["trans_err_mm"] < 0.25 * diameter_mm
    assert entries["fusion"]["best_view"]["details"]["frames"][0] in scan.keyframes
    # its parameter is validated like any other
    with pytest.raises(Exception, match=r"'estimators.centroid.yaw_deg' must be within \[-180, 180\]"):
        with_setting(scenario, "estimators.centroid.yaw_deg", 400.0)


def test_unregistered_names_are_refused_by_the_scenario(scanned):
    base, _, _ = scanned
    with pytest.raises(Exception, match="names unknown estimators centroid: choose from pca, ppf, line2d"):
        with_setting(base, "estimation.estimators", ["centroid"])
    with pytest.raises(
        Exception, match="unknown key 'estimators.centroid.yaw_deg'; valid keys in estimators: pca, ppf"
    ):
        with_setting(base, "estimators.centroid.yaw_deg", 1.0)


def test_single_view_is_one_of_the_per_view_estimates(scanned):
    scenario, scan, rec = scanned
    scenario = with_setting(scenario, "estimation.estimators", ["pca"])
    scenario = with_setting(scenario, "estimation.fusion", [])
    results = estimate_all(scan, rec, EstimationSetup.of(scenario))
    assert set(results["pca"]) == {"single", "multi"}
    again = with_setting(scenario, "estimation.single_frame", scan.keyframes[1])
    same = estimate_all(scan, rec, EstimationSetup.of(again))
    assert same["pca"]["single"]["T_base_obj"] == results["pca"]["single"]["T_base_obj"]
    assert np.isfinite(results["pca"]["multi"]["rot_err_deg"])


def test_threads_and_the_worker_process_give_the_sequential_results_bit_for_bit(scanned):
    """Every estimator, single and multi view, and every fusion: inline, on two threads, and with
    the GIL-bound ones in the worker process (which the main process helps at the end)."""
    from scripts.check.diff_results import differences

    scenario, scan, rec = scanned

    def run(workers, processes):
        s = with_setting(
            with_setting(scenario, "estimation.workers", workers), "estimation.processes", processes
        )
        return estimate_all(scan, rec, EstimationSetup.of(s))

    sequential = run(1, 0)
    assert set(sequential) == {"pca", "ppf", "line2d"} and all("fusion" in e for e in sequential.values())
    assert differences(sequential, run(2, 0)) == []
    assert differences(sequential, run(2, 1)) == []
    assert differences(sequential, run(1, 1)) == []


def test_a_worker_process_that_dies_is_reported_with_the_way_around_it(scanned, tmp_path):
    import importlib

    from scanbot.config import ESTIMATOR_SPECS
    from scanbot.errors import ScanbotError
    from scanbot.estimators import ESTIMATORS

    scenario, scan, rec = scanned
    crashing = importlib.import_module("tests.plugins.crashing")
    if "crashing" not in ESTIMATORS:  # imported by an earlier run of this test, then unregistered
        register(crashing.CrashingEstimator)
    try:
        scenario = with_setting(scenario, "estimation.estimators", ["crashing"])
        scenario = with_setting(scenario, "estimation.fusion", [])
        with pytest.raises(ScanbotError, match=r"worker process ended unexpectedly.*estimation.processes: 0"):
            estimate_all(scan, rec, EstimationSetup.of(scenario))
        alone = estimate_all(scan, rec, EstimationSetup.of(with_setting(scenario, "estimation.processes", 0)))
        assert alone["crashing"]["multi"]["no_estimate_reason"] == "estimated in the main process"
        # in a run it dies on the first keyframe, while the scan is capturing: the same error,
        # and no results.json (the scan, complete, stays for the next run to reuse)
        from scanbot.commands import run

        out = tmp_path / "run"
        with pytest.raises(ScanbotError, match=r"worker process ended unexpectedly.*estimation.processes: 0"):
            run(with_setting(scenario, "calibration.use_truth", True), out, progress=False)
        assert not (out / "results.json").exists()
        assert not [p for p in out.rglob("*") if ".partial" in p.name]
    finally:
        for table in (ESTIMATORS, ESTIMATOR_SPECS):
            table.pop("crashing", None)


def test_the_frames_a_scan_hands_out_while_capturing_are_those_it_reads_back(tmp_path):
    from scanbot.scan_io import load_scan
    from scanbot.stages.scan import record_scan

    scenario = tiny_scenario()
    fed = []
    summary = record_scan(scenario, tmp_path / "scan", progress=False, on_frame=fed.append)
    from_disk = load_scan(tmp_path / "scan")  # nothing kept: every image decoded from its PNG
    assert not from_disk.kept and len(fed) == len(from_disk.frames)
    for frame in fed:
        for source in (from_disk, summary.scan):
            again = source.load_frame(frame.index)
            for field in ("rgb", "depth_m", "mask", "joints_rad", "T_base_cam_gt"):
                a, b = getattr(frame, field), getattr(again, field)
                assert a.dtype == b.dtype and np.array_equal(a, b), field


def test_the_clouds_carry_the_depth_images_they_came_from(scanned):
    # free space needs each cloud's own images: a view's one, the reconstruction's keyframes at
    # the camera poses ICP refined
    from scanbot.perception.views import ViewSource

    scenario, scan, rec = scanned
    free = rec.cloud.free_space
    steps = rec.reconstruction.steps
    assert len(free.depth_near_m) == len(steps)
    for depth, T_cam_base, step in zip(free.depth_near_m, free.T_cam_base, steps, strict=True):
        assert depth.shape == rec.keyframes[step.index].depth_m.shape
        np.testing.assert_allclose(T_cam_base @ step.T_base_cam_refined, np.eye(4), atol=1e-12)
    views = ViewSource.of_scan(
        scan,
        T_tool_cam=rec.T_tool_cam,
        segmentation=scenario.segmentation,
        reconstruction=scenario.reconstruction,
    )
    view = views.view(scan.keyframes[0])
    (T_cam_base,) = view.cloud.free_space.T_cam_base
    np.testing.assert_allclose(T_cam_base @ view.T_base_cam, np.eye(4), atol=1e-12)


def test_the_reconstruction_shares_the_views_keyframe_segmentations_and_fuses_the_same_cloud():
    """With the estimators' views (same settings), each keyframe is segmented once: the
    reconstruction takes the views' segmentations, leaves them as they were (vibration makes ICP
    move frames, so it moves its own copies), and fuses the cloud it fuses on its own, bit for
    bit. Views made with another hand-eye transform are not used."""
    from scanbot.perception.views import ViewSource

    scenario = tiny_scenario(
        camera=SMALL,
        objects=[{"model": "pvc_tee", "rpy_deg": [0.0, 0.0, 25.0]}],
        trajectory={"frames": 8, "keyframes": 4},
        calibration={"use_truth": True},
        encoders={"vibration_amplitude_m": 0.0015, "vibration_amplitude_deg": 0.2},
    )
    scan = capture_scan(scenario)
    T = scan.meta["T_tool_cam_true"]

    def views_at(T_tool_cam):
        return ViewSource.of_scan(scan, T_tool_cam=T_tool_cam, segmentation=scenario.segmentation,
                                  reconstruction=scenario.reconstruction)  # fmt: skip

    def reconstruct_with(views):
        return reconstruct_scan(scan, {"T_tool_cam": T, "T_tool_cam_true": T}, calibration=scenario.calibration,
                                segmentation=scenario.segmentation, reconstruction=scenario.reconstruction,
                                views=views)  # fmt: skip

    alone = reconstruct_with(None)
    assert any(s.icp_accepted for s in alone.reconstruction.steps)  # ICP moves a frame's cloud
    views = views_at(alone.T_tool_cam)
    shared = reconstruct_with(views)
    assert np.array_equal(shared.reconstruction.points_base, alone.reconstruction.points_base)
    assert np.array_equal(shared.reconstruction.normals_base, alone.reconstruction.normals_base)
    fresh = views_at(alone.T_tool_cam)
    for i in scan.keyframes:
        assert "_segmented" in views.view(i).__dict__  # segmented by the reconstruction, kept
        got, want = views.view(i).segmentation()[3], fresh.view(i).segmentation()[3]
        assert np.array_equal(np.asarray(got.points), np.asarray(want.points))
        assert np.array_equal(views.view(i).cloud.normals_base, fresh.view(i).cloud.normals_base)
    other = np.asarray(alone.T_tool_cam).copy()
    other[0, 3] += 0.001
    elsewhere = views_at(other)
    again = reconstruct_with(elsewhere)
    assert np.array_equal(again.reconstruction.points_base, alone.reconstruction.points_base)
    assert not any("_segmented" in elsewhere.view(i).__dict__ for i in scan.keyframes)


def test_a_broken_worker_process_refuses_new_tasks_naming_the_way_around_it(scanned):
    """Once the worker process is gone, the task it had fails, and every later submission (the
    scan's next keyframe, say) is refused with the error that names estimation.processes: 0."""
    import os
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool
    from multiprocessing import get_context

    from scanbot.errors import ScanbotError
    from scanbot.stages.estimate_pool import Workers

    scenario, _, _ = scanned
    with Workers(EstimationSetup.of(scenario)) as pool:
        pool.process = ProcessPoolExecutor(
            1, mp_context=get_context("spawn"), initializer=os._exit, initargs=(3,)
        )
        first = pool.submit_gil_bound((abs, -1), (abs, -1))
        with pytest.raises(BrokenProcessPool):
            first.result()
        with pytest.raises(ScanbotError, match=r"worker process ended unexpectedly.*estimation.processes: 0"):
            pool.submit_gil_bound((abs, -2), (abs, -2))


def test_the_progress_bar_counts_the_views_done_while_waiting():
    """While the estimation waits for the views, its progress bar follows each view done, not
    jumping from nothing to all."""
    import threading
    from concurrent.futures import ThreadPoolExecutor

    from scanbot.stages.estimate_pool import Workers

    class Bar:
        def __init__(self, total):
            self.total, self.n, self.seen = total, 0, []

        def update(self, k):
            self.n += k
            self.seen.append(self.n)

    gates = [threading.Event() for _ in range(4)]
    with ThreadPoolExecutor(4) as threads:
        jobs = [threads.submit(gate.wait, 10) for gate in gates]
        views = threads.submit(lambda: [job.result() for job in jobs])
        bar = Bar(len(jobs))

        def release_one_by_one():
            for gate in gates:
                count = bar.n
                gate.set()
                for _ in range(100):  # until the bar has seen it
                    if bar.n > count:
                        break
                    threading.Event().wait(0.05)

        releaser = threading.Thread(target=release_one_by_one)
        releaser.start()
        assert Workers.wait_counting(views, jobs, bar) == [True] * 4
        releaser.join()
    assert bar.n == 4 and bar.seen == sorted(bar.seen)
    assert {1, 2, 3} <= set(bar.seen)  # each view counted as it was done
