"""ruckig segments: straight in joint space, time-optimal, within every limit at every sample."""

import numpy as np
import pytest
from uneven import uneven_limits  # tests/planning is on sys.path

from smsrs_plan.model.files import InputError
from smsrs_plan.planning.timing.along_path import plan_along_path
from smsrs_plan.planning.timing.joint_path import HarmonicPath
from smsrs_plan.planning.timing.nonstop import plan_nonstop_trajectory
from smsrs_plan.planning.timing.trajectory import MODES, plan_trajectory, trajectory_result


@pytest.fixture
def segment_ends(chain):
    rng = np.random.default_rng(11)
    lo, hi = chain.q_min_rad, chain.q_max_rad
    return lo + (hi - lo) * rng.random(lo.size), lo + (hi - lo) * rng.random(lo.size)


def test_segment_is_straight_and_time_optimal(single_joint_duration, chain, segment_ends):
    q0, q1 = segment_ends
    tr = plan_trajectory(np.vstack([q0, q1]), chain, dt_s=0.05)
    # phase synchronisation: every sample is q0 + sigma(t) * (q1 - q0), one sigma for all joints
    d = q1 - q0
    sigma = (tr.q_rad - q0) @ d / (d @ d)
    np.testing.assert_allclose(tr.q_rad, q0 + sigma[:, None] * d, atol=1e-12)
    assert np.all(np.diff(sigma) >= -1e-12)
    # as long as the slowest joint alone needs, no longer
    alone = [
        single_joint_duration(
            q0[k],
            q1[k],
            chain.velocity_max_rad_s[k],
            chain.acceleration_max_rad_s2[k],
            chain.jerk_max_rad_s3[k],
        )
        for k in range(q0.size)
    ]
    assert tr.duration_s == pytest.approx(max(alone), rel=1e-9)
    np.testing.assert_allclose(tr.independent_min_durations_s[0], alone, rtol=1e-9)


def test_samples_start_and_end_exactly_at_rest(chain, segment_ends):
    q0, q1 = segment_ends
    tr = plan_trajectory(np.vstack([q0, q1]), chain, dt_s=0.1)
    np.testing.assert_array_equal(tr.q_rad[0], q0)
    np.testing.assert_array_equal(tr.q_rad[-1], q1)
    assert not tr.qd_rad_s[0].any() and not tr.qd_rad_s[-1].any()
    assert tr.duration_s <= tr.t_s[-1] < tr.duration_s + 0.1  # the first grid time at the end
    np.testing.assert_allclose(np.diff(tr.t_s), 0.1, rtol=0, atol=1e-12)  # every step, the last too
    assert tr.t_s[3] == 0.3 and repr(tr.t_s[1]) == "np.float64(0.1)"  # not 0.30000000000000004


def test_jerk_is_ruckigs_and_within_its_limit(chain, segment_ends):
    q0, q1 = segment_ends
    dt = 0.01
    tr = plan_trajectory(np.vstack([q0, q1]), chain, dt_s=dt)
    jmax = chain.jerk_max_rad_s3
    assert np.all(np.abs(tr.qddd_rad_s3) <= jmax * (1 + 1e-9))
    assert np.abs(tr.qddd_rad_s3).max(axis=0).max() == pytest.approx(jmax.max())  # reached
    # where the jerk is the same at both ends of a step, acceleration changes by jerk * dt
    same = np.all(tr.qddd_rad_s3[1:] == tr.qddd_rad_s3[:-1], axis=1)
    moving = tr.t_s[1:] <= tr.duration_s
    steps = same & moving
    assert steps.sum() > 0.8 * steps.size * moving.mean()
    np.testing.assert_allclose(
        (np.diff(tr.qdd_rad_s2, axis=0) / dt)[steps], tr.qddd_rad_s3[:-1][steps], rtol=0, atol=1e-9
    )
    assert not tr.qddd_rad_s3[-1].any()


def test_limits_hold_at_every_sample(assert_within_limits, chain, segment_ends):
    q0, q1 = segment_ends
    assert_within_limits(plan_trajectory(np.vstack([q0, q1]), chain, dt_s=0.02), chain)


def test_waypoints_rest_and_segments_add_up(assert_within_limits, chain, segment_ends):
    q0, q2 = segment_ends
    q1 = np.zeros_like(q0)
    W = np.vstack([q0, q1, q2])
    tr = plan_trajectory(W, chain, dt_s=0.05)
    one = plan_trajectory(W[:2], chain).duration_s
    two = plan_trajectory(W[1:], chain).duration_s
    assert tr.duration_s == pytest.approx(one + two)
    assert tr.segment_start_s == pytest.approx([0.0, one])
    # inside each segment the samples lie on that segment's straight line
    for k, (a, b) in enumerate(zip(W[:-1], W[1:])):
        t0, t1 = tr.segment_start_s[k], tr.segment_start_s[k] + tr.segment_durations_s[k]
        inside = (tr.t_s >= t0) & (tr.t_s <= t1)
        d = b - a
        s = (tr.q_rad[inside] - a) @ d / (d @ d)
        np.testing.assert_allclose(tr.q_rad[inside], a + s[:, None] * d, atol=1e-9)
    assert_within_limits(tr, chain)


def test_bad_dt(chain, segment_ends):
    with pytest.raises(ValueError):
        plan_trajectory(np.vstack(segment_ends), chain, dt_s=0.0)


def test_rest_to_rest_stays_on_the_segment_when_joint_limits_differ(chain):
    """ruckig's phase synchronisation falls back to time synchronisation when joints of
    different limits cannot share one profile; the segment must still be the straight one (the
    motion check certifies that), within every joint's limits."""
    rng = np.random.default_rng(5)
    uneven = uneven_limits(chain, rng)  # the limits first, then the states from the same stream
    for _ in range(5):
        q0, q1 = np.radians(rng.uniform(-30, 30, (2, chain.n_joints)))
        tr = plan_trajectory(np.vstack([q0, q1]), uneven, dt_s=0.01)
        d = q1 - q0
        s = (tr.q_rad - q0) @ d / (d @ d)
        assert np.abs(tr.q_rad - (q0 + s[:, None] * d)).max() < 1e-9
        assert np.all(np.abs(tr.qd_rad_s) <= uneven.velocity_max_rad_s * (1 + 1e-9))
        assert np.all(np.abs(tr.qdd_rad_s2) <= uneven.acceleration_max_rad_s2 * (1 + 1e-9))


def test_every_mode_has_the_one_sample_guard(chain, segment_ends):
    """rest to rest, non-stop and along a path refuse, before any sample is made, a motion that
    needs more than max_samples samples, with the same one line naming --dt."""
    q0, q1 = segment_ends
    W = np.vstack([q0, (q0 + q1) / 2 + 0.1, q1])
    path = HarmonicPath(q0, q1, np.zeros((0, chain.n_joints)))
    for make in (
        lambda: plan_trajectory(W, chain, dt_s=0.1, max_samples=10),
        lambda: plan_nonstop_trajectory(W, chain, dt_s=0.1, max_samples=10),
        lambda: plan_along_path(path, chain, dt_s=0.1, check=False, max_samples=10),
    ):
        with pytest.raises(InputError, match=r"^--dt: the motion lasts .* maximum of 10; use a"):
            make()


def test_the_one_constructor_puts_both_ends_at_rest_and_knows_the_modes(chain, segment_ends):
    q0, q1 = segment_ends
    states = tuple(np.ones((4, q0.size)) for _ in range(4))
    kw = dict(t_s=np.arange(4) * 0.1, waypoints_rad=np.vstack([q0, q1]), dt_s=0.1)
    kw |= dict(duration_s=0.3, segment_durations_s=[0.3], segment_start_s=[0.0])
    kw |= dict(independent_min_durations_s=[], rest_to_rest_duration_s=0.3, message="m")
    tr = trajectory_result(mode="along-path", states=states, **kw)
    np.testing.assert_array_equal(tr.q_rad[[0, -1]], [q0, q1])
    for series in (tr.qd_rad_s, tr.qdd_rad_s2):
        np.testing.assert_array_equal(series[[0, -1]], 0.0)
    np.testing.assert_array_equal(tr.qddd_rad_s3[-1], 0.0)
    assert tr.mode in MODES and tr.waypoint_velocities_rad_s.shape == (2, q0.size)
    with pytest.raises(ValueError, match="mode must be one of rest-to-rest, nonstop, along-path"):
        trajectory_result(mode="smooth", states=states, **kw)
