"""The smooth base-attitude path (planning/attitude/): the path family, and keep/target paths
checked independently of the method (the end attitude integrated again by base_poses, the
motion certified again, the joint limits over the whole path).

The nine- and thirteen-module runs use the CasADi VM (the test session has its own empty compile
cache), a few seconds to a minute each; benchmarks/free_floating.py has the timings.
"""

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from small_chain import write_one_joint_pair

from smsrs_plan import load_chain
from smsrs_plan.model.kinematics import kinematics, pair_clearances_m
from smsrs_plan.planning.attitude.physics import base_poses, rotation_angle_deg
from smsrs_plan.planning.attitude.smooth import certify_spline, smooth_attitude_path
from smsrs_plan.planning.attitude.spline import SplinePath, fitted_spline, straight_spline
from smsrs_plan.planning.motion_check import check_segment
from smsrs_plan.planning.pipeline import plan

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from free_floating import large_turn_pairs, random_states, repeated_chain  # noqa: E402


def _independent_end(chain, path, samples=2049):
    """The end attitude along ``path``, integrated by base_poses on dense samples."""
    s = np.linspace(0.0, 1.0, samples)
    return base_poses(chain, path(s), qd_rad_s=path(s, 1), t_s=s, substeps=2).R[-1]


def _assert_good(chain, res, change, margin_m=0.005):
    assert res.success, res.message
    path = res.path
    np.testing.assert_array_equal(path(np.array([0.0]))[0], path.q_start_rad)
    assert rotation_angle_deg(np.asarray(change).T @ _independent_end(chain, path)) <= 1e-3
    again = certify_spline(chain, path, clearance_margin_m=margin_m)
    assert again.success, again.message
    lo, hi = path.range_rad()  # the whole path lies in the box of its control points
    assert np.all(lo >= chain.q_min_rad) and np.all(hi <= chain.q_max_rad)
    Q = path(np.linspace(0.0, 1.0, 4001))
    assert np.all(Q >= chain.q_min_rad) and np.all(Q <= chain.q_max_rad)
    assert pair_clearances_m(chain, Q)[:, kinematics(chain).moving].min() >= margin_m


# ---- the path family --------------------------------------------------------------------------


def test_spline_path_derivatives_and_bounds():
    rng = np.random.default_rng(3)
    P = rng.uniform(-1, 1, (9, 4))
    path = SplinePath(P)
    s = np.linspace(0.0, 1.0, 20001)
    h = s[1] - s[0]
    np.testing.assert_allclose(path(np.array([0.0, 1.0])), P[[0, -1]], atol=1e-15)
    for order in range(4):  # each derivative is the finite difference of the one before
        fd = np.gradient(path(s, order), h, axis=0)[2:-2]
        exact = path(s, order + 1)[2:-2]
        assert np.abs(fd - exact).max() <= 1e-4 * np.abs(exact).max()  # kinks of q(5) at knots
    for order in range(6):
        sampled = np.abs(path(s, order)).max(axis=0)
        assert np.all(sampled <= path.derivative_bound(order) * (1 + 1e-12) + 1e-12)
    assert np.allclose(path(s, 6), 0.0) and np.allclose(path.derivative_bound(6), 0.0)
    lo, hi = path.range_rad()
    assert np.all(path(s) >= lo - 1e-12) and np.all(path(s) <= hi + 1e-12)


def test_straight_spline_is_the_segment_and_a_fit_keeps_the_ends():
    q0, q1 = np.array([0.1, -0.4, 0.3]), np.array([-0.5, 0.2, 0.9])
    s = np.linspace(0.0, 1.0, 101)
    path = straight_spline(q0, q1, 10)
    np.testing.assert_allclose(path(s), q0 + np.outer(s, q1 - q0), atol=1e-14)
    np.testing.assert_allclose(path.derivative_bound(1), np.abs(q1 - q0), rtol=1e-12)
    W = np.array([q0, [0.4, 0.4, 0.4], q1])
    fit = fitted_spline(W, np.ones(3), 14)
    np.testing.assert_allclose(fit(np.array([0.0, 1.0])), W[[0, -1]], atol=1e-14)
    corner = fit(np.linspace(0, 1, 2001))
    assert np.min(np.linalg.norm(corner - W[1], axis=1)) < 0.1  # it passes near the corner


# ---- keep and target on smsrs9 ----------------------------------------------------------------


@pytest.fixture(scope="module")
def chain9():
    return load_chain("smsrs9")


def test_keep_random_13_met_certified_within_limits(chain9):
    """The benchmark's random pair 13 (free turn 129.8 deg), which today's method fails."""
    states = random_states(chain9, 26, 0)
    q0, q1 = states[24], states[25]
    s = np.linspace(0.0, 1.0, 401)[:, None]
    assert rotation_angle_deg(base_poses(chain9, q0 + s * (q1 - q0)).R[-1]) > 120
    res = smooth_attitude_path(chain9, q0, q1, attitude_change=np.eye(3))
    _assert_good(chain9, res, np.eye(3))


def test_keep_a_pair_turning_more_than_150_deg(chain9):
    ((q0, q1),) = large_turn_pairs(chain9, 1, 0)
    s = np.linspace(0.0, 1.0, 401)[:, None]
    assert rotation_angle_deg(base_poses(chain9, q0 + s * (q1 - q0)).R[-1]) > 150
    res = smooth_attitude_path(chain9, q0, q1, attitude_change=np.eye(3))
    _assert_good(chain9, res, np.eye(3))


def test_target_a_given_turn(chain9):
    """Any attitude change, not only the identity: 40 deg about an axis of the base frame."""
    states = random_states(chain9, 4, 1)
    change = np.array(
        [[1, 0, 0], [0, math.cos(0.7), -math.sin(0.7)], [0, math.sin(0.7), math.cos(0.7)]]
    )
    res = smooth_attitude_path(chain9, states[0], states[1], attitude_change=change)
    _assert_good(chain9, res, change)


# ---- the pipeline: start-attitude independence, the timed motion -----------------------------


def _state(folder: Path, name: str, q_deg, base_T=None) -> Path:
    text = f'chain = "smsrs9"\nq_deg = {list(map(float, q_deg))}\n'
    if base_T is not None:
        text += "base_T_inertial_m = " + json.dumps(np.asarray(base_T).tolist()) + "\n"
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


def test_keep_does_not_depend_on_where_the_base_starts(tmp_path, chain9):
    """Issue 20: keeping an attitude is the same problem whatever the start attitude, so the
    same path and timing result, and both end at their own start attitude."""
    states = random_states(chain9, 2, 5)
    q0, q1 = np.degrees(states[0]), np.degrees(states[1])
    a, b = 2.0, -1.1  # a base turned far from the identity, and moved
    Rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    Rx = np.array([[1, 0, 0], [0, math.cos(b), -math.sin(b)], [0, math.sin(b), math.cos(b)]])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = Rz @ Rx, [3.0, -2.0, 1.0]
    goal = _state(tmp_path, "goal", q1)
    plain = plan(_state(tmp_path, "s0", q0), goal, base_attitude="keep")
    turned = plan(_state(tmp_path, "s1", q0, T), goal, base_attitude="keep")
    for res, R0 in ((plain, np.eye(3)), (turned, T[:3, :3])):
        assert res.success
        tr = res.trajectory
        assert tr.mode == "along-path" and res.check.success
        again = base_poses(chain9, tr.q_rad, qd_rad_s=tr.qd_rad_s, t_s=tr.t_s, substeps=8, R0=R0)
        assert rotation_angle_deg(R0.T @ again.R[-1]) <= 0.01
        inside = tr.s > 0, tr.s < 1
        assert tr.sd_1_s[inside[0] & inside[1]].min() > 0  # it does not stop on the way
    np.testing.assert_array_equal(plain.trajectory.q_rad, turned.trajectory.q_rad)
    np.testing.assert_array_equal(
        plain.free_floating.attitude_path.path.control_points_rad,
        turned.free_floating.attitude_path.path.control_points_rad,
    )


# ---- a larger satellite -----------------------------------------------------------------------


def test_keep_on_a_13_module_chain(tmp_path):
    chain = load_chain(repeated_chain(tmp_path, 13))
    assert len(chain.modules) == 13 and chain.n_joints == 36
    states = random_states(chain, 20, 0, amplitude_deg=30.0)
    q0, q1 = next(
        (a, b)
        for a, b in zip(states[::2], states[1::2])
        if check_segment(chain, a, b, clearance_margin_m=0.005).success
    )
    res = smooth_attitude_path(chain, q0, q1, attitude_change=np.eye(3))
    _assert_good(chain, res, np.eye(3))


def test_hold_on_a_13_module_chain_with_its_fewer_control_points(tmp_path):
    """36 joints: hold's path has control_points(36) = 7 control points (10 on smsrs9), and it
    still holds the band, certified, and is certified collision-free again here."""
    from smsrs_plan.planning.attitude.hold import control_points, hold_attitude_path

    chain = load_chain(repeated_chain(tmp_path, 13))
    assert control_points(chain.n_joints) == 7 and control_points(24) == 10
    q0, q1 = random_states(chain, 2, 0)
    band = math.radians(1.0)
    res = hold_attitude_path(chain, q0, q1, band_rad=band)
    assert res.success, res.message
    assert res.path.control_points_rad.shape == (7, 36)
    assert res.band.bound_rad <= band and res.attitude_error_deg <= 1e-3
    assert certify_spline(chain, res.path, clearance_margin_m=0.005).success


# ---- target: a task that fixes no attitude (issue 20) ---------------------------------------


def test_target_on_modules_in_a_line_is_refused_in_one_line(chain9, load_quiet):
    """The bundled ``contact`` case is a position task on a1 and b1: any turn about the line
    through them fits as well as another, so target is ill-posed (the fit used to jump 90 deg
    for 1e-9 deg of one joint)."""
    from smsrs_plan.model.files import InputError
    from smsrs_plan.planning.attitude.physics import target_attitude

    case = load_quiet("contact")
    q = np.random.default_rng(2).uniform(chain9.q_min_rad, chain9.q_max_rad) * 0.5
    with pytest.raises(InputError) as err:
        target_attitude(chain9, case, q)
    message = str(err.value)
    assert "\n" not in message and "a1, b1" in message and "keep or free" in message


def test_target_of_three_positions_is_continuous(chain9):
    """Three task modules not in a line fix the attitude: a tiny change of the configuration
    gives a tiny change of the target attitude."""
    import warnings

    from smsrs_plan.model.cases import make_case
    from smsrs_plan.model.kinematics import module_poses
    from smsrs_plan.planning.attitude.physics import target_attitude

    q = np.random.default_rng(4).uniform(chain9.q_min_rad, chain9.q_max_rad) * 0.5
    T = module_poses(chain9, q)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        case = make_case({n: T[chain9.module_index(n)] for n in ("a2", "a4", "b3")}, "position")
    R, _ = target_attitude(chain9, case, q)
    for k in range(chain9.n_joints):
        dq = np.zeros(chain9.n_joints)
        dq[k] = math.radians(1e-9)
        R2, _ = target_attitude(chain9, case, q + dq)
        assert rotation_angle_deg(R.T @ R2) < 1e-6


def test_keep_that_cannot_be_met_says_why_in_one_line(tmp_path):
    """One joint in all: the base's turn is a function of that joint (the path does not
    matter), so no path from 0 to 40 deg keeps the attitude; the error says so in one line,
    with the residual and the hint."""
    from smsrs_plan.planning.pipeline import PlanningError

    start, goal = write_one_joint_pair(tmp_path)
    with pytest.raises(PlanningError) as err:
        plan(start, goal, base_attitude="keep")
    message = str(err.value)
    assert "\n" not in message and "deg short of the goal attitude" in message
    assert message.endswith("--base-attitude free plans without it")
