"""The octahedral hypotheses of tied principal axes, and the near-symmetries of a box."""

import numpy as np
import pytest

from scanbot.geometry.symmetry import axis_exchanges, near_symmetries


@pytest.mark.parametrize(
    ("tied", "count"), [([False, False], 4), ([True, False], 8), ([False, True], 8), ([True, True], 24)]
)
def test_axis_exchanges_are_the_proper_signed_permutations_of_tied_axes(tied, count):
    Ps = axis_exchanges(tied)
    assert len(Ps) == count and np.array_equal(Ps[0], np.eye(3))
    assert len({P.tobytes() for P in Ps}) == count  # all distinct
    groups = [0, 0 if tied[0] else 1, (0 if tied[0] else 1) if tied[1] else 2]
    for P in Ps:
        assert np.allclose(P @ P.T, np.eye(3)) and np.linalg.det(P) == pytest.approx(1.0)
        moved_to = np.abs(P).argmax(axis=0)  # axis i goes to axis moved_to[i]
        assert all(groups[moved_to[i]] == groups[i] for i in range(3))  # only within a tie


def box_surface(size_m, n=6000, seed=0):
    rng = np.random.default_rng(seed)
    half = np.asarray(size_m) / 2
    u = rng.uniform(-1, 1, (n, 3)) * half
    face = rng.integers(0, 3, n)
    u[np.arange(n), face] = np.sign(u[np.arange(n), face]) * half[face]
    return u


def test_a_box_with_nearly_equal_sides_has_the_23_turns_of_the_cube_as_near_symmetries():
    points = box_surface([0.070, 0.066, 0.062]) + [0.1, 0.2, 0.3]  # eigenvalue ratios 0.9
    centre = points.mean(axis=0)
    turns = near_symmetries(points, threshold=0.75)
    assert len(turns) == 23
    for T in turns:  # each a turn about the centroid by 90, 120 or 180 degrees
        assert np.allclose(T[:3, :3] @ centre + T[:3, 3], centre, atol=1e-12)
        angle = np.degrees(np.arccos(np.clip((np.trace(T[:3, :3]) - 1) / 2, -1, 1)))
        assert min(abs(angle - a) for a in (90, 120, 180)) < 1.0
    # a long box has none: its eigenvalues are far apart; a square rod has the 7 of its section
    assert near_symmetries(box_surface([0.21, 0.1, 0.062]), threshold=0.75) == []
    assert len(near_symmetries(box_surface([0.16, 0.04, 0.04]), threshold=0.75)) == 7
