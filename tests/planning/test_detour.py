"""Detours (planning/detour.py): OMPL RRTConnect with the certified motion check."""

from pathlib import Path

import numpy as np
import pytest

from smsrs_plan.model.cases import load_state
from smsrs_plan.model.chain import load_chain
from smsrs_plan.model.kinematics import kinematics, pair_clearances_m
from smsrs_plan.planning.motion_check import (
    batch_clearance,
    certify_segment,
    check_path,
    check_segment,
)
from smsrs_plan.planning.paths.detour import find_detour

DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.fixture(scope="module")
def crossing(chain):
    return (
        load_state(DATA / "crossing_start.toml", chain),
        load_state(DATA / "crossing_goal.toml", chain),
    )


def test_batch_clearance_is_the_model_clearance(chain):
    Q = np.random.default_rng(1).uniform(chain.q_min_rad, chain.q_max_rad, (37, chain.n_joints))
    moving = kinematics(chain).moving
    np.testing.assert_allclose(
        batch_clearance(chain)(Q), pair_clearances_m(chain, Q)[:, moving], atol=1e-12
    )


def test_certified_segments_are_clear_on_dense_samples_and_colliding_ones_rejected(chain):
    rng = np.random.default_rng(5)
    clear = batch_clearance(chain)
    s = np.linspace(0, 1, 1001)[:, None]
    verdicts = []
    for _ in range(40):
        q0 = rng.uniform(chain.q_min_rad, chain.q_max_rad)
        q1 = q0 + rng.normal(0, 0.15, q0.size)
        ok = certify_segment(clear, q0, q1, clearance_m=1e-3)
        dense = clear(q0 + s * (q1 - q0)).min()
        if ok:
            assert dense > 1e-3
        if dense <= 0:
            assert not ok
        verdicts.append(ok)
    assert any(verdicts) and not all(verdicts)  # both kinds of segment were drawn


def test_detour_of_a_colliding_segment_is_certified(chain, crossing):
    q0, q1 = crossing
    assert check_segment(chain, q0, q1).collision
    res = find_detour(chain, q0, q1, seed=0)
    assert res.success, res.message
    W = res.waypoints_rad
    np.testing.assert_array_equal(W[0], q0)
    np.testing.assert_array_equal(W[-1], q1)
    assert len(W) >= 3
    assert np.all(chain.within_limits(W))
    again = check_path(chain, W)
    assert again.success and again.clearance_lower_bound_m > 0
    s = np.linspace(0, 1, 501)[:, None]
    for a, b in zip(W[:-1], W[1:]):
        assert pair_clearances_m(chain, a + s * (b - a)).min() > 0


def test_same_seed_same_detour(chain, crossing):
    a = find_detour(chain, *crossing, seed=3)
    other = find_detour(chain, *crossing, seed=5)  # another seed in between changes nothing
    b = find_detour(chain, *crossing, seed=3)
    np.testing.assert_array_equal(a.waypoints_rad, b.waypoints_rad)
    assert other.success


def test_enclosed_goal_has_no_detour():
    ring = load_chain(DATA / "ring.toml")
    q0 = load_state(DATA / "ring_start.toml", ring)
    q1 = load_state(DATA / "ring_goal.toml", ring)
    assert pair_clearances_m(ring, q0).min() > 0 and pair_clearances_m(ring, q1).min() > 0
    res = find_detour(ring, q0, q1, time_limit_s=0.3)
    assert not res.success and res.waypoints_rad is None
    assert "no collision-free path" in res.message


def test_unknown_planner(chain, crossing):
    with pytest.raises(ValueError, match="planner"):
        find_detour(chain, *crossing, planner="Dijkstra")


def _length(W):
    return float(np.linalg.norm(np.diff(W, axis=0), axis=1).sum())


def test_shortened_detour_is_certified_and_not_longer(chain, crossing):
    from smsrs_plan.planning.paths.pathopt import shorten_path

    res = find_detour(chain, *crossing, seed=0)
    short = shorten_path(chain, res.waypoints_rad)
    assert short.success, short.message
    W = short.waypoints_rad
    np.testing.assert_array_equal(W[0], crossing[0])
    np.testing.assert_array_equal(W[-1], crossing[1])
    assert check_path(chain, W).success
    assert _length(W) <= _length(res.waypoints_rad) + 1e-9


def test_straightening_keeps_the_path_certified_and_ends_fixed(chain, crossing):
    from smsrs_plan.planning.paths.detour import straighten_joints

    raw = find_detour(chain, *crossing, seed=1, simplify=False).waypoints_rad
    W = straighten_joints(batch_clearance(chain), raw)
    np.testing.assert_array_equal(W[[0, -1]], raw[[0, -1]])
    assert check_path(chain, W).success
    travel = lambda P: np.abs(np.diff(P, axis=0)).sum()  # noqa: E731
    assert travel(W) <= travel(raw)


def test_start_closer_than_the_margin_still_gets_a_detour(chain, crossing):
    """A start 0.3 mm from contact (less than the 1 mm margin) is collision-free: it still plans."""
    from scipy.optimize import brentq

    q0, q1 = crossing
    clear = batch_clearance(chain)
    gap = lambda s: clear(q0 + s * (q1 - q0)).min() - 3e-4  # noqa: E731
    s = brentq(gap, 0.0, 0.33)  # the straight segment first overlaps at s ≈ 0.33
    q_near = q0 + s * (q1 - q0)
    assert 0 < clear(q_near).min() < 1e-3
    res = find_detour(chain, q_near, q1, seed=0)
    assert res.success, res.message
    assert check_path(chain, res.waypoints_rad).success


def test_straightening_puts_a_monotone_joint_that_lags_back_on_the_line(chain):
    """Two joints both move monotonically, but at the waypoint one is a quarter of its way and the
    other three quarters: nothing travels in excess, yet a jerk-limited motion would wait for
    them. Straightening puts both on the start → goal line at the waypoint's progress (here
    one half); the path stays certified and the ends stay put."""
    from smsrs_plan.planning.paths.detour import straighten_joints

    q0 = np.zeros(chain.n_joints)  # the straight chain: every pair far apart for small moves
    q1 = q0.copy()
    q1[[3, 4]] = 0.2
    wp = q0.copy()
    wp[[3, 4]] = 0.05, 0.15
    W0 = np.vstack([q0, wp, q1])
    clear = batch_clearance(chain)
    assert all(certify_segment(clear, a, b) for a, b in zip(W0[:-1], W0[1:]))
    W = straighten_joints(clear, W0, velocity_max_rad_s=chain.velocity_max_rad_s)
    np.testing.assert_array_equal(W[[0, -1]], W0[[0, -1]])
    np.testing.assert_allclose(W[1, [3, 4]], 0.1, atol=1e-12)
    assert check_path(chain, W).success
