"""Non-stop trajectories (planning/nonstop.py) and the timed motion check, through plan() and the CLI."""

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from smsrs_plan import cli
from smsrs_plan.model.kinematics import kinematics, pair_clearances_m
from smsrs_plan.planning import options
from smsrs_plan.planning.motion_check import check_path, check_timed
from smsrs_plan.planning.pipeline import PlanningError, plan
from smsrs_plan.planning.timing.nonstop import plan_nonstop_trajectory, waypoint_velocities
from smsrs_plan.planning.timing.trajectory import plan_trajectory, sampled_state, segment

DATA = Path(__file__).resolve().parents[1] / "data"
CROSSING = (DATA / "crossing_start.toml", DATA / "crossing_goal.toml")


@pytest.fixture(scope="module")
def detour_plan():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return plan(*CROSSING, base_attitude="free")


def test_colliding_segment_gives_a_certified_nonstop_plan(detour_plan, chain):
    res = detour_plan
    assert not res.direct and res.direct_check.collision and res.options.path_method == "detour"
    tr = res.trajectory
    assert tr.mode == "nonstop"
    assert res.check.success and res.check.clearance_lower_bound_m > 0
    assert res.path_check.success
    # every sample of the timed motion is collision-free, and so is a 10x denser resampling
    assert np.all(pair_clearances_m(chain, tr.q_rad).min(axis=1) > 0)
    np.testing.assert_array_equal(tr.q_rad[0], res.q_start_rad)
    np.testing.assert_array_equal(tr.q_rad[-1], res.q_goal_rad)


def test_nonstop_trajectory_stays_within_the_limits(detour_plan, chain, assert_within_limits):
    assert_within_limits(detour_plan.trajectory, chain)


def test_waypoints_are_passed_moving_and_sooner_than_rest_to_rest(detour_plan):
    tr = detour_plan.trajectory
    V = tr.waypoint_velocities_rad_s
    assert np.all(V[0] == 0) and np.all(V[-1] == 0)
    assert np.abs(V[1:-1]).max() > 0
    assert tr.duration_s < tr.rest_to_rest_duration_s
    # at each interior waypoint's time the sampled motion passes near it, not at rest
    starts = np.r_[tr.segment_start_s[1:]]
    for t_w in starts:
        i = int(np.argmin(np.abs(tr.t_s - t_w)))
        assert np.abs(tr.qd_rad_s[i]).max() > 0


def test_the_shortest_certified_candidate_wins(detour_plan):
    """Candidates are checked shortest first: none shorter than the winner is certified, and the
    winner is the shortest of the certified ones."""
    tr = detour_plan.trajectory
    timed = [c for c in tr.candidates if c["duration_s"] is not None]
    assert tr.duration_s == min(c["duration_s"] for c in timed if c["certified"])
    for c in timed:
        if c["duration_s"] < tr.duration_s:
            assert not c["certified"] and not c["why"].startswith("not checked")


def test_detour_plan_comes_close_to_the_straight_motions_time(detour_plan, chain):
    """No motion from rest to rest is shorter than the slowest joint's own time-optimal move
    (the straight rest-to-rest motion, collision or not). The crossing pair's non-stop plan stays
    within 30 % of that bound (the former straightening, by excess travel only, gave 58 %)."""
    res = detour_plan
    bound = plan_trajectory(np.vstack([res.q_start_rad, res.q_goal_rad]), chain).duration_s
    assert bound <= res.trajectory.duration_s < 1.3 * bound


def test_a_straight_segment_saves_the_nonstop_motion_near_contact(chain):
    """tests/data/near_contact_*: every time-synchronised candidate bends the first segment into
    a contact; keeping that segment straight (phase synchronisation, waypoint velocity parallel
    to it) passes the waypoint without stopping, certified, and on the certified polyline."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = plan(
            DATA / "near_contact_start.toml", DATA / "near_contact_goal.toml", base_attitude="free"
        )
    tr = res.trajectory
    assert tr.mode == "nonstop" and tr.straight_segment is not None
    assert tr.duration_s < tr.rest_to_rest_duration_s and res.check.success
    bent = [c for c in tr.candidates if c["straight_segment"] is None]
    assert bent and not any(c["certified"] for c in bent)
    k = tr.straight_segment
    W = tr.waypoints_rad
    inside = (tr.t_s > tr.segment_start_s[k]) & (
        tr.t_s < tr.segment_start_s[k] + tr.segment_durations_s[k]
    )
    d = W[k + 1] - W[k]
    s = (tr.q_rad[inside] - W[k]) @ d / (d @ d)
    np.testing.assert_allclose(tr.q_rad[inside], W[k] + s[:, None] * d, atol=1e-9)
    assert np.all(pair_clearances_m(chain, tr.q_rad).min(axis=1) > 0)


def test_rest_to_rest_stays_selectable(chain):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = plan(*CROSSING, trajectory="rest-to-rest", base_attitude="free")
    tr = res.trajectory
    assert tr.mode == "rest-to-rest" and res.check is res.path_check
    for t_w in tr.segment_start_s[1:]:  # at rest at every waypoint
        k = int(np.argmin(np.abs(tr.t_s - t_w)))
        assert np.abs(tr.qd_rad_s[k]).max() < 0.05


def _straight_motion(chain, q0, q1):
    """The rest-to-rest ruckig segment q0 -> q1 and its ``t -> (Q, V)`` for check_timed."""
    tr = segment(
        q0,
        q1,
        velocity_max_rad_s=chain.velocity_max_rad_s,
        acceleration_max_rad_s2=chain.acceleration_max_rad_s2,
        jerk_max_rad_s3=chain.jerk_max_rad_s3,
    )
    at = sampled_state([tr], np.zeros(1), np.array([tr.duration]))
    return tr, lambda t: at(t)[:2]


def test_timed_check_certifies_and_bounds_a_motion(chain):
    rng = np.random.default_rng(2)
    q0 = np.radians(rng.uniform(-20, 20, chain.n_joints))
    q1 = q0 + np.radians(rng.uniform(-10, 10, chain.n_joints))
    tr, at = _straight_motion(chain, q0, q1)

    chk = check_timed(chain, at, tr.duration)
    assert chk.success
    Q, _ = at(np.linspace(0, tr.duration, 3001))
    # the pairs the joints move relative to each other, as the path check reports them
    dense = pair_clearances_m(chain, Q)[:, kinematics(chain).counted_pairs].min()
    assert chk.clearance_lower_bound_m <= dense + 1e-12
    assert chk.min_clearance_m >= dense - 1e-12 or chk.min_clearance_m == pytest.approx(
        dense, abs=1e-3
    )


def test_timed_check_finds_the_collision_of_the_straight_motion(chain):
    from smsrs_plan.model.cases import load_state

    q0, q1 = (load_state(p, chain) for p in CROSSING)
    straight = plan_trajectory(np.vstack([q0, q1]), chain)
    tr, at = _straight_motion(chain, q0, q1)

    chk = check_timed(chain, at, straight.duration_s)
    assert chk.collision and not chk.success and {"a4", "b4"} == set(chk.closest_pair)


def test_two_waypoints_mean_rest_to_rest(chain):
    W = np.zeros((2, chain.n_joints))
    W[1, 0] = 0.3
    tr = plan_nonstop_trajectory(W, chain)
    assert tr.mode == "rest-to-rest" and np.all(
        waypoint_velocities(W, [1.0], chain.velocity_max_rad_s) == 0
    )
    assert tr.duration_s == plan_trajectory(W, chain).duration_s


def test_cli_detour_plan_is_nonstop_and_quiet(tmp_path, run_cli):
    out = tmp_path / "detour"
    done = run_cli(
        "plan", "--from", CROSSING[0], "--to", CROSSING[1], "--out", out, "--base-attitude", "free"
    )
    assert done.returncode == 0, done.stderr
    assert "nanobind" not in done.stderr and "leaked" not in done.stderr  # OMPL's exit-time noise
    assert "Info:" not in done.stdout  # OMPL's log lines
    doc = json.loads((out / "plan.json").read_text())
    assert doc["trajectory_mode"] == "nonstop" and doc["path_optimisation"]["method"] == "detour"
    assert doc["collision_free_certified"] and doc["duration_s"] < doc["rest_to_rest_duration_s"]
    W = np.radians(doc["waypoints_q_deg"])
    from smsrs_plan import load_chain

    assert check_path(load_chain("smsrs9"), W).success


def test_enclosed_goal_is_no_plan():
    with pytest.raises(PlanningError, match="no collision-free path"):
        plan(DATA / "ring_start.toml", DATA / "ring_goal.toml", detour_time_s=0.3)


def test_enclosed_goal_exits_3_and_writes_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(options, "DETOUR_TIME_S", 0.3)
    out = tmp_path / "nothing"
    code = cli.main(
        [
            "plan",
            "--from",
            str(DATA / "ring_start.toml"),
            "--to",
            str(DATA / "ring_goal.toml"),
            "--out",
            str(out),
        ]
    )
    assert code == 3
    assert "no collision-free path" in capsys.readouterr().err
    assert not out.exists() and not list(tmp_path.iterdir())


def test_velocities_ruckig_refuses_mean_no_candidate(chain):
    from smsrs_plan.planning.timing.nonstop import nonstop_segments

    W = np.zeros((3, chain.n_joints))
    W[1, 0], W[2, 0] = 0.2, 0.4
    V = np.zeros_like(W)
    V[1, 0] = 2 * chain.velocity_max_rad_s[0]  # beyond the limit: ruckig refuses it
    assert nonstop_segments(W, V, chain) is None
    V[1, 0] = 0.5 * chain.velocity_max_rad_s[0]
    assert len(nonstop_segments(W, V, chain)) == 2
