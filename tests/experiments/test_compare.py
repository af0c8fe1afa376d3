"""Experiments: a tiny one end to end, resuming, sweeps, failures, and Ray against the pool."""

import json

import numpy as np
import pytest

from scanbot.cli import main
from scanbot.config import scenario_from_dict, with_setting
from scanbot.errors import ConfigError
from scanbot.experiments import plan, runner
from scanbot.experiments.compare import run_compare
from scanbot.experiments.statistics import summarize
from tests.test_cli import SMALL_RUN, write_scenario

FAST = {**SMALL_RUN, "estimation": {"estimators": ["pca", "ppf"]}}


@pytest.fixture(scope="module", autouse=True)
def cache(tmp_path_factory):
    # one cache for the module: its experiments share the PPF table instead of each training it
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("SCANBOT_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))
        yield


@pytest.fixture(scope="module")
def scenario():
    return scenario_from_dict(FAST, source="fast")


@pytest.fixture(scope="module")
def pooled(tmp_path_factory, scenario):
    """Two trials on a pool of two spawned processes: the experiment the resume and Ray tests share."""
    out = tmp_path_factory.mktemp("exp") / "pool"
    rows, table = run_compare([scenario], out, trials=2, workers=2, progress=False)
    return out, rows, table


def trial_files(out):
    return sorted((out / "trials").rglob("trial_*.json"))


def test_tiny_experiment_end_to_end_and_resume(pooled, scenario):
    out, rows, table = pooled
    modes = (
        "single",
        "multi",
        "fusion:ransac",
        "fusion:mpape",
        "fusion:particle",
        "fusion:hmm",
        "fusion:mhmm",
    )
    assert {(r["estimator"], r["mode"]) for r in rows} == {(e, m) for e in ("pca", "ppf") for m in modes}
    assert all(r["trials"] == 2 for r in rows)
    assert "| Position (eq. 1, m) |" in table and "PPF + mpape" in table and "PCA + ransac" in table
    assert (out / "summary.csv").read_text().startswith("variant,scenario,sweep_value,estimator,mode")
    assert (out / "hist_tiny_ppf.png").stat().st_size > 5000
    files = trial_files(out)
    assert len(files) == 2
    first = json.loads(files[0].read_text())
    assert not first["failed"] and first["seed"] == scenario.seed
    # interrupted: one trial lost; resuming recomputes it alone and gets the same numbers
    kept_mtime = files[0].stat().st_mtime_ns
    lost = json.loads(files[1].read_text())
    files[1].unlink()
    run_compare([scenario], out, trials=2, workers=1, progress=False)
    assert files[0].stat().st_mtime_ns == kept_mtime
    redone = json.loads(files[1].read_text())
    assert (
        redone["estimators"]["ppf"]["multi"]["T_base_obj"] == lost["estimators"]["ppf"]["multi"]["T_base_obj"]
    )
    assert len(trial_files(out)) == 2
    # a different experiment in the same directory is refused
    with pytest.raises(Exception, match="holds a different experiment"):
        run_compare([scenario], out, trials=3, workers=1, progress=False)


def test_process_pool_and_ray_give_the_same_numbers(tmp_path, pooled, scenario):
    ray_dir = tmp_path / "ray"
    run_compare([scenario], ray_dir, trials=1, workers=2, executor="ray", progress=False)
    a = json.loads(trial_files(pooled[0])[0].read_text())
    b = json.loads(trial_files(ray_dir)[0].read_text())
    for name in ("pca", "ppf"):
        for mode in ("single", "multi"):
            assert a["estimators"][name][mode]["T_base_obj"] == b["estimators"][name][mode]["T_base_obj"]


def test_sweep_over_a_ppf_parameter_rows_per_value_and_plot(tmp_path, scenario):
    out = tmp_path / "sweep"
    rows, _ = run_compare(
        [scenario],
        out,
        trials=1,
        workers=1,
        sweep="estimators.ppf.sampling_fraction=0.04,0.08",
        estimators=["ppf"],
        fusion=[],
        progress=False,
    )
    assert sorted({r["sweep_value"] for r in rows}) == [0.04, 0.08]
    assert {r["mode"] for r in rows} == {"single", "multi"}
    assert (out / "sweep_tiny_estimators.ppf.sampling_fraction.png").is_file()
    # each value ran with its own setting: the two PPF tables differ, so do the trials' scan points
    trials = {json.loads(p.read_text())["sweep_value"]: json.loads(p.read_text()) for p in trial_files(out)}
    assert (
        trials[0.04]["estimators"]["ppf"]["multi"]["T_base_obj"]
        != trials[0.08]["estimators"]["ppf"]["multi"]["T_base_obj"]
    )


def test_sweep_parsing(scenario):
    sweep = plan.parse_sweep("calibration.inject_error.translation_m=[0,0,0],[0.002,0,0]", scenario)
    assert sweep.values == ([0, 0, 0], [0.002, 0, 0])
    assert with_setting(scenario, "noise.depth.axial_scale", 2.0).noise.depth.axial_scale == 2.0
    with pytest.raises(
        ConfigError, match=r"unknown key 'noise.depth.axial_scal' \(did you mean 'noise.depth.axial_scale'"
    ):
        plan.parse_sweep("noise.depth.axial_scal=1,2", scenario)
    with pytest.raises(ConfigError, match="'encoders.latency_s' must be a number"):
        plan.parse_sweep("encoders.latency_s=0.01,slow", scenario)
    # estimator and fusion parameters are sweepable like any other key
    sweep = plan.parse_sweep("estimators.ppf.angle_bins=20,30", scenario)
    assert sweep.key == "estimators.ppf.angle_bins" and sweep.values == (20, 30)
    with pytest.raises(ConfigError, match="'fusion.ransac.min_inliers' must be at least 1"):
        plan.parse_sweep("fusion.ransac.min_inliers=3,0", scenario)


def test_a_crashing_trial_is_recorded_and_the_experiment_goes_on(tmp_path, scenario, monkeypatch):
    real = runner.reconstruct_scan

    def flaky(scan, *args, **kwargs):
        if scan.meta["seed"] == scenario.seed + 1:
            raise RuntimeError("simulated crash")
        return real(scan, *args, **kwargs)

    monkeypatch.setattr(runner, "reconstruct_scan", flaky)
    out = tmp_path / "crash"
    rows, table = run_compare([scenario], out, trials=2, workers=1, estimators=["ppf"], progress=False)
    failed = [json.loads(p.read_text()) for p in trial_files(out) if json.loads(p.read_text())["failed"]]
    assert len(failed) == 1 and failed[0]["seed"] == scenario.seed + 1
    assert "RuntimeError: simulated crash" in failed[0]["error"]
    assert all(r["failed_trials"] == 1 and r["estimates"] == 1 for r in rows)
    assert "1 trial(s) failed" in table


def test_cli_bad_sweep_key_exits_2(tmp_path, capsys):
    code = main(
        [
            "compare",
            str(write_scenario(tmp_path, FAST)),
            "--trials",
            "1",
            "--out",
            str(tmp_path / "e"),
            "--sweep",
            "nope=1,2",
        ]
    )
    assert code == 2 and "unknown key 'nope'" in capsys.readouterr().err
    assert not (tmp_path / "e").exists()


def test_deviation_statistics_of_identical_trials_are_zero():
    T = np.eye(4).tolist()
    entry = {
        "T_base_obj": T,
        "rot_err_deg": 1.0,
        "trans_err_mm": 2.0,
        "add_s_mm": 1.0,
        "mssd_mm": 1.0,
        "success": True,
        "time_s": 0.1,
        "no_estimate_reason": None,
    }
    results = [
        {
            "failed": False,
            "label": "x",
            "scenario_name": "x",
            "sweep_value": None,
            "estimators": {"ppf": {"multi": entry}},
        }
        for _ in range(3)
    ]
    (row,) = summarize(results)
    assert row["deviation_position_m"] == 0.0 and row["deviation_rotation"] == 0.0
    assert row["rot_err_deg_median"] == 1.0 and row["success_rate"] == 1.0


def test_summary_deviation_is_symmetry_aware():
    # the tee's 180-degree symmetry about its branch axis: two equivalent estimates
    from scanbot.models import get_model

    S = get_model("pvc_tee").symmetries()[1]
    T = np.eye(4)
    entry = {
        "rot_err_deg": 0.1,
        "trans_err_mm": 0.1,
        "add_s_mm": 0.1,
        "mssd_mm": 0.1,
        "success": True,
        "time_s": 0.1,
        "no_estimate_reason": None,
    }
    results = [
        {
            "failed": False,
            "label": "tee",
            "scenario_name": "tee",
            "sweep_value": None,
            "model": "pvc_tee",
            "estimators": {"ppf": {"multi": {**entry, "T_base_obj": P.tolist()}}},
        }
        for P in (T, T @ S, T)
    ]
    (row,) = summarize(results)
    assert row["deviation_rotation"] == pytest.approx(0.0, abs=1e-9)


def test_ambiguity_counts_flagged_estimates_and_flagged_failures():
    from scanbot.experiments.statistics import ambiguity

    entries = [
        {"ambiguous": True, "success": False},
        {"ambiguous": False, "success": False},
        {"ambiguous": True, "success": True},
        {"ambiguous": False, "success": True},
        {"ambiguous": None, "success": False},  # an estimator that ranks no ICP hypotheses
    ]
    assert ambiguity(entries) == {"ambiguous_rate": 0.5, "failures_ambiguous": 0.5}
    assert ambiguity(entries[2:4]) == {"ambiguous_rate": 0.5, "failures_ambiguous": None}
    assert ambiguity([{"ambiguous": None, "success": True}]) == {
        "ambiguous_rate": None,
        "failures_ambiguous": None,
    }
