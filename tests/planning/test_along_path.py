"""A smooth joint path timed along itself (planning/along_path.py): exact path following, every
limit at dense times, rest at both ends, the certified timed check, the base attitude kept."""

import math
from pathlib import Path

import numpy as np
import pytest
from uneven import uneven_limits  # tests/planning is on sys.path

from smsrs_plan.model.kinematics import kinematics, pair_clearances_m
from smsrs_plan.planning.attitude.physics import base_poses, rotation_angle_deg
from smsrs_plan.planning.timing import along_path
from smsrs_plan.planning.timing.along_path import (
    SProfile,
    joint_state,
    path_bounds,
    piece_edges,
    plan_along_path,
)
from smsrs_plan.planning.timing.joint_path import HarmonicPath
from smsrs_plan.planning.timing.trajectory import plan_trajectory

DATA = Path(__file__).resolve().parents[1] / "data"


class BumpPath:
    """The straight segment plus a bump that lives only on ``|s − centre| < width``:
    ``q(s) = q0 + s Δq + c (1 − x²)⁵``, ``x = (s − centre) / width`` (C⁴: the bump's first four
    derivatives vanish at its ends, the fifth is bounded). Bounds from the polynomial's
    extrema, exactly, up to order 5."""

    max_derivative_order = 5

    def __init__(self, q0, q1, amplitude_rad, centre=0.5, width=0.08):
        self.q_start_rad, self.q_goal_rad = np.asarray(q0, float), np.asarray(q1, float)
        self.c, self.centre, self.width = np.asarray(amplitude_rad, float), centre, width
        self.poly = np.polynomial.Polynomial([1.0, 0.0, -1.0]) ** 5
        self.peaks = []
        for order in range(6):
            d = self.poly.deriv(order)
            x = np.r_[-1.0, 1.0, [r.real for r in d.deriv().roots() if abs(r.imag) < 1e-12]]
            x = x[np.abs(x) <= 1]
            self.peaks.append(float(np.abs(d(x)).max()))

    def __call__(self, s, order=0):
        s = np.atleast_1d(np.asarray(s, float))
        x = (s - self.centre) / self.width
        inside = np.abs(x) < 1
        bump = np.where(inside, self.poly.deriv(order)(x), 0.0) / self.width**order
        out = np.outer(bump, self.c)
        if order == 0:
            out += self.q_start_rad + np.outer(s, self.q_goal_rad - self.q_start_rad)
        elif order == 1:
            out += self.q_goal_rad - self.q_start_rad
        return out

    def derivative_bound(self, order):
        bound = self.peaks[order] / self.width**order * np.abs(self.c)
        if order == 0:
            return bound + np.maximum(np.abs(self.q_start_rad), np.abs(self.q_goal_rad))
        if order == 1:
            return bound + np.abs(self.q_goal_rad - self.q_start_rad)
        return bound


class QuinticSpline:
    """A clamped quintic B-spline on uniform knots (the family of planning/attitude.py): bounds
    from the control points of its derivative splines, orders 0 to 5 (the fifth is piecewise
    constant: it jumps at the knots)."""

    max_derivative_order = 5

    def __init__(self, P):
        from scipy.interpolate import BSpline

        interior = np.linspace(0.0, 1.0, len(P) - 4)[1:-1]
        knots = np.r_[np.zeros(6), interior, np.ones(6)]
        self.spline = BSpline(knots, np.asarray(P, float), 5)
        self.q_start_rad, self.q_goal_rad = np.asarray(P[0], float), np.asarray(P[-1], float)
        self.bounds = [np.abs(P).max(axis=0)] + [
            np.abs(self.spline.derivative(o).c).max(axis=0) for o in range(1, 6)
        ]
        greville = np.array([knots[i + 1 : i + 6].mean() for i in range(len(P))])
        self.greville = greville

    def __call__(self, s, order=0):
        return self.spline(np.clip(np.atleast_1d(np.asarray(s, float)), 0.0, 1.0), nu=order)

    def derivative_bound(self, order):
        return self.bounds[order]


def spline(chain, seed=8, amplitude_deg=5.0, n_control=12):
    q0, q1 = ends(chain, seed)
    g = QuinticSpline(np.zeros((n_control, chain.n_joints))).greville
    P = q0 + np.outer(g, q1 - q0)
    rng = np.random.default_rng([seed, 2])
    P[2:-2] += np.radians(amplitude_deg) * rng.standard_normal((n_control - 4, chain.n_joints))
    return QuinticSpline(P)


class OrderThree:
    """A path that gives derivatives and bounds up to order 3 only (the protocol's minimum)."""

    def __init__(self, path):
        self.path, self.q_start_rad, self.q_goal_rad = path, path.q_start_rad, path.q_goal_rad

    def __call__(self, s, order=0):
        assert order <= 3
        return self.path(s, order)

    def derivative_bound(self, order):
        assert order <= 3
        return self.path.derivative_bound(order)


def ends(chain, seed, span_deg=30.0):
    rng = np.random.default_rng(seed)
    q0 = np.radians(rng.uniform(-span_deg, span_deg, chain.n_joints))
    return q0, q0 + np.radians(rng.uniform(-span_deg, span_deg, chain.n_joints))


def harmonic(chain, seed, amplitude_deg, K=3):
    q0, q1 = ends(chain, seed)
    C = np.radians(amplitude_deg) * np.random.default_rng([seed, 1]).standard_normal(
        (K, chain.n_joints)
    )
    return HarmonicPath(q0, q1, C)


def bump(chain, seed=7, amplitude_deg=20.0):
    q0, q1 = ends(chain, seed)
    c = np.zeros(chain.n_joints)
    c[[2, 5, 14]] = np.radians([amplitude_deg, -amplitude_deg, amplitude_deg])
    return BumpPath(q0, q1, c)


PATHS = {
    "straight": lambda chain: harmonic(chain, 1, 0.0, K=0),
    "small harmonics": lambda chain: harmonic(chain, 2, 2.0),
    "large harmonics": lambda chain: harmonic(chain, 3, 15.0),
    "local bump": lambda chain: bump(chain),
    "quintic spline": lambda chain: spline(chain),
    "order three only": lambda chain: OrderThree(harmonic(chain, 4, 5.0, K=2)),
}


def dense_times(res, n=20001):
    """A dense grid, plus every phase switch of the profile of s and just before each."""
    prof = res.s_profile
    switch = prof._t
    t = np.r_[np.linspace(0.0, res.duration_s, n), switch, np.maximum(switch - 1e-9, 0.0)]
    return np.sort(t)


@pytest.fixture(scope="module")
def timed(chain):
    """Every test path on smsrs9 and on a chain with uneven limits, timed by both methods."""
    out = {}
    for limits, ch in (("even", chain), ("uneven", uneven_limits(chain))):
        for name, make in PATHS.items():
            for method in along_path.METHODS:
                out[limits, name, method] = (
                    ch,
                    make(chain),
                    plan_along_path(make(chain), ch, method=method, check=False),
                )
    return out


CASES = [(lim, name, m) for lim in ("even", "uneven") for name in PATHS for m in along_path.METHODS]


@pytest.mark.parametrize("limits,name,method", CASES)
def test_every_limit_holds_at_dense_times(timed, limits, name, method):
    ch, path, res = timed[limits, name, method]
    assert res.method == method  # "pieces" did not fall back
    t = dense_times(res)
    Q, V, A, J = joint_state(path, *res.s_profile(t))
    assert np.all(np.abs(V) <= ch.velocity_max_rad_s)
    assert np.all(np.abs(A) <= ch.acceleration_max_rad_s2)
    assert np.all(np.abs(J) <= ch.jerk_max_rad_s3)
    # and the samples, as written, with their finite differences
    for got, lim in (
        (res.qd_rad_s, ch.velocity_max_rad_s),
        (res.qdd_rad_s2, ch.acceleration_max_rad_s2),
        (res.qddd_rad_s3, ch.jerk_max_rad_s3),
    ):
        assert np.all(np.abs(got) <= lim)
    dt = np.diff(res.t_s)[:, None]
    assert np.all(np.abs(np.diff(res.q_rad, axis=0)) / dt <= ch.velocity_max_rad_s * (1 + 1e-9))
    assert np.all(
        np.abs(np.diff(res.qd_rad_s, axis=0)) / dt <= ch.acceleration_max_rad_s2 * (1 + 1e-9)
    )


@pytest.mark.parametrize("limits,name,method", CASES)
def test_the_motion_is_the_path_itself_at_rest_at_both_ends(timed, limits, name, method):
    ch, path, res = timed[limits, name, method]
    s = res.s
    assert s[0] == 0.0 and s[-1] == pytest.approx(1.0, abs=1e-12)
    assert np.all(np.diff(s) >= 0) and np.all(res.sd_1_s >= -1e-15)
    np.testing.assert_allclose(res.q_rad[1:-1], path(s[1:-1]), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(res.q_rad[0], path.q_start_rad)
    np.testing.assert_array_equal(res.q_rad[-1], path.q_goal_rad)
    for k in (0, -1):
        assert not res.qd_rad_s[k].any() and not res.qdd_rad_s2[k].any()
    assert not res.qddd_rad_s3[-1].any()
    assert res.duration_s <= res.t_s[-1] < res.duration_s + res.dt_s
    np.testing.assert_allclose(res.t_s, np.arange(res.t_s.size) * res.dt_s, rtol=0, atol=1e-12)
    assert res.mode == "along-path" and res.segment_durations_s == [res.duration_s]
    assert res.within_joint_limits


@pytest.mark.parametrize("name", ["large harmonics", "local bump"])
def test_rates_are_the_derivatives_of_the_motion(timed, name):
    """The chain-rule rates against central differences of the motion on a fine grid."""
    _, path, res = timed["even", name, "pieces"]
    h = 1e-4
    t = np.linspace(0.5, res.duration_s - 0.5, 301)
    t = t[np.min(np.abs(t[:, None] - res.s_profile._t[None, :]), axis=1) > 3 * h]  # no switch
    q = [joint_state(path, *res.s_profile(t + k * h))[0] for k in (-2, -1, 0, 1, 2)]
    _, V, A, J = joint_state(path, *res.s_profile(t))
    np.testing.assert_allclose((q[3] - q[1]) / (2 * h), V, atol=1e-8)
    np.testing.assert_allclose((q[3] - 2 * q[2] + q[1]) / h**2, A, atol=1e-5)
    np.testing.assert_allclose((q[4] - 2 * q[3] + 2 * q[1] - q[0]) / (2 * h**3), J, atol=2e-2)


def test_straight_path_is_the_phase_synchronised_motion(timed, single_joint_duration):
    """On a straight path, method "global" is the time-optimal straight motion: ruckig's
    phase-synchronised one where every joint has the same limits (smsrs9), never faster than
    the slowest joint alone; "pieces" comes within 2 % of it."""
    for limits in ("even", "uneven"):
        ch, path, res = timed[limits, "straight", "global"]
        d = path.q_goal_rad - path.q_start_rad
        sigma = (res.q_rad - path.q_start_rad) @ d / (d @ d)
        np.testing.assert_allclose(res.q_rad, path.q_start_rad + np.outer(sigma, d), atol=1e-14)
        alone = max(
            single_joint_duration(
                path.q_start_rad[k],
                path.q_goal_rad[k],
                ch.velocity_max_rad_s[k],
                ch.acceleration_max_rad_s2[k],
                ch.jerk_max_rad_s3[k],
            )
            for k in range(ch.n_joints)
        )
        assert res.duration_s >= alone * (1 - 1e-6)
        rest = plan_trajectory(np.vstack([path.q_start_rad, path.q_goal_rad]), ch)
        assert res.rest_to_rest_duration_s == rest.duration_s
        if limits == "even":  # one limit for every joint: the two are the same motion
            assert res.duration_s == pytest.approx(rest.duration_s, rel=1e-6)
            np.testing.assert_allclose(res.q_rad, rest.q_rad[: res.t_s.size], atol=1e-7)
        pieces = timed[limits, "straight", "pieces"][2]
        assert res.duration_s * (1 - 1e-9) <= pieces.duration_s <= 1.02 * res.duration_s


def test_pieces_beat_one_global_bound_where_the_path_curves_locally(timed):
    for limits in ("even", "uneven"):
        glob = timed[limits, "local bump", "global"][2]
        pieces = timed[limits, "local bump", "pieces"][2]
        assert pieces.duration_s < 0.8 * glob.duration_s
        # the bump is slow, the straight parts around it are not
        slow = [p for p in pieces.pieces if 0.42 < p["s_from"] < 0.58]
        fast = [p for p in pieces.pieces if p["s_to"] < 0.3]
        assert max(p["speed_cap_1_s"] for p in slow) < min(p["speed_cap_1_s"] for p in fast)


def test_pieces_report_their_boxes_and_what_binds(timed, chain):
    ch, path, res = timed["even", "large harmonics", "pieces"]
    assert along_path.PIECES // 2 < len(res.pieces) <= along_path.PIECES
    assert res.pieces[0]["s_from"] == 0.0 and res.pieces[-1]["s_to"] == 1.0
    assert sum(p["duration_s"] for p in res.pieces) == pytest.approx(res.duration_s)
    for p in res.pieces:
        assert p["binding"] in ("velocity", "acceleration", "jerk")
        assert p["binding_joint"] in chain.joint_names
        assert all(0 <= v <= 1 for v in p["share"].values())
    # the motion uses what it is given: some piece comes within 1 % of each kind of limit
    for kind in ("velocity", "acceleration", "jerk"):
        assert max(p["share"][kind] for p in res.pieces) > 0.99


def test_bounds_hold_on_every_piece(chain):
    for path in (harmonic(chain, 3, 15.0), bump(chain), spline(chain)):
        edges = piece_edges(path, chain, 16)
        b = path_bounds(path, edges)
        for i in range(16):
            s = np.linspace(edges[i], edges[i + 1], 2001)
            for order, bound in ((1, b.d1_rad), (2, b.d2_rad), (3, b.d3_rad)):
                assert np.all(np.abs(path(s, order)) <= bound[i])
        s = np.linspace(0, 1, 20001)
        assert np.all(path(s) >= b.q_min_rad - 1e-12) and np.all(path(s) <= b.q_max_rad + 1e-12)
    # with the protocol's three orders only, the bound of q''' is the path's own over [0, 1]
    path = OrderThree(harmonic(chain, 4, 5.0, K=2))
    b = path_bounds(path, piece_edges(path, chain, 8))
    assert b.top_order == 3 and np.all(b.d3_rad == path.derivative_bound(3))
    # far from the bump, the bounds see the straight segment, not the bump
    path = bump(chain)
    b = path_bounds(path, np.linspace(0.0, 1.0, 11))
    dq = np.abs(path.q_goal_rad - path.q_start_rad)
    for i in (0, 1, 2, 7, 8, 9):  # a thousandth of the bump's own bounds, or less
        np.testing.assert_allclose(b.d1_rad[i], dq, atol=1e-6)
        assert b.d2_rad[i].max() < 1e-3 * b.d2_rad.max()
        assert b.d3_rad[i].max() < 1e-3 * b.d3_rad.max()


def test_braking_distance_in_closed_form_is_ruckigs():
    rng = np.random.default_rng(0)
    for _ in range(50):
        u, L = rng.uniform(0, 0.05), rng.uniform(0.001, 0.2)
        box = (1.0, rng.uniform(0.001, 0.03), rng.uniform(0.005, 0.1))
        w = along_path._braking_start_speed(u, L, box[1], box[2])
        assert along_path._s_segment(0, w * (1 - 1e-6), 0, L, u, 0, box) is not None
        # (ruckig may brake a little below u and speed up again: a hair more is possible)
        assert along_path._s_segment(0, w * (1 + 1e-2), 0, L, u, 0, box) is None


def test_s_profile_is_ruckigs_own():
    """Parts of ruckig trajectories played one after the other, against ruckig's at_time."""
    box = (0.05, 0.01, 0.02)
    first = along_path._s_segment(0.0, 0.0, 0.0, 0.6, 0.03, 0.0, box)
    t_cut = first.get_first_time_at_position(0, 0.4)
    _, (w,), (a,) = first.at_time(t_cut)
    second = along_path._s_segment(0.4, w, a, 1.0, 0.0, 0.0, box)
    prof = SProfile([(first, 0.0, t_cut), (second, 0.0, second.duration)])
    assert prof.duration_s == pytest.approx(t_cut + second.duration)
    t = np.linspace(0.0, prof.duration_s, 1001)
    s, sd, sdd, sddd = prof(t)
    for k, tk in enumerate(t):
        tr, tau = (first, tk) if tk < t_cut else (second, tk - t_cut)
        p, v, acc = tr.at_time(tau)
        assert (s[k], sd[k], sdd[k]) == pytest.approx((p[0], v[0], acc[0]), abs=1e-12)
    assert np.all(np.abs(sddd) <= box[2] * (1 + 1e-12)) and np.all(
        np.abs(sdd) <= box[1] * (1 + 1e-12)
    )
    assert prof(prof.duration_s + 1.0)[0][0] == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(prof.segment_start_s, [0.0, t_cut])


def test_pieces_join_smoothly_at_their_edges(timed):
    _, _, res = timed["even", "large harmonics", "pieces"]
    prof: SProfile = res.s_profile
    starts = np.asarray(prof.segment_start_s)
    s_at = prof(starts)[0]
    np.testing.assert_allclose(s_at, res.path_bounds.edges_s[:-1], atol=1e-12)
    before, after = prof(starts[1:] - 1e-9), prof(starts[1:])
    for k, tol in ((0, 1e-9), (1, 1e-9), (2, 1e-8)):  # s, ṡ, s̈ are continuous
        np.testing.assert_allclose(before[k], after[k], atol=tol)


def test_same_arguments_same_trajectory(chain):
    path = bump(chain)
    a, b = (plan_along_path(path, chain, check=False) for _ in range(2))
    for key in ("t_s", "q_rad", "qd_rad_s", "qdd_rad_s2", "qddd_rad_s3", "s"):
        np.testing.assert_array_equal(a[key], b[key])


def test_a_path_that_does_not_move(chain):
    q = np.radians(np.full(chain.n_joints, 10.0))
    res = plan_along_path(HarmonicPath(q, q, np.zeros((0, chain.n_joints))), chain, check=False)
    assert res.duration_s == 0.0 and res.t_s.tolist() == [0.0]
    np.testing.assert_array_equal(res.q_rad, [q])


def test_bad_arguments(chain):
    path = harmonic(chain, 2, 2.0)
    with pytest.raises(ValueError, match="dt_s"):
        plan_along_path(path, chain, dt_s=0.0)
    with pytest.raises(ValueError, match="method"):
        plan_along_path(path, chain, method="fast")
    short = HarmonicPath(np.zeros(3), np.ones(3), np.zeros((0, 3)))
    with pytest.raises(ValueError, match="24 joints"):
        plan_along_path(short, chain)


def test_timed_check_certifies_a_clear_path_and_finds_a_collision(chain):
    rng = np.random.default_rng(2)
    q0 = np.radians(rng.uniform(-20, 20, chain.n_joints))
    q1 = q0 + np.radians(rng.uniform(-10, 10, chain.n_joints))
    path = HarmonicPath(q0, q1, np.radians(3.0) * rng.standard_normal((2, chain.n_joints)))
    res = plan_along_path(path, chain, clearance_margin_m=0.005)
    chk = res.timed_check
    assert chk.success and chk.clearance_margin_m == 0.005
    Q, _, _, _ = joint_state(path, *res.s_profile(np.linspace(0, res.duration_s, 2001)))
    dense = pair_clearances_m(chain, Q)[:, kinematics(chain).counted_pairs].min()
    assert chk.clearance_lower_bound_m <= dense + 1e-12 and chk.min_clearance_m >= dense - 1e-3

    from smsrs_plan.model.cases import load_state

    a, b = (load_state(DATA / f"crossing_{x}.toml", chain) for x in ("start", "goal"))
    res = plan_along_path(HarmonicPath(a, b, np.zeros((0, chain.n_joints))), chain)
    assert res.timed_check.collision and not res.timed_check.success


def test_base_attitude_on_the_samples_is_the_paths(chain):
    """The base attitude integrated along the executed samples (cubic Hermite between them)
    against a fine integration along the path itself: well under 0.01° at dt = 0.1 s."""
    q0, q1 = ends(chain, 3)
    rng = np.random.default_rng(4)
    path = HarmonicPath(q0, q1, np.radians(15.0) * rng.standard_normal((3, chain.n_joints)))
    res = plan_along_path(path, chain, dt_s=0.1, check=False)
    fine = base_poses(chain, path(np.linspace(0.0, 1.0, 8001)))
    executed = base_poses(chain, res.q_rad, qd_rad_s=res.qd_rad_s, t_s=res.t_s)
    turn = rotation_angle_deg(fine.R[-1])
    assert turn > 10.0  # the path turns the base: the comparison means something
    assert rotation_angle_deg(fine.R[-1].T @ executed.R[-1]) < 1e-3
    assert math.isfinite(res.duration_s)
