"""What an experiment's trials share: exactly the stages whose scenario sections did not change
run once, and sharing them gives the results of computing everything anew, bit for bit."""

import copy
import json

import pytest

from scanbot.config import scenario_from_dict
from scanbot.experiments import runner
from scanbot.experiments.bop import experiment_tasks
from scanbot.experiments.compare import run_compare
from scanbot.experiments.plan import parse_sweep, plan_tasks, safe_label
from scanbot.experiments.shared import UPSTREAM_SECTIONS, estimator_key, trial_groups, upstream_key
from scanbot.stages.estimate import EstimationSetup, estimate_all
from scanbot.stages.reconstruct import reconstruct_scan
from scanbot.stages.scan import capture_scan
from scripts.check.diff_results import differences
from tests.experiments.test_compare import FAST
from tests.test_cli import SMALL_RUN

TIMES = frozenset({"wall_s", "reused"})


@pytest.fixture(scope="module", autouse=True)
def cache(tmp_path_factory):
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("SCANBOT_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))
        yield


def a_task() -> dict:
    scenario = scenario_from_dict(SMALL_RUN, source="small")
    tasks, _ = plan_tasks([scenario], 1, None, ["pca", "ppf", "line2d"], ["ransac"])
    task = tasks[0]
    task["handeye"] = {
        "fingerprint": "f",
        "T_tool_cam": [[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
    }
    return task


def changed(task: dict, section: str) -> dict:
    """The task with one leaf of ``section`` changed."""
    out = copy.deepcopy(task)
    node = out["scenario"][section]
    if not isinstance(node, dict | list):
        out["scenario"][section] = node + 1 if isinstance(node, int) else f"{node}x"
        return out
    while True:  # down to the first leaf
        key = next(iter(node)) if isinstance(node, dict) else 0
        if isinstance(node[key], dict | list) and node[key]:
            node = node[key]
            continue
        value = node[key]
        node[key] = (
            not value
            if isinstance(value, bool)
            else value + 1
            if isinstance(value, int | float)
            else f"{value}x"
        )
        return out


def test_each_section_invalidates_exactly_the_stages_that_read_it():
    task = a_task()
    names = task["estimators"]
    for section in task["scenario"]:
        other = changed(task, section)
        upstream = upstream_key(other) != upstream_key(task)
        assert upstream == (section in UPSTREAM_SECTIONS), section
        for name in names:
            redone = estimator_key(other, name) != estimator_key(task, name)
            reads = upstream or section in ("estimation", "fusion")
            if section == "estimators":  # changed() alters the first estimator's spec only
                reads = name == next(iter(task["scenario"]["estimators"]))
            assert redone == reads, (section, name)
    # within the estimators section: each estimator's own spec only
    for name in names:
        other = copy.deepcopy(task)
        spec = other["scenario"]["estimators"][name]
        key = next(k for k, v in spec.items() if isinstance(v, int | float) and not isinstance(v, bool))
        spec[key] += 1
        assert upstream_key(other) == upstream_key(task)
        assert [estimator_key(other, n) != estimator_key(task, n) for n in names] == [
            n == name for n in names
        ]
    # how the estimation is executed changes nothing; which strategies run, and the hand-eye, do
    other = copy.deepcopy(task)
    other["scenario"]["estimation"]["processes"] = 0
    other["scenario"]["estimation"]["workers"] = 7
    assert all(estimator_key(other, n) == estimator_key(task, n) for n in names)
    assert estimator_key({**task, "fusion": ["hmm"]}, "pca") != estimator_key(task, "pca")
    moved = {**task, "handeye": {**task["handeye"], "fingerprint": "g"}}
    assert upstream_key(moved) != upstream_key(task)


def test_groups_are_the_trials_of_one_upstream_key_in_order():
    scenario = scenario_from_dict(FAST, source="fast")
    tasks, _ = plan_tasks([scenario], 2, parse_sweep("estimators.ppf.angle_bins=24,30", scenario), ["ppf"])
    for t in tasks:
        t["handeye"] = {"fingerprint": "f", "T_tool_cam": None}
    groups = trial_groups(tasks)
    assert [[(t["seed"], t["sweep_value"]) for t in g] for g in groups] == [
        [(scenario.seed, 24), (scenario.seed, 30)],
        [(scenario.seed + 1, 24), (scenario.seed + 1, 30)],
    ]
    tasks, _ = plan_tasks([scenario], 1, parse_sweep("encoders.latency_s=0,0.01", scenario), ["ppf"])
    for t in tasks:
        t["handeye"] = {"fingerprint": "f", "T_tool_cam": None}
    assert [len(g) for g in trial_groups(tasks)] == [1, 1]


def test_estimators_one_at_a_time_give_what_they_give_together():
    scenario = scenario_from_dict(FAST, source="fast")
    scan = capture_scan(scenario)
    handeye = {"T_tool_cam": scan.meta["T_tool_cam_true"], "T_tool_cam_true": scan.meta["T_tool_cam_true"]}
    rec = reconstruct_scan(
        scan, handeye, calibration=scenario.calibration, segmentation=scenario.segmentation,
        reconstruction=scenario.reconstruction, handeye_source="test",
    )  # fmt: skip
    setup = EstimationSetup.of(scenario)
    together = estimate_all(scan, rec, setup, names=["pca", "ppf"], fusion=["ransac", "hmm"])
    alone = {
        n: estimate_all(scan, rec, setup, names=[n], fusion=["ransac", "hmm"])[n] for n in ("ppf", "pca")
    }
    assert differences(json.loads(json.dumps(together)), json.loads(json.dumps(alone))) == []


def test_a_sweep_shares_the_scan_and_the_unswept_estimators_and_gives_the_unshared_results(tmp_path):
    scenario = scenario_from_dict(FAST, source="fast")
    sweep = "estimators.ppf.angle_bins=24,30"
    kwargs = {"trials": 1, "workers": 1, "sweep": sweep, "estimators": ["pca", "ppf"], "fusion": ["ransac"]}
    shared, _ = run_compare([scenario], tmp_path / "shared", progress=False, **kwargs)
    files = sorted((tmp_path / "shared" / "trials").rglob("trial_*.json"))
    trials = [json.loads(p.read_text()) for p in files]
    by_value = {t["sweep_value"]: t for t in trials}
    assert by_value[24]["reused"] == {"scan": False, "reconstruction": False, "estimators": []}
    assert by_value[30]["reused"] == {"scan": True, "reconstruction": True, "estimators": ["pca"]}
    stages = json.loads((tmp_path / "shared" / "experiment.json").read_text())["last_run"]["stages"]
    assert stages == {
        "trials": 2,
        "failed": 0,
        "scan_and_reconstruction": {"computed": 1, "reused": 1},
        "estimators": {"computed": 3, "reused": 1},
    }
    # the variant that reused them, computed alone from scratch: the same results bit for bit
    planned, _ = experiment_tasks(tmp_path / "shared")
    task = next(t for t in planned if t["sweep_value"] == 30)
    handeye_path = tmp_path / "shared" / "calibration" / safe_label(task["label"]) / "handeye.json"
    alone = runner.run_group([{**task, "handeye": json.loads(handeye_path.read_text())}])[0]
    assert alone["reused"] == {"scan": False, "reconstruction": False, "estimators": []}
    assert differences(by_value[30], alone, ignore=TIMES) == []
    # --no-cache: every trial alone; the table is the same
    rows, _ = run_compare([scenario], tmp_path / "alone", progress=False, share=False, **kwargs)
    stages = json.loads((tmp_path / "alone" / "experiment.json").read_text())["last_run"]["stages"]
    assert stages["scan_and_reconstruction"] == {"computed": 2, "reused": 0}
    shared_rows = [{k: v for k, v in r.items() if "time" not in k} for r in shared]
    assert [{k: v for k, v in r.items() if "time" not in k} for r in rows] == shared_rows
