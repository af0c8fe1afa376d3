"""A given scan against the scenario: the differences named leaf by leaf, and the scan's own
settings taken whole when the user says so."""

from scanbot.config.scan_match import differences, scan_differences, with_scan_settings
from tests.conftest import tiny_scenario


def test_differences_are_named_by_dotted_key_and_list_index():
    ours = {"seed": 0, "objects": [{"model": "a", "xy": [0, 1]}], "camera": {"fx": 1.0}, "only_ours": 1}
    theirs = {"seed": 7, "objects": [{"model": "b", "xy": [0, 2]}], "camera": {"fx": 1.0}, "extra": 2}
    assert differences(ours, theirs) == [
        ("seed", 0, 7),
        ("objects[0].model", "a", "b"),
        ("objects[0].xy[1]", 1, 2),
        ("only_ours", 1, "(absent)"),
        ("extra", "(absent)", 2),
    ]
    # lists of other lengths differ whole
    assert differences({"o": [1]}, {"o": [1, 2]}) == [("o", [1], [1, 2])]
    assert differences(ours, ours) == []


def test_only_the_scan_sections_count_and_the_scans_settings_win_whole():
    scanned = tiny_scenario(seed=7, encoders={"latency_s": 0.02})
    meta = {"scenario": "valve_scan", "config": scanned.to_dict(), "fingerprint": scanned.scan_fingerprint()}
    mine = tiny_scenario(name="mine", estimation={"single_frame": 1}, segmentation={"min_pixels": 50})
    assert {k for k, _, _ in scan_differences(mine, meta["config"])} == {"seed", "encoders.latency_s"}
    assert scan_differences(mine.replace(seed=7), {**meta["config"], "estimation": {}}) == [
        ("encoders.latency_s", mine.encoders.latency_s, 0.02)
    ]
    won = with_scan_settings(mine, meta)
    assert (won.name, won.seed, won.encoders.latency_s) == ("valve_scan", 7, 0.02)
    assert won.scan_fingerprint() == meta["fingerprint"]  # the scan's cell, exactly
    assert won.estimation == mine.estimation and won.segmentation == mine.segmentation
