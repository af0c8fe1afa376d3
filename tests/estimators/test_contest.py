"""Ties between distinct poses settled by the surface they disagree on: depth images ray-cast
with Open3D (independent of the estimators and of MuJoCo) of a junction box on a table, seen
from three sides; its quarter turn fits its shell as well, but puts its hub elsewhere."""

import numpy as np
import pytest

from scanbot.estimators.hypotheses import CONTEST_MIN_HITS, Refined, contest, settle_ties
from scanbot.geometry.se3 import look_at, make_T, rpy_to_R
from scanbot.models import get_model, load_mesh
from scanbot.perception.freespace import FreeSpace
from tests.estimators.test_shapes import T_TRUE, quarter_turned_junction_box
from tests.helpers import make_estimator
from tests.perception.test_depth_segment import INTR, box, render

TARGET = np.array([0.55, 0.0, 0.0])
EYES = [np.array(e) for e in ([0.30, -0.15, 0.40], [0.75, -0.25, 0.38], [0.60, 0.30, 0.40])]


@pytest.fixture(scope="module")
def junction_box(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("SCANBOT_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))
    info = get_model("pvc_junction_box")
    model = make_estimator("ppf", "pvc_junction_box").model
    mesh = load_mesh(info)
    T_true = make_T(rpy_to_R(np.radians([0.0, 0.0, 25.0])), TARGET - [0.0, 0.0, mesh.vertices[:, 2].min()])
    T_turned = T_true @ np.linalg.inv(T_TRUE) @ quarter_turned_junction_box(model)  # turned at T_true
    posed = mesh.copy().apply_transform(T_true)
    yield info, model, posed, T_true, T_turned
    mp.undo()


def free_space(meshes) -> FreeSpace:
    cameras = [look_at(eye, TARGET + [0.0, 0.0, 0.02]) for eye in EYES]
    return FreeSpace.of_images([render(meshes, T)[0] for T in cameras], cameras, INTR.K)


TABLE = box((1.0, 1.0, 0.04), (0.55, 0.0, -0.02))


def settle_tie(free: FreeSpace, model, T_true, T_turned):
    """The quarter turn ranked first, the truth tied with it (equal scores): (turned, truth, the
    pose settle_ties chose, its contests)."""
    turned, truth = (Refined(T, 0.99, 1e-4, T) for T in (T_turned, T_true))
    judged = [
        ("quick", "candidate 1", turned),
        ("fine", "candidate 1", turned),
        ("fine", "candidate 2", truth),
    ]
    chosen, contests, _ = settle_ties(turned, judged, lambda r: 0.99, None, free, model, 0.015)
    return turned, truth, chosen, contests


def test_the_surface_two_poses_disagree_on_decides_when_the_cameras_see_it(junction_box):
    _, model, posed, T_true, T_turned = junction_box
    seen = free_space([TABLE, posed])
    c = contest(seen, model, T_true, T_turned)
    assert c["a"]["points"] > 50 and c["b"]["points"] > 50  # the hub and where the turn puts it
    assert c["a"]["net"] - c["b"]["net"] >= CONTEST_MIN_HITS
    assert (
        c["a"]["seen_through"] == 0 and c["b"]["seen_through"] > 0
    )  # the turned hub where the table was seen

    # ranked first by a residual's chance, the turn loses the contest to the truth
    turned, truth, chosen, contests = settle_tie(seen, model, T_true, T_turned)
    assert chosen is truth and contests[id(turned)]["decided"]


def test_a_contest_over_hidden_surface_decides_nothing(junction_box):
    _, model, posed, T_true, T_turned = junction_box
    # a bin whose walls rise above the box, close around it: the cameras see its lid only
    lo, hi = posed.bounds
    walls = [box((0.24, 0.01, hi[2] + 0.08), ((lo[0] + hi[0]) / 2, y, (hi[2] + 0.08) / 2))
             for y in (lo[1] - 0.012, hi[1] + 0.012)]  # fmt: skip
    walls += [box((0.01, 0.24, hi[2] + 0.08), (x, (lo[1] + hi[1]) / 2, (hi[2] + 0.08) / 2))
              for x in (lo[0] - 0.012, hi[0] + 0.012)]  # fmt: skip
    hidden = free_space([TABLE, posed, *walls])
    c = contest(hidden, model, T_true, T_turned)
    assert abs(c["a"]["net"] - c["b"]["net"]) < CONTEST_MIN_HITS
    turned, truth, chosen, contests = settle_tie(hidden, model, T_true, T_turned)
    assert chosen is turned and not contests[id(truth)]["decided"]  # the first stays; still ambiguous


def test_judge_counts_supported_and_seen_through_samples():
    from tests.perception.test_freespace import CAMERA, square, table_seen
    from tests.perception.test_freespace import INTR as SMALL

    points, normals = square()
    free = FreeSpace.of_images([table_seen()], [CAMERA], SMALL.K)
    n = len(points)
    assert free.judge(make_T(np.eye(3), np.zeros(3)), points, normals, 0.003) == (n, 0)
    assert free.judge(make_T(np.eye(3), np.array([0.0, 0.0, 0.02])), points, normals, 0.003) == (0, n)
    assert free.judge(make_T(np.eye(3), np.array([0.0, 0.0, -0.02])), points, normals, 0.003) == (
        0,
        0,
    )  # hidden
    assert free.judge(make_T(np.eye(3), np.array([0.0, 0.0, 0.002])), points, normals, 0.003) == (n, 0)
