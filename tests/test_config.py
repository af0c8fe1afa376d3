import pytest

from scanbot.config import Scenario, load_scenario, scenario_from_dict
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
        ({"objects": [{"rgb": [2, 0, 0]}]}, "'objects[0].rgb' must be within [0, 1]"),
        ({"trajectory": {"type": "spiral"}}, "'trajectory.type' must be 'arc'"),
        ({"camera": {"cx": 10.0}}, "'camera.cx' must be null or"),
        ({"trajectory": {"frames": 500}}, "cannot be captured"),
        ({"camera": "wide"}, "'camera' must be a mapping"),
        ({"seed": -3}, "non-negative integer"),
    ],
)
def test_invalid_values_name_the_key(data, message):
    with pytest.raises(ConfigError) as info:
        scenario_from_dict(data, source="test.yaml")
    assert message in str(info.value)
