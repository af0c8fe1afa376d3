import pytest
import yaml

from scanbot.config import Scenario, leaf_keys, load_scenario, parse_setting, scenario_from_dict, with_setting
from scanbot.errors import ConfigError
from tests.conftest import REPO


@pytest.mark.parametrize("path", sorted((REPO / "scenes").glob("*.yaml")), ids=lambda p: p.stem)
def test_shipped_scenes_load(path):
    scenario = load_scenario(path)
    assert scenario.name == path.stem


def test_one_scene_per_object_and_a_default():
    names = {p.stem for p in (REPO / "scenes").glob("*.yaml")}
    assert {"default", "pvc_elbow", "pvc_tee", "pvc_valve", "pvc_junction_box"} <= names


def test_defaults_round_trip_and_fingerprint():
    s = Scenario()
    assert scenario_from_dict(s.to_dict()) == s
    assert s.fingerprint() == Scenario().fingerprint()
    assert s.replace(seed=1).fingerprint() != s.fingerprint()


def test_seed_override(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("seed: 4\n")
    assert load_scenario(path).seed == 4
    assert load_scenario(path, seed=9).seed == 9


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"objects": []}, "'objects' must not be empty"),
        ({"noise": {"depth": {"axial": 1}}}, "'noise.depth.axial' must be true or false"),
        (
            {"objects": [{"rgb": [2, 0, 0]}]},
            "'objects[0].rgb' must all be within [0, 1], got [2.0, 0.0, 0.0]",
        ),
        ({"trajectory": {"type": "spiral"}}, "'trajectory.type' must be one of 'arc', got 'spiral'"),
        ({"camera": {"cx": 10.0}}, "'camera.cx' must be null or"),
        ({"trajectory": {"frames": 500}}, "cannot be captured"),
        ({"camera": "wide"}, "'camera' must be a mapping"),
        ({"seed": -3}, "'seed' must be at least 0, got -3"),
    ],
)
def test_invalid_values_name_the_key(data, message):
    with pytest.raises(ConfigError) as info:
        scenario_from_dict(data, source="test.yaml")
    assert message in str(info.value)


def test_scanbot_config_prints_every_key_and_loads_back_unchanged(tmp_path, capsys):
    from scanbot.cli import main

    path = tmp_path / "s.yaml"
    path.write_text("objects:\n  - model: pvc_valve\nestimators:\n  ppf:\n    angle_bins: 24\n")
    assert main(["config", str(path), "--set", "fusion.ransac.min_inliers=4", "--seed", "7"]) == 0
    text = capsys.readouterr().out
    data = yaml.safe_load(text)
    resolved = load_scenario(path, seed=7, settings=["fusion.ransac.min_inliers=4"])
    assert scenario_from_dict(data) == resolved
    assert leaf_keys(data) == leaf_keys(Scenario().to_dict())  # every key, defaults included
    assert data["estimators"]["ppf"]["angle_bins"] == 24 and data["fusion"]["ransac"]["min_inliers"] == 4
    dumped = tmp_path / "resolved.yaml"
    dumped.write_text(text)
    assert load_scenario(dumped) == resolved  # the printed file is a scenario of its own


BAD_SETTINGS = [
    (
        "noise.depth.axial_scal=2",
        "unknown key 'noise.depth.axial_scal' (did you mean 'noise.depth.axial_scale'?)",
    ),
    (
        "estimators.ppf.bins=3",
        "unknown key 'estimators.ppf.bins'; valid keys in estimators.ppf: sampling_fraction",
    ),
    ("objects.3.model=pvc_tee", "'objects' has 1 entries, so '3' is no index into it"),
    ("encoders.latency_s=nan", "'encoders.latency_s' must be a finite number, got nan"),
    (
        "camera.T_tool_cam.translation_m=[0, inf, 0]",
        "'camera.T_tool_cam.translation_m[1]' must be a finite number",
    ),
    ("estimators.ppf.angle_bins=many", "'estimators.ppf.angle_bins' must be an integer, got 'many'"),
    ("fusion.particle.particles=2.5", "'fusion.particle.particles' must be an integer, got 2.5"),
    ("encoders.latency_s=-0.01", "'encoders.latency_s' must be >= 0, got -0.01"),
    (
        "fusion.ransac.rotation_threshold_deg=200",
        "'fusion.ransac.rotation_threshold_deg' must be within (0, 180]",
    ),
    (
        "fusion.particle.from_observations=400",
        "'fusion.particle.from_observations' (400) must be below 'particles'",
    ),
    ("estimation.estimators=[pca, sift]", "'estimation.estimators' names unknown estimators sift"),
    ("latency_s", "must look like KEY=VALUE"),
]


@pytest.mark.parametrize(("setting", "message"), BAD_SETTINGS, ids=[s.split("=")[0] for s, _ in BAD_SETTINGS])
@pytest.mark.parametrize("command", ["scan", "calibrate", "reconstruct", "run", "config"])
def test_bad_set_exits_2_naming_the_key_before_any_work(tmp_path, capsys, command, setting, message):
    from scanbot.cli import main

    out = tmp_path / "out"
    args = [command, str(REPO / "scenes" / "default.yaml"), "--set", setting]
    if command != "config":
        args += ["--out", str(out)]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert f"--set {setting}" in err or "KEY=VALUE" in err
    assert not out.exists()


def test_compare_takes_set_too(tmp_path, capsys):
    from scanbot.cli import main

    args = ["compare", str(REPO / "scenes" / "default.yaml"), "--trials", "1", "--out", str(tmp_path / "e")]
    assert main([*args, "--set", "estimators.pca.flips=some"]) == 2
    assert "'estimators.pca.flips' must be one of 'all', 'undetermined', 'none'" in capsys.readouterr().err
    assert not (tmp_path / "e").exists()


def test_set_replaces_a_whole_section_and_keeps_the_rest():
    s = with_setting(Scenario(), "camera.T_tool_cam", {"translation_m": [0.0, -0.06, 0.03]})
    assert s.camera.T_tool_cam.translation_m == (0.0, -0.06, 0.03) and s.camera.T_tool_cam.rpy_deg == (
        0.0,
        0.0,
        0.0,
    )
    assert s.camera.fx == Scenario().camera.fx
    assert with_setting(Scenario(), "objects[0].model", "pvc_valve").target.model == "pvc_valve"
    assert parse_setting("estimators.line2d.distances_m=[0.4, 0.5]") == (
        "estimators.line2d.distances_m",
        [0.4, 0.5],
    )


def test_numbers_yaml_leaves_as_text_are_read_and_the_dump_keeps_flow_lists(tmp_path):
    from scanbot.config import to_yaml

    # YAML 1.1 reads 1e-4 (no dot) as a string; the loader must take it as the number
    path = tmp_path / "s.yaml"
    path.write_text("camera:\n  min_range_m: 1e-1\n")
    assert load_scenario(path).camera.min_range_m == 0.1
    path.write_text("camera:\n  min_range_m: nan\n")
    with pytest.raises(ConfigError, match="'camera.min_range_m' must be a finite number, got 'nan'"):
        load_scenario(path)
    text = to_yaml(Scenario())
    # lists of numbers on one line, sections as blocks, keys in the schema's order
    assert "  translation_m: [" in text and "objects:\n- model: " in text
    assert list(yaml.safe_load(text)) == list(Scenario().to_dict())


def test_the_dump_refuses_a_non_finite_value_that_bypassed_validation():
    import dataclasses

    from scanbot.config import to_yaml

    s = Scenario()
    bad_number = dataclasses.replace(s, camera=dataclasses.replace(s.camera, fx=float("nan")))
    obj = dataclasses.replace(s.objects[0], rgb=(0.5, float("inf"), 0.5))
    bad_list = dataclasses.replace(s, objects=(obj,))
    for scenario in (bad_number, bad_list):
        with pytest.raises(ValueError, match="^non-finite value in a validated scenario$"):
            to_yaml(scenario)


def test_a_long_list_stays_on_one_line_in_the_dump():
    from scanbot.config import to_yaml

    # the dump wraps at 100 characters (PyYAML's default is 80): a 90-character list stays whole
    distances = [round(0.3 + 0.011 * i, 3) for i in range(11)]
    text = to_yaml(with_setting(Scenario(), "estimators.line2d.distances_m", distances))
    (line,) = [x for x in text.splitlines() if "distances_m:" in x]
    assert 80 < len(line) <= 100 and line.strip().endswith("]")
    assert yaml.safe_load(text)["estimators"]["line2d"]["distances_m"] == distances


def test_the_ppf_table_key_holds_what_training_depends_on_and_nothing_else():
    from scanbot.config import PPFSpec

    spec = PPFSpec()
    assert spec.table_key() == {
        "sampling_fraction": spec.sampling_fraction,
        "angle_bins": spec.angle_bins,
        "max_entries_per_key": spec.max_entries_per_key,
    }
    assert PPFSpec(max_entries_per_key=7).table_key() != spec.table_key()
    assert PPFSpec(refine_clusters=2, alpha_bins=24).table_key() == spec.table_key()
