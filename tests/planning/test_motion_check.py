"""The certified motion check: its step bound holds, and what it certifies is collision-free."""

from pathlib import Path

import numpy as np
import pytest

from smsrs_plan import load_state
from smsrs_plan.model.kinematics import (
    kinematics,
    lipschitz_matrix,
    module_pairs,
    pair_clearances_m,
)
from smsrs_plan.planning.motion_check import check_path, check_segment

DATA = Path(__file__).resolve().parents[1] / "data"


def random_q(chain, rng, scale=1.0):
    lo, hi = chain.q_min_rad, chain.q_max_rad
    return (lo + hi) / 2 + (hi - lo) / 2 * scale * (2 * rng.random(lo.size) - 1)


def test_step_bound_holds_along_random_segments(chain):
    """|c_ij(s') - c_ij(s)| <= (L @ |dq|)_ij |s' - s| on dense samples of random segments."""
    L = lipschitz_matrix(chain)
    rng = np.random.default_rng(5)
    s = np.linspace(0, 1, 4001)
    ratios = []
    for _ in range(30):
        q0, q1 = random_q(chain, rng), random_q(chain, rng)
        C = pair_clearances_m(chain, q0 + s[:, None] * (q1 - q0))
        rate = np.abs(np.diff(C, axis=0)).max(axis=0) / (s[1] - s[0])
        beta = L @ np.abs(q1 - q0)
        assert np.all(rate <= beta + 1e-9)
        ratios.append(np.max(rate[beta > 0] / beta[beta > 0]))
    assert max(ratios) > 0.3  # and it is not vacuous: within a small factor of the real rate


def test_neighbours_have_zero_bound_and_constant_distance(chain):
    L = lipschitz_matrix(chain)
    pairs = module_pairs(chain)
    names = chain.module_names
    neighbours = {
        ("base", "a1"),
        ("a1", "a2"),
        ("a2", "a3"),
        ("a3", "a4"),
        ("base", "b1"),
        ("b1", "b2"),
        ("b2", "b3"),
        ("b3", "b4"),
    }
    zero = {(names[i], names[j]) for p, (i, j) in enumerate(pairs) if not L[p].any()}
    assert zero == neighbours
    rng = np.random.default_rng(2)
    C = pair_clearances_m(chain, np.array([random_q(chain, rng) for _ in range(20)]))
    rows = [p for p in range(len(pairs)) if not L[p].any()]
    np.testing.assert_allclose(np.ptp(C[:, rows], axis=0), 0.0, atol=1e-12)


def test_crossing_pair_collides_and_certified_segments_are_free(chain):
    q0 = load_state(DATA / "crossing_start.toml", chain)
    q1 = load_state(DATA / "crossing_goal.toml", chain)
    assert pair_clearances_m(chain, q0).min() > 0 and pair_clearances_m(chain, q1).min() > 0
    res = check_segment(chain, q0, q1)
    assert res.collision and not res.success
    s = res.s_at_min
    assert pair_clearances_m(chain, q0 + s * (q1 - q0)).min() <= 0  # a real overlap, where it says
    assert set(res.closest_pair) == {"a4", "b4"}


def test_certified_means_free_on_dense_samples(chain):
    rng = np.random.default_rng(9)
    certified = 0
    s = np.linspace(0, 1, 3001)[:, None]
    for _ in range(60):
        q0, q1 = random_q(chain, rng, 0.5), random_q(chain, rng, 0.5)
        if min(pair_clearances_m(chain, q0).min(), pair_clearances_m(chain, q1).min()) <= 0:
            continue
        res = check_segment(chain, q0, q1)
        # the check reports the pairs the joints move relative to each other (neighbours keep 107 mm)
        dense = pair_clearances_m(chain, q0 + s * (q1 - q0))[:, kinematics(chain).moving].min()
        if res.success:
            certified += 1
            assert dense > 0
            assert res.clearance_lower_bound_m <= dense + 1e-12  # the bound is a real lower bound
        else:
            assert res.collision == (dense <= 0) or dense < 1e-3
    assert certified >= 5


def test_path_of_one_configuration(chain):
    res = check_path(chain, np.zeros((1, chain.n_joints)))
    # straight chain: the closest pair that can move relative to each other is two modules apart
    # (1.6 m between centres), not a pair of neighbours (their fixed 107.18 mm gap)
    assert res.success and res.min_clearance_m == pytest.approx(1.6 - 2 * chain.modules[0].radius_m)


def test_timed_check_reports_the_moving_pairs_as_the_path_check_does(chain):
    """A timed motion whose moving pairs all stay farther apart than neighbours (107.18 mm): the
    closest pair reported is a moving pair, in the timed check as in the path check."""
    from smsrs_plan.planning.motion_check import check_timed
    from smsrs_plan.planning.timing.trajectory import plan_trajectory, sampled_state, segment

    q0 = np.zeros(chain.n_joints)
    q1 = q0.copy()
    q1[[2, 14]] = 0.3  # roll joints only: the chain stays straight
    traj = plan_trajectory(np.vstack([q0, q1]), chain)
    limits = {
        "velocity_max_rad_s": chain.velocity_max_rad_s,
        "acceleration_max_rad_s2": chain.acceleration_max_rad_s2,
        "jerk_max_rad_s3": chain.jerk_max_rad_s3,
    }
    at = sampled_state([segment(q0, q1, **limits)], np.zeros(1), np.array([traj.duration_s]))
    timed = check_timed(chain, lambda t: at(t)[:2], traj.duration_s)
    path = check_segment(chain, q0, q1)
    moving = {tuple(sorted(module_pairs(chain)[k])) for k in kinematics(chain).moving}
    names = chain.module_names
    pair = tuple(sorted(names.index(n) for n in timed.closest_pair))
    assert timed.success and path.success and pair in moving
    assert timed.min_clearance_m > 0.2 and timed.clearance_lower_bound_m > 0.2
    assert timed.closest_pair == path.closest_pair
