"""planning/pathopt.py: certified collision-free waypoints around a colliding straight segment."""

from pathlib import Path

import numpy as np

from smsrs_plan import load_state
from smsrs_plan.planning.motion_check import check_segment
from smsrs_plan.planning.paths.pathopt import find_path

DATA = Path(__file__).resolve().parents[1] / "data"


def test_detour_around_the_crossing_pair(chain):
    q0 = load_state(DATA / "crossing_start.toml", chain)
    q1 = load_state(DATA / "crossing_goal.toml", chain)
    assert check_segment(chain, q0, q1).collision  # the straight segment collides
    res = find_path(chain, q0, q1, seed=0)
    assert res.success and res.check.success
    W = res.waypoints_rad
    assert len(W) >= 3
    np.testing.assert_array_equal(W[0], q0)
    np.testing.assert_array_equal(W[-1], q1)
    assert np.all(W >= chain.q_min_rad) and np.all(W <= chain.q_max_rad)
    for a, b in zip(W, W[1:]):  # every sub-segment certified on its own
        assert check_segment(chain, a, b).success
    assert res.attempts[-1]["certified"]


def test_same_seed_same_path(chain):
    q0 = load_state(DATA / "crossing_start.toml", chain)
    q1 = load_state(DATA / "crossing_goal.toml", chain)
    a = find_path(chain, q0, q1, seed=4, knot_counts=(3,))
    b = find_path(chain, q0, q1, seed=4, knot_counts=(3,))
    assert a.success == b.success
    if a.success:
        np.testing.assert_array_equal(a.waypoints_rad, b.waypoints_rad)


def test_no_knots_no_path(chain):
    q0 = load_state(DATA / "crossing_start.toml", chain)
    q1 = load_state(DATA / "crossing_goal.toml", chain)
    res = find_path(chain, q0, q1, knot_counts=())
    assert not res.success and res.waypoints_rad is None and "no collision-free path" in res.message
