"""The HMM of paper 002 piece by piece, against values worked by hand: sectors, eq. (4)-(6)
transitions, the heading and tilt of a camera, Viterbi with time-varying transitions."""

from __future__ import annotations

import numpy as np
import pytest

from scanbot.config import HMMSpec
from scanbot.fusion.base import ViewEstimates
from scanbot.fusion.hmm import (
    ConstantHMMFusion,
    HMMFusion,
    circular_overlap,
    heading_and_tilt_deg,
    transition_1d,
    viterbi,
)
from scanbot.geometry.se3 import look_at, make_T, rpy_to_R

MHMM = ConstantHMMFusion(HMMSpec())
HMM = HMMFusion(HMMSpec())  # 8 azimuth bins of 45 degrees from -180, 3 elevation bins of 30 from 0


def camera_at(az_deg: float, el_deg: float, r: float = 0.5, centre=(0.0, 0.0, 0.0)) -> np.ndarray:
    a, e = np.radians(az_deg), np.radians(el_deg)
    eye = np.asarray(centre) + r * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    return look_at(eye, np.asarray(centre))


@pytest.mark.parametrize(
    ("az", "el", "state"),
    [
        (-170.0, 10.0, 0),  # azimuth bin 0 (-180..-135), elevation bin 0 -> 0 * 3 + 0
        (10.0, 20.0, 4 * 3 + 0),  # 0..45
        (100.0, 50.0, 6 * 3 + 1),  # 90..135, 30..60
        (179.0, 89.0, 7 * 3 + 2),  # the last bins
        (45.0, 30.0, 5 * 3 + 1),  # on an edge: the bin above (searchsorted side='right')
        (-30.0, 70.0, 3 * 3 + 2),
        (20.0, 30.5, 4 * 3 + 1),  # just above the 30-degree edge
        (20.0, 29.8, 4 * 3 + 0),  # just below it
        (20.0, -10.0, 4 * 3 + 0),  # below the horizon counts as the lowest bin
    ],
)
def test_sector_of_a_camera_position_around_the_object(az, el, state):
    T_base_obj = make_T(np.eye(3), np.array([0.4, -0.1, 0.02]))
    T_base_cam = T_base_obj @ camera_at(az, el)
    assert HMM.sector(T_base_obj, T_base_cam) == state
    # seen from the bounding-box centre: a camera around an off-origin centre gets the same state
    centre = np.array([0.03, -0.02, 0.05])
    assert HMM.sector(T_base_obj, T_base_obj @ camera_at(az, el, centre=centre), centre) == state


def test_transitions_shift_each_interval_by_the_measured_motion():
    # eq. (6) on four 90-degree bins, circular, shifted by 45 degrees: half stays, half moves on
    edges = np.array([-180.0, -90.0, 0.0, 90.0, 180.0])
    A = transition_1d(edges, 45.0, circular=True)
    expected = 0.5 * (np.eye(4) + np.roll(np.eye(4), 1, axis=1))  # a_ij: i to i and i + 1
    np.testing.assert_allclose(A, expected, atol=1e-12)
    # the wrap: bin 0 receives half of the last bin's shifted interval
    np.testing.assert_allclose(transition_1d(edges, -45.0, circular=True), expected.T, atol=1e-12)
    # elevation (not circular): 0-30-60-90 shifted by +10 degrees
    el = np.array([0.0, 30.0, 60.0, 90.0])
    A = transition_1d(el, 10.0, circular=False)
    # L_j = [e_j - 10, e_j+1 - 10): |[0,30) ∩ [-10,20)| = 20, |[0,30) ∩ [20,50)| = 10
    np.testing.assert_allclose(A[0], [2 / 3, 1 / 3, 0.0], atol=1e-12)
    # |[60,90) ∩ [50,80)| = 20 and nothing else: normalised, the top state keeps it all
    np.testing.assert_allclose(A[2], [0.0, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(A[1], [0.0, 2 / 3, 1 / 3], atol=1e-12)
    np.testing.assert_allclose(A.sum(1), 1.0)
    # shifted off the range entirely: a row with no overlap stays in its state
    np.testing.assert_allclose(transition_1d(el, 200.0, circular=False), np.eye(3))
    assert circular_overlap(170.0, 190.0, -190.0, -170.0) == pytest.approx(20.0)  # one period apart
    assert circular_overlap(-190.0, -170.0, 530.0, 550.0) == pytest.approx(0.0)  # two periods: not seen


def test_heading_and_tilt_of_a_camera_and_the_turn_across_180_degrees():
    # a camera looking down at 30 degrees towards +y
    T = look_at(np.array([0.0, -0.5, 0.5 * np.tan(np.radians(30.0))]), np.zeros(3))
    heading, tilt = heading_and_tilt_deg(T)
    assert heading == pytest.approx(90.0) and tilt == pytest.approx(30.0)
    # heading from 170 to -170 degrees is a turn of +20, not -340: the matrix equals the +20 one
    turn = HMM.transition(look_at(np.array([-np.cos(np.radians(170)), -np.sin(np.radians(170)), 0.3]), np.zeros(3)),
                          look_at(np.array([-np.cos(np.radians(-170)), -np.sin(np.radians(-170)), 0.3]), np.zeros(3)))  # fmt: skip
    A_az = transition_1d(HMM.az_edges, 20.0, circular=True)
    A_el = transition_1d(HMM.el_edges, 0.0, circular=False)
    np.testing.assert_allclose(turn, np.kron(A_az, A_el), atol=1e-9)
    # the tilt change moves elevation states (not circular)
    low, high = camera_at(0.0, 20.0), camera_at(0.0, 50.0)
    e0, e1 = heading_and_tilt_deg(low)[1], heading_and_tilt_deg(high)[1]
    A_el = transition_1d(HMM.el_edges, e1 - e0, circular=False)
    np.testing.assert_allclose(HMM.transition(low, high), np.kron(np.eye(8), A_el), atol=1e-9)


def test_viterbi_uses_each_steps_own_transitions():
    # two states; step 1 must stay, step 2 must switch (log 0 elsewhere)
    stay, switch = np.log(np.eye(2) + 1e-300), np.log(np.fliplr(np.eye(2)) + 1e-300)
    log_B = np.log(np.array([[0.9, 0.1], [0.5, 0.5], [0.5, 0.5]]))
    path, log_p = viterbi(np.log([0.5, 0.5]), [stay, switch], log_B)
    assert path == [0, 0, 1]
    assert log_p == pytest.approx(np.log(0.5 * 0.9 * 0.5 * 0.5))
    path, _ = viterbi(np.log([0.5, 0.5]), [switch, stay], log_B)
    assert path == [0, 1, 1]


def views_orbiting(estimate_for, azimuths=(-100.0, -60.0, -20.0)) -> list[ViewEstimates]:
    return [
        ViewEstimates(i, 0.1 * i, camera_at(az, 40.0), estimate_for(i, az)) for i, az in enumerate(azimuths)
    ]


def test_fused_pose_is_the_median_of_the_estimates_the_viterbi_path_selects_with_details():
    T_obj = np.eye(4)
    views = views_orbiting(lambda i, az: [(T_obj, 0.8)])
    result = HMM.fuse(views, symmetries=[np.eye(4)], diameter_m=0.1, centre_obj=np.zeros(3))
    assert np.array_equal(result.T_base_obj, T_obj) and result.confidence == pytest.approx(0.8)
    assert set(result.details) == {"state_path", "frames_selected", "log_prob"}
    assert result.details["frames_selected"] == [0, 1, 2]
    # each view's camera position in the object frame: azimuth -100, -60, -20 at 40 degrees up
    assert result.details["state_path"] == [HMM.sector(T_obj, v.T_base_cam) for v in views]
    # eq. (1)-(7) along the path: uniform prior 1/24, emission 0.8 in each visited state, and the
    # motion transitions between consecutive cameras
    p = result.details["state_path"]
    A = [HMM.transition(a.T_base_cam, b.T_base_cam) for a, b in zip(views, views[1:], strict=False)]
    expected = np.log(1 / 24) + 3 * np.log(0.8) + np.log(A[0][p[0], p[1]]) + np.log(A[1][p[1], p[2]])
    assert result.details["log_prob"] == pytest.approx(expected, rel=1e-9)


def test_a_run_of_wrong_estimates_at_the_end_does_not_decide():
    # five views agree, the last two see the same wrong template (as the arm's last frames do):
    # the median of the selected estimates is the agreed pose, not the latest estimate
    right = make_T(np.eye(3), np.array([0.002, 0.0, 0.0]))
    wrong = make_T(rpy_to_R(np.radians([0.0, 0.0, 71.0])), np.array([0.0, 0.01, 0.0]))
    azimuths = (-120.0, -100.0, -80.0, -60.0, -40.0, -20.0, 0.0)
    views = views_orbiting(lambda i, az: [(wrong if i >= 5 else right, 0.9)], azimuths)
    for strategy in (HMM, MHMM):
        result = strategy.fuse(views, symmetries=[np.eye(4)], diameter_m=0.1, centre_obj=np.zeros(3))
        assert np.allclose(result.T_base_obj, right), strategy.name
        selected = result.details["frames_selected"]
        assert sum(i < 5 for i in selected) > sum(i >= 5 for i in selected)


def test_estimates_below_the_emission_floor_give_no_estimate():
    # scores under the 1e-3 floor weigh less than an empty sector: no state holds an estimate
    views = views_orbiting(lambda i, az: [(np.eye(4), 0.0005)])
    result = HMM.fuse(views, symmetries=[np.eye(4)], diameter_m=0.1, centre_obj=np.zeros(3))
    assert result.T_base_obj is None and result.confidence == 0.0
    assert result.no_estimate_reason == "the Viterbi path visits no sector with an estimate"
    assert len(result.details["state_path"]) == 3


def test_of_equal_scores_in_one_sector_the_first_candidate_wins():
    a = make_T(np.eye(3), np.array([0.001, 0.0, 0.0]))
    b = make_T(np.eye(3), np.array([-0.001, 0.0, 0.0]))  # same sector, same score, listed second
    views = views_orbiting(lambda i, az: [(a, 0.7), (b, 0.7)])
    result = HMM.fuse(views, symmetries=[np.eye(4)], diameter_m=0.1, centre_obj=np.zeros(3))
    assert np.array_equal(result.T_base_obj, a)


def test_fuse_hands_the_bounding_box_centre_to_the_sectors():
    centre = np.array([0.3, 0.0, 0.0])  # far off the model origin: sectors seen from it differ
    views = [
        ViewEstimates(i, 0.1 * i, camera_at(az, 40.0, centre=centre), [(np.eye(4), 0.8)])
        for i, az in enumerate((-100.0, -60.0, -20.0))
    ]
    result = HMM.fuse(views, symmetries=[np.eye(4)], diameter_m=0.1, centre_obj=centre)
    assert result.details["state_path"] == [HMM.sector(np.eye(4), v.T_base_cam, centre) for v in views]
    around_origin = [HMM.sector(np.eye(4), v.T_base_cam, np.zeros(3)) for v in views]
    assert around_origin != result.details["state_path"]


def test_a_pose_on_a_sector_edge_stays_in_its_sector_whatever_its_rounding():
    # LINE-2D's template viewpoints lie on the edges (azimuth 90 and -180 degrees): 1e-15 of
    # rounding error either way must not move an estimate to the neighbouring sector
    for azimuth in (90.0, -180.0, 180.0, 45.0):
        a = np.radians(azimuth)
        sectors = set()
        for eps in (-1e-15, 0.0, 1e-15):
            camera = make_T(np.eye(3), np.array([0.4 * np.cos(a + eps), 0.4 * np.sin(a + eps), 0.3]))
            sectors.add(HMM.sector(np.eye(4), camera))
        assert len(sectors) == 1, azimuth
    at_plus, at_minus = (
        HMM.sector(np.eye(4), make_T(np.eye(3), np.array([-0.4, y, 0.3]))) for y in (1e-17, -1e-17)
    )
    assert at_plus == at_minus  # +180 and -180 degrees are one edge
