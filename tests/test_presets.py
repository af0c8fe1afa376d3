"""Presets: applied before a scenario's own keys, from a file or --set, and switched on a
resolved scenario without losing the scenario's own values."""

import pytest
import yaml

from scanbot.config import Scenario, leaf_keys, load_scenario, scenario_from_dict, to_yaml, with_setting
from scanbot.config.presets import PRESETS, REALISTIC_SOURCES, difference, merge, preset_value
from scanbot.errors import ConfigError

REALISTIC = scenario_from_dict({"preset": "realistic"})


def write(tmp_path, data) -> str:
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def test_ideal_is_the_default_simulator():
    assert scenario_from_dict({"preset": "ideal"}).to_dict() == Scenario().to_dict()
    assert Scenario().preset == "ideal"


def test_every_realistic_value_is_a_scenario_key_and_changes_the_ideal_one():
    ideal = Scenario().to_dict()
    real = REALISTIC.to_dict()
    keys = leaf_keys(PRESETS["realistic"])
    assert keys, "the realistic preset sets nothing"
    for key in keys:
        node_i, node_r = ideal, real
        for part in key.split("."):
            node_i, node_r = node_i[part], node_r[part]
        assert node_r != node_i, f"{key} is the same in both presets"
    changed = set(leaf_keys(difference(real, ideal)))
    assert changed == set(keys) | {"preset"}  # the preset changes exactly what it lists


def test_a_files_own_keys_override_its_preset(tmp_path):
    path = write(tmp_path, {"preset": "realistic", "encoders": {"latency_jitter_s": 0.002}})
    s = load_scenario(path)
    assert s.encoders.latency_jitter_s == 0.002  # the file's
    assert s.encoders.repeatability_m == REALISTIC.encoders.repeatability_m  # the preset's
    assert s.noise.depth.distortion_m == REALISTIC.noise.depth.distortion_m


def test_set_preset_comes_before_the_files_keys_whatever_the_order_of_the_settings(tmp_path):
    # the file sets the ideal value of a key the preset changes: the file's value must survive
    path = write(tmp_path, {"table": {"rgb": [0.18, 0.2, 0.23]}, "camera": {"principal_error_px": 0.5}})
    for settings in (["preset=realistic", "seed=3"], ["seed=3", "preset=realistic"]):
        s = load_scenario(path, settings=settings)
        assert s.preset == "realistic" and s.seed == 3
        assert s.table.rgb == (0.18, 0.2, 0.23) and s.camera.principal_error_px == 0.5
        assert s.camera.focal_error_rel == REALISTIC.camera.focal_error_rel


def test_switching_the_preset_of_a_resolved_scenario_keeps_its_own_values_and_comes_back():
    own = scenario_from_dict(
        {"seed": 4, "encoders": {"latency_s": 0.02}, "objects": [{"model": "pvc_elbow"}]}
    )
    real = with_setting(own, "preset", "realistic")
    assert real.preset == "realistic" and real.seed == 4 and real.encoders.latency_s == 0.02
    assert real.target.model == "pvc_elbow"
    assert real.encoders.repeatability_m == REALISTIC.encoders.repeatability_m
    assert with_setting(real, "preset", "ideal").to_dict() == own.to_dict()


def test_a_realistic_scenario_written_as_yaml_loads_back_unchanged(tmp_path):
    path = tmp_path / "resolved.yaml"
    path.write_text(to_yaml(REALISTIC))
    assert load_scenario(path).fingerprint() == REALISTIC.fingerprint()


@pytest.mark.parametrize("how", ["file", "set"])
def test_an_unknown_preset_is_refused_naming_the_key_and_the_presets(tmp_path, how):
    path = write(tmp_path, {"preset": "lab"} if how == "file" else {})
    with pytest.raises(ConfigError) as err:
        load_scenario(path, settings=[] if how == "file" else ["preset=lab"])
    assert "'preset'" in str(err.value) and "'ideal'" in str(err.value) and "'realistic'" in str(err.value)


def test_the_fixed_errors_are_part_of_the_scan_and_calibration_fingerprints():
    base = Scenario()
    other = base.replace(device_seed=1)
    assert other.scan_fingerprint() != base.scan_fingerprint()
    assert other.calibration_fingerprint() != base.calibration_fingerprint()


def test_merge_and_difference_are_inverse_on_mappings():
    base = {"a": {"b": 1, "c": [1, 2]}, "d": 2}
    over = {"a": {"c": [3]}, "e": 5}
    merged = merge(base, over)
    assert merged == {"a": {"b": 1, "c": [3]}, "d": 2, "e": 5}
    assert difference(merged, base) == over
    assert base == {"a": {"b": 1, "c": [1, 2]}, "d": 2}  # inputs untouched


def test_merge_and_difference_share_no_list_or_mapping_with_their_inputs():
    # a preset's nested values must not change when a merged scenario's data is edited
    base = {"kept": {"x": [1]}, "both": {"y": [2]}, "list": 0}
    over = {"both": {"z": [3]}, "new": {"w": [4]}, "list": [[5]]}
    merged = merge(base, over)
    for path in (("kept", "x"), ("both", "y"), ("both", "z"), ("new", "w"), ("list", 0)):
        node = merged
        for part in path:
            node = node[part]
        node.append(9)
    assert base == {"kept": {"x": [1]}, "both": {"y": [2]}, "list": 0}
    assert over == {"both": {"z": [3]}, "new": {"w": [4]}, "list": [[5]]}
    data = {"new": {"w": [4]}, "changed": [[1]], "nested": {"v": [[2]]}}
    diff = difference(data, {"changed": [[0]], "nested": {"v": [[3]]}})
    for node in (diff["new"]["w"], diff["changed"][0], diff["nested"]["v"][0]):
        node.append(9)
    assert data == {"new": {"w": [4]}, "changed": [[1]], "nested": {"v": [[2]]}}
    whole = [[1]]
    assert difference(whole, [[2]]) == [[1]] and difference(whole, [[2]])[0] is not whole[0]


def test_a_mapping_meeting_a_value_is_replaced_whole_in_merge_and_difference():
    assert merge({"a": {"b": 1}}, {"a": 3}) == {"a": 3}
    assert merge({"a": 3}, {"a": {"b": 1}}) == {"a": {"b": 1}}
    assert merge({"a": 1}, None) is None and merge(None, {"a": 1}) == {"a": 1}
    assert difference({"a": 1}, 3) == {"a": 1} and difference(3, {"a": 1}) == 3
    assert difference({"a": {}}, {"a": 3}) == {"a": {}}  # an empty section differs from a value
    assert difference(3, 4) == 3


def test_a_section_given_as_a_value_under_a_preset_is_refused_naming_it():
    # the realistic preset sets camera keys: a file's `camera: 3` meets a mapping there
    with pytest.raises(ConfigError, match=r"^scenario: 'camera' must be a mapping of keys, got int$"):
        scenario_from_dict({"preset": "realistic", "camera": 3})
    with pytest.raises(ConfigError, match=r"^scenario: 'noise' must be a mapping of keys, got NoneType$"):
        scenario_from_dict({"preset": "realistic", "noise": None})


def test_every_key_of_the_realistic_preset_belongs_to_exactly_one_error_source():
    listed = [key for keys in REALISTIC_SOURCES.values() for key in keys]
    assert sorted(listed) == sorted(leaf_keys(PRESETS["realistic"]))
    for key in listed:  # each source can be switched on alone
        s = with_setting(Scenario(), key, preset_value("realistic", key))
        assert len(leaf_keys(difference(s.to_dict(), Scenario().to_dict()))) == 1


def test_a_sweep_over_presets_gives_one_variant_per_preset():
    from scanbot.experiments.plan import parse_sweep, plan_tasks

    base = scenario_from_dict({"name": "s", "encoders": {"latency_s": 0.02}})
    sweep = parse_sweep("preset=ideal,realistic", base)
    tasks, _ = plan_tasks([base], 1, sweep, ["pca"])
    got = {t["sweep_value"]: scenario_from_dict(t["scenario"]) for t in tasks}
    assert got["ideal"].to_dict() == base.to_dict()
    assert got["realistic"].preset == "realistic" and got["realistic"].encoders.latency_s == 0.02
    assert got["realistic"].noise.depth.distortion_m == REALISTIC.noise.depth.distortion_m
