"""Known poses recovered on the hard shapes of docs/models.md, from noise-free model clouds as a
camera above sees them: what each estimator already holds on (LINE-2D on rendered views of them is
in test_line2d.py)."""

import numpy as np
import pytest

from scanbot.geometry.se3 import make_T, rpy_to_R
from scanbot.models import get_model
from tests.helpers import errors, make_estimator, posed_cloud

T_TRUE = make_T(rpy_to_R(np.radians([4.0, -3.0, 25.0])), np.array([0.55, 0.0, 0.05]))
CAMERA = np.array([0.55, -0.25, 0.45])  # above and in front, as the scan's arc starts


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SCANBOT_CACHE_DIR", str(tmp_path / "cache"))


def seen_from_above(name: str):
    """The model's surface samples facing the camera, in the base frame at T_TRUE."""
    return posed_cloud(name, T_TRUE, camera_base=CAMERA)


@pytest.mark.parametrize(("estimator", "name"), [("ppf", "can"), ("ppf", "freeform"), ("pca", "freeform")])
def test_known_pose_of_a_partial_view(estimator, name):
    # the can's rotation about its axis is free (declared symmetry): the error is taken modulo it
    info, obs = seen_from_above(name)
    est = make_estimator(estimator, name).estimate_cloud(obs)
    err = errors(est.best, T_TRUE, info)
    assert err.rot_err_deg < 0.5 and err.trans_err_mm < 0.5, err


def test_the_can_upside_down_is_an_error():
    # its necks differ: turned over, the can is 180 degrees off whatever its symmetry
    info = get_model("can")
    flipped = T_TRUE @ make_T(rpy_to_R([np.pi, 0.0, 0.0]), np.zeros(3))
    assert errors(flipped, T_TRUE, info).rot_err_deg == pytest.approx(180.0, abs=1.0)
    turned = T_TRUE @ make_T(rpy_to_R([0.0, 0.0, 1.0]), np.zeros(3))  # about its own axis
    offset = np.asarray(info.symmetries_continuous[0][1])
    turned[:3, 3] = T_TRUE[:3, 3] + T_TRUE[:3, :3] @ (offset - rpy_to_R([0.0, 0.0, 1.0]) @ offset)
    assert errors(turned, T_TRUE, info).rot_err_deg < 0.6  # the BOP discretization's half step


@pytest.mark.parametrize("estimator", ["pca", "ppf"])
def test_the_carton_is_not_taken_a_quarter_turn_off(estimator):
    # its sides differ by 4 mm: a quarter turn fits nearly as well, and only trying the winner
    # turned by each of the box's near-symmetries (and refining the best finely) finds the truth
    info, obs = seen_from_above("carton")
    est = make_estimator(estimator, "carton").estimate_cloud(obs)
    err = errors(est.best, T_TRUE, info)
    assert err.rot_err_deg < 0.5 and err.trans_err_mm < 0.5, err


def test_pca_reports_its_eigenvalue_ratios_and_tries_every_exchange_of_tied_axes():
    _, obs = seen_from_above("carton")
    details = make_estimator("pca", "carton").estimate_cloud(obs).details
    assert details["axes_tied"] == [True, True] and details["candidates_tried"] == 24
    assert min(details["eigenvalue_ratios"]["model"]) > 0.85  # 70 x 66 x 62 mm
    # the tee's axes are far apart: Table 1's pose and its three half turns only
    _, tee = seen_from_above("pvc_tee")
    details = make_estimator("pca", "pvc_tee").estimate_cloud(tee).details
    assert details["axes_tied"] == [False, False] and details["candidates_tried"] == 4
    assert max(details["eigenvalue_ratios"]["model"]) < 0.6


def test_icp_constraints_name_the_directions_a_surface_leaves_free():
    from scanbot.estimators.refine import icp_constraints

    rng = np.random.default_rng(1)
    # a plane: sliding within it is invisible to point-to-plane ICP
    plane = icp_constraints(
        np.c_[rng.uniform(-0.05, 0.05, (500, 2)), np.zeros(500)], np.tile([0, 0, 1.0], (500, 1))
    )
    assert plane["translation"]["eigenvalue_ratio"] < 1e-12
    assert abs(plane["translation"]["weakest_direction_base"][2]) < 1e-9  # an in-plane direction
    # a cylinder along x: translation along x and rotation about x are free
    a, x = rng.uniform(0, 2 * np.pi, 2000), rng.uniform(-0.08, 0.08, 2000)
    normals = np.c_[np.zeros(2000), np.cos(a), np.sin(a)]
    cyl = icp_constraints(np.c_[x, 0.02 * normals[:, 1:]], normals)
    # (about x exactly free only about the true axis: the samples' centroid is 0.1 mm off it)
    for key, tolerance in (("translation", 1e-12), ("rotation", 1e-3)):
        assert cyl[key]["eigenvalue_ratio"] < tolerance
        assert abs(abs(cyl[key]["weakest_direction_base"][0]) - 1) < 1e-3
    # a full sphere constrains every translation and no rotation
    u = rng.normal(size=(3000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    sphere = icp_constraints(0.03 * u, u)
    assert sphere["translation"]["eigenvalue_ratio"] > 0.9 and sphere["rotation"]["eigenvalue_ratio"] < 1e-12


def test_icp_constraints_against_closed_forms_and_unmoved_by_where_the_cloud_lies():
    from scanbot.estimators.refine import icp_constraints

    rng = np.random.default_rng(2)
    # three faces of a box with 100, 200 and 400 points: the translation normal matrix is
    # diag(100, 200, 400) / 700, so the smallest-to-largest eigenvalue ratio is 1/4, along x
    faces = []
    for axis, count in ((0, 100), (1, 200), (2, 400)):
        p = rng.uniform(0.0, 0.05, (count, 3))
        p[:, axis] = 0.0
        faces.append((p, np.tile(np.eye(3)[axis], (count, 1))))
    points = np.vstack([f[0] for f in faces])
    normals = np.vstack([f[1] for f in faces])
    box = icp_constraints(points, normals)
    assert np.isclose(box["translation"]["eigenvalue_ratio"], 0.25, rtol=1e-12)
    assert np.isclose(abs(box["translation"]["weakest_direction_base"][0]), 1.0)
    # moving the cloud does not change how ICP is constrained (rotation is about its centroid)
    moved = icp_constraints(points + [0.4, -0.3, 0.7], normals)
    for key in ("translation", "rotation"):
        assert np.isclose(moved[key]["eigenvalue_ratio"], box[key]["eigenvalue_ratio"], rtol=1e-9)
        assert np.isclose(
            abs(np.dot(moved[key]["weakest_direction_base"], box[key]["weakest_direction_base"])), 1.0
        )


def test_free_space_violation_asks_the_clouds_depth_images_about_the_model_at_the_pose():
    from types import SimpleNamespace

    from scanbot.estimators.refine import free_space_violation

    model = make_estimator("ppf", "pvc_tee").model
    asked = []

    class Recording:
        def violation(self, T_base_obj, points_obj, normals_obj):
            asked.append((T_base_obj, points_obj, normals_obj))
            return 0.125

    assert free_space_violation(SimpleNamespace(free_space=Recording()), T_TRUE, model) == 0.125
    ((T, points, normals),) = asked
    assert T is T_TRUE and points is model.points and normals is model.normals
    assert free_space_violation(SimpleNamespace(free_space=None), T_TRUE, model) is None


def test_the_estimators_report_the_profiles_weak_axis():
    info, obs = seen_from_above("profile")
    details = make_estimator("ppf", "profile").estimate_cloud(obs).details
    axis_base = T_TRUE[:3, 0]  # the extrusion runs along the model's x
    weak = np.asarray(details["icp_constraints"]["translation"]["weakest_direction_base"])
    assert abs(weak @ axis_base) > 0.9
    assert details["icp_constraints"]["translation"]["eigenvalue_ratio"] < 0.2


class MarkedFreeSpace:
    """A stand-in for the depth images: poses turned by the tee's symmetry are 'seen through'."""

    def __init__(self, T_bad):
        self.T_bad = T_bad

    def violation(self, T_base_obj, points_obj, normals_obj):
        return 0.2 if np.allclose(T_base_obj[:3, :3], self.T_bad[:3, :3], atol=0.05) else 0.0


def test_free_space_decides_between_equally_fitting_candidates():
    # the tee and its half turn fit its cloud equally (fitness ties); whichever of them free
    # space contradicts loses, in either order (without it the residual decides)
    from scanbot.config import IcpSpec
    from scanbot.estimators.refine import select_and_polish

    info, obs = seen_from_above("pvc_tee")
    model = make_estimator("ppf", "pvc_tee").model
    turned = T_TRUE @ np.asarray(info.symmetries_discrete[0])
    for bad, good in ((turned, T_TRUE), (T_TRUE, turned)):
        for order in ([T_TRUE, turned], [turned, T_TRUE]):
            ranked = select_and_polish(
                order, obs.points_base, obs.normals_base, model, IcpSpec(), free_space=MarkedFreeSpace(bad)
            )
            assert np.allclose(ranked.refined[0].T_base_obj[:3, :3], good[:3, :3], atol=0.01)


def test_distinct_poses_are_counted_modulo_the_declared_symmetries():
    from scanbot.estimators.hypotheses import DISTINCT_DEG, distinct_poses

    info = get_model("pvc_tee")
    model = make_estimator("ppf", "pvc_tee").model
    S = np.asarray(info.symmetries_discrete[0])
    near = T_TRUE @ make_T(rpy_to_R(np.radians([0.0, 0.0, 0.8 * DISTINCT_DEG])), np.zeros(3))
    far = T_TRUE @ make_T(rpy_to_R(np.radians([0.0, 0.0, 1.5 * DISTINCT_DEG])), np.zeros(3))
    shifted = T_TRUE @ make_T(np.eye(3), np.array([0.0, 0.0, 0.03 * info.diameter_m]))
    poses = [T_TRUE, T_TRUE @ S, near, far, shifted]
    # the symmetric version and the one within DISTINCT_DEG join the truth
    assert distinct_poses(poses, model) == [0, 3, 4]


def test_ppf_ranks_with_the_clouds_free_space_and_reports_the_winners_share():
    # a stand-in for the depth images that counts its questions and finds 2.5 % seen through
    # (PCA asks the depth images more, what they saw of the model: tests/perception)
    info, obs = seen_from_above("pvc_tee")
    asked = []

    class Counting:
        def violation(self, T_base_obj, points_obj, normals_obj):
            asked.append(T_base_obj)
            return 0.025

    obs.free_space = Counting()
    est = make_estimator("ppf", "pvc_tee").estimate_cloud(obs)
    assert est.details["free_space_violation"] == 0.025
    # every refined candidate was asked while ranking, and the winner once more for the report
    assert len(asked) >= 2 and any(np.array_equal(T, est.best) for T in asked)


def quarter_turned_junction_box(model):
    """T_base_obj of the junction box turned a quarter about its vertical axis so that its square
    shell lies where the true one does (only its hub moves): ICP of the model onto itself."""
    from scanbot.estimators.refine import refine_pose

    c = model.points.mean(0)
    turn = make_T(rpy_to_R(np.radians([0.0, 0.0, 90.0])), np.zeros(3))
    start = make_T(turn[:3, :3], c - turn[:3, :3] @ c)
    shell = model.points[:, 2] > model.points[:, 2].min() + 0.01  # the walls and the lid
    T_obj_turned, _, _ = refine_pose(start, model.points[shell], model.normals[shell], model,
                                     max_correspondence_m=(0.01, 0.003), iterations=40, max_points=4000,
                                     inlier_ratio=0.8, max_normal_angle_deg=45.0)  # fmt: skip
    return T_TRUE @ T_obj_turned


def test_a_tie_between_distinct_poses_is_reported_ambiguous():
    # the junction box with its hub hidden: the part of it both the true pose and the quarter
    # turn explain fits both as well; the report names the turn as the rival (about 90 degrees
    # away), unless free space contradicts one of them; seen whole, the hub decides
    from scanbot.config import IcpSpec
    from scanbot.estimators.refine import select_and_polish
    from scanbot.geometry.se3 import transform_points
    from tests.helpers import cloud

    model = make_estimator("ppf", "pvc_junction_box").model
    turned = quarter_turned_junction_box(model)
    _, whole = posed_cloud("pvc_junction_box", T_TRUE)
    from scipy.spatial import cKDTree

    d, _ = cKDTree(transform_points(turned, model.points)).query(whole.points_base)
    both = d < 0.001
    hidden_hub = cloud(whole.points_base[both], whole.normals_base[both])
    assert 0.5 < both.mean() < 0.97  # the hub (and what the turn moves) is left out

    tied = select_and_polish(
        [T_TRUE, turned], hidden_hub.points_base, hidden_hub.normals_base, model, IcpSpec()
    )
    report = tied.evidence
    assert report["ambiguous"] and 85.0 < report["rival"]["rotation_to_chosen_deg"] < 95.0
    assert [h["chosen"] for h in report["hypotheses"]].count(True) == 1
    assert {h["stage"] for h in report["hypotheses"]} == {"quick", "fine"}

    for bad in (turned, T_TRUE):
        decided = select_and_polish([T_TRUE, turned], hidden_hub.points_base, hidden_hub.normals_base, model,
                                    IcpSpec(), free_space=MarkedFreeSpace(bad))  # fmt: skip
        assert not decided.evidence["ambiguous"]
        hypotheses = decided.evidence["hypotheses"]
        chosen = next(h for h in hypotheses if h["chosen"])
        assert chosen["seen_through"] == 0.0 and chosen["score"] == chosen["fitness"]
        # the contradicted pose fitted as well, and its evidence says what it lost by
        assert any(h["seen_through"] == 0.2 and h["fitness"] >= chosen["fitness"] - 0.001 for h in hypotheses)

    seen = select_and_polish([T_TRUE, turned], whole.points_base, whole.normals_base, model, IcpSpec())
    assert not seen.evidence["ambiguous"]
    assert errors(seen.refined[0].T_base_obj, T_TRUE, get_model("pvc_junction_box")).rot_err_deg < 0.5
