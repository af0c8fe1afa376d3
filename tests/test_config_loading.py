"""Reading scenarios and --set values: every spelling, every refusal's message, the fingerprints."""

import math

import pytest

from scanbot.config import Scenario, load_scenario, parse_setting, with_setting
from scanbot.config.loading import parse_value
from scanbot.config.schema import SpecError
from scanbot.errors import ConfigError, ScanbotError


@pytest.mark.parametrize(
    ("raw", "sign"),
    [("inf", 1), ("+inf", 1), ("-inf", -1), ("Infinity", 1), ("-INFINITY", -1), (" INF ", 1)],
)
def test_every_spelling_of_infinity_is_read_as_a_number(raw, sign):
    value = parse_value(raw)
    assert isinstance(value, float) and math.isinf(value) and math.copysign(1, value) == sign


@pytest.mark.parametrize("raw", ["nan", "+nan", "-nan", "NaN"])
def test_every_spelling_of_nan_is_read_as_a_number(raw):
    value = parse_value(raw)
    assert isinstance(value, float) and math.isnan(value)


def test_values_are_yaml_and_broken_yaml_is_refused():
    assert parse_value("[0, 0, 0.002]") == [0, 0, 0.002]
    assert parse_value("null") is None and parse_value("true") is True
    with pytest.raises(ConfigError, match=r"value '\[1, 2' is not valid YAML"):
        parse_value("[1, 2")
    # the first '=' splits: a value may hold one
    assert parse_setting("name=a=b") == ("name", "a=b")
    with pytest.raises(ConfigError, match="must look like KEY=VALUE"):
        parse_setting("=3")


def test_a_refused_set_value_names_its_source():
    with pytest.raises(ConfigError, match=r"^--set: 'seed' must be at least 0"):
        with_setting(Scenario(), "seed", -1, source="--set")


def test_scenario_files_that_cannot_be_read_get_a_message_naming_the_fix(tmp_path):
    missing = tmp_path / "nope.yaml"
    with pytest.raises(
        ConfigError, match="nope.yaml does not exist: pass a YAML file such as scenes/default.yaml"
    ):
        load_scenario(missing)
    broken = tmp_path / "broken.yaml"
    broken.write_text("camera: [1, 2\n")
    with pytest.raises(
        ConfigError, match=r"(?s)broken.yaml is not valid YAML \(.*\); fix the syntax and run again"
    ):
        load_scenario(broken)
    listed = tmp_path / "list.yaml"
    listed.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="list.yaml must hold a mapping of scenario keys at the top level"):
        load_scenario(listed)
    (tmp_path / "empty.yaml").write_text("{}\n")
    bad = tmp_path / "bad.yaml"
    bad.write_text("seed: -2\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: 'seed' must be at least 0"):
        load_scenario(bad)
    with pytest.raises(ConfigError, match=r"^--seed: 'seed' must be at least 0"):
        load_scenario(missing.with_name("empty.yaml"), seed=-1)


def test_fingerprints_follow_what_each_product_depends_on():
    base = Scenario()
    scan, calib = base.scan_fingerprint(), base.calibration_fingerprint()
    # the scan: the world and the sensors, not what runs on the scan
    assert with_setting(base, "objects.0.model", "pvc_valve").scan_fingerprint() != scan
    assert with_setting(base, "estimators.ppf.angle_bins", 24).scan_fingerprint() == scan
    # the calibration: its own settings, not the objects, and not use_truth / inject_error
    # (they choose what the pipeline uses, not what the calibration solves)
    assert with_setting(base, "calibration.poses", 20).calibration_fingerprint() != calib
    assert with_setting(base, "objects.0.model", "pvc_valve").calibration_fingerprint() == calib
    assert with_setting(base, "calibration.use_truth", True).calibration_fingerprint() == calib
    moved = with_setting(base, "calibration.inject_error.translation_m", [0.001, 0.0, 0.0])
    assert moved.calibration_fingerprint() == calib
    assert len(scan) == len(calib) == 16 and scan != calib


def test_spec_error_carries_its_field_and_message():
    e = SpecError("max_range_m", "be above min_range_m")
    assert (e.field, e.message, str(e)) == ("max_range_m", "be above min_range_m", "be above min_range_m")


def test_estimator_registration_refuses_a_class_without_name_or_with_unknown_views():
    from scanbot.estimators.base import Estimator, parse_estimator_list, register

    class Nameless(Estimator):
        pass

    class Sideways(Estimator):
        name = "sideways"
        views = "pixels"

    with pytest.raises(TypeError, match="^Nameless needs a name to be registered$"):
        register(Nameless)
    with pytest.raises(TypeError, match="^Sideways.views must be 'keyframes' or 'frames'$"):
        register(Sideways)
    with pytest.raises(ScanbotError, match="^unknown estimator.s. icp: choose from "):
        parse_estimator_list("pca,icp")


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (
            {"camera": {"fxx": 500}},
            "t.yaml: unknown key 'camera.fxx' (did you mean 'fx'?); valid keys here: width, height, fx, fy,",
        ),
        (
            {"cameraa": 1},
            "t.yaml: unknown key 'cameraa' (did you mean 'camera'?); valid keys here: name, preset, seed, device_seed,",
        ),
        (
            {"estimators": {"centroid": {}}},
            "t.yaml: unknown key 'estimators.centroid'; valid keys here: pca, ppf, line2d",
        ),
        (
            {"fusion": {"ransac": {"zzz": 1}}},
            "t.yaml: unknown key 'fusion.ransac.zzz'; valid keys here: translation_threshold_m, rotation_threshold_deg",
        ),
    ],
)
def test_an_unknown_key_in_a_file_names_the_closest_and_the_valid_ones(data, message):
    from scanbot.config import scenario_from_dict

    with pytest.raises(ConfigError) as info:
        scenario_from_dict(data, source="t.yaml")
    assert str(info.value).startswith(message)


def test_spec_tables_compare_by_their_entries():
    a, b = Scenario().estimators, Scenario().estimators
    assert a == b and hash(a) == hash(b)
    assert a != with_setting(Scenario(), "estimators.ppf.angle_bins", 24).estimators
    assert a != "pca" and a != {"pca": None}


def test_rule_messages_show_the_interval_and_closed_ends_accept_their_limit():
    from scanbot.config import scenario_from_dict

    cases = [
        (
            {"noise": {"depth": {"grazing_angle_deg": 90.0}}},
            "'noise.depth.grazing_angle_deg' must be within (0, 90)",
        ),
        ({"fusion": {"mpape": {"views": 11}}}, "'fusion.mpape.views' must be within [1, 10], got 11"),
        ({"robot": {"ik_seed_rad": [0.0, 1.0]}}, "'robot.ik_seed_rad' must hold 6 values"),
    ]
    for data, message in cases:
        with pytest.raises(ConfigError) as info:
            scenario_from_dict(data, source="t.yaml")
        assert message in str(info.value)
    assert scenario_from_dict({"fusion": {"mpape": {"views": 10}}}).fusion.mpape.views == 10  # [1, 10]
    with pytest.raises(AttributeError, match="nope"):
        _ = Scenario().estimators.nope


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("", 1, "t: the key is empty"),
        ("objects.1.model", "pvc_valve", "t: 'objects' has 1 entries, so '1' is no index into it"),
        ("objects.x", {}, "t: 'objects' has 1 entries, so 'x' is no index into it"),
        ("camera.fx.deep", 1, "t: unknown key 'camera.fx.deep'; 'camera.fx' holds a value, not keys"),
        ("zzz", 1, "t: unknown key 'zzz'; valid keys in the top level: name, preset, seed,"),
        (
            "camera.fxx",
            1,
            "t: unknown key 'camera.fxx' (did you mean 'camera.fx'?); valid keys in camera: width,",
        ),
        ("preset", "lab", "t: 'preset' must be one of 'ideal', 'realistic', got 'lab'"),
    ],
)
def test_a_set_key_that_leads_nowhere_is_refused_saying_where_it_stopped(key, value, message):
    with pytest.raises(ConfigError) as info:
        with_setting(Scenario(), key, value, source="t")
    assert str(info.value).startswith(message), str(info.value)


def test_a_set_key_may_replace_a_whole_list_entry_or_section():
    s = with_setting(Scenario(), "objects.0", {"model": "pvc_valve"})
    assert s.target.model == "pvc_valve" and s.target.rgb == Scenario().target.rgb
    assert with_setting(Scenario(), "objects[0].model", "pvc_valve") == s  # both spellings
    assert with_setting(Scenario(), "camera", {"fx": 600.0, "fy": 600.0}).camera.fx == 600.0


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ([1, 2], "scenario: the top level must be a mapping of keys, got list"),
        ({"camera": 3}, "scenario: 'camera' must be a mapping of keys, got int"),
        (
            {"camera": {"T_tool_cam": [0, 0]}},
            "scenario: 'camera.T_tool_cam' must be a mapping of keys, got list",
        ),
        ({"estimators": 3}, "scenario: 'estimators' must be a mapping of names to settings"),
        (
            {"estimators": {"ppff": {}}},
            "scenario: unknown key 'estimators.ppff' (did you mean 'ppf'?); valid keys here: pca, ppf, line2d",
        ),
        (
            {"estimation": {"estimators": ["pca", 3]}},
            "scenario: 'estimation.estimators[1]' must be a string, got 3",
        ),
        (
            {"objects": [{"rgb": [0.5, "red", 0.5]}]},
            "scenario: 'objects[0].rgb[1]' must be a number, got 'red'",
        ),
    ],
)
def test_data_of_the_wrong_shape_is_refused_naming_its_key_and_the_default_source(data, message):
    from scanbot.config import scenario_from_dict

    with pytest.raises(ConfigError) as info:
        scenario_from_dict(data)
    assert str(info.value) == message


def test_a_spec_whose_default_breaks_its_own_rule_is_refused_and_an_unknown_type_is_a_schema_bug():
    from dataclasses import dataclass

    from scanbot.config.schema import build, param, positive

    @dataclass(frozen=True)
    class BadDefault:
        gain: float = param(-1.0, positive)

    with pytest.raises(ConfigError, match=r"^s: 'x.gain' must be positive, got -1.0$"):
        build(BadDefault, {}, prefix="x.", source="s")
    with pytest.raises(ConfigError, match=r"^scenario: 'gain' must be positive, got -1.0$"):
        build(BadDefault, {})  # the default source

    @dataclass(frozen=True)
    class Unsupported:
        table: dict | None = None

    with pytest.raises(TypeError, match=r"^unsupported schema type <class 'dict'> for table$"):
        build(Unsupported, {"table": {}})
