"""Free-floating planning: the report, --base-attitude keep/target, and their errors.

Small chains (three or two modules) keep the path optimisation quick; the nine-module runs
are in benchmarks/free_floating.py.
"""

import csv
import json
import math
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from smsrs_plan import load_chain
from smsrs_plan.model.cases import make_case
from smsrs_plan.model.kinematics import module_poses
from smsrs_plan.planning.attitude.physics import base_poses, rotation_angle_deg, target_attitude
from smsrs_plan.planning.attitude.smooth import certify_spline
from smsrs_plan.planning.pipeline import PlanningError, plan

ROW = (
    "alpha_deg = 90.0\na_m = 0.0\nd_m = {d}\ntheta_offset_deg = 90.0\nq_min_deg = -90.0\n"
    "q_max_deg = 90.0\nvelocity_max_deg_s = 10.0\nacceleration_max_deg_s2 = 5.0\n"
    "jerk_max_deg_s3 = 10.0\n"
)
FIXED = "fixed = true\nalpha_deg = 180.0\na_m = 0.0\nd_m = {d}\ntheta_deg = 0.0\n"


def _module(name, side, link, extra=""):
    return (
        f'[[modules]]\nname = "{name}"\nside = "{side}"\nlink = {link}\n'
        f"radius_m = 0.3464101615137755\n{extra}\n"
    )


def _write_chain(folder, *, joints_b=3, a_extra=""):
    """base + a1 (one assembly of three joints) + b1 (Jv and ``joints_b`` joints, or a fixed arm)."""
    text = 'name = "small"\n\n' + _module("base", "base", 0) + _module("a1", "a", 3, a_extra)
    text += _module("b1", "b", 1 + joints_b if joints_b else 1)
    for d in (0.0, 0.0, 0.8):
        text += "[[side_a]]\n" + ROW.format(d=d) + "\n"
    text += "[[side_b]]\n" + FIXED.format(d=0.0 if joints_b else 0.8) + "\n"
    for d in (0.0, 0.0, 0.8)[:joints_b]:
        text += "[[side_b]]\n" + ROW.format(d=d) + "\n"
    path = folder / "small.toml"
    path.write_text(text)
    return path


def _write_state(folder, name, q_deg):
    path = folder / f"{name}.toml"
    path.write_text(f'chain = "small.toml"\nq_deg = {list(q_deg)}\n')
    return path


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    folder = tmp_path_factory.mktemp("small")
    _write_chain(folder)
    return (
        folder,
        _write_state(folder, "start", [0] * 6),
        _write_state(folder, "goal", [30, -20, 10, 0, 25, 0]),
    )


@pytest.fixture(scope="module")
def kept(small):
    _, start, goal = small
    return plan(start, goal, base_attitude="keep")


def test_free_reports_the_base_motion(small):
    _, start, goal = small
    res = plan(start, goal, base_attitude="free")
    ff = res.free_floating
    assert rotation_angle_deg(ff.R_final) > 1.0  # the base turns
    assert ff.poses.com_drift_m < 1e-5  # and the centre of mass stays
    assert ff.integration_error_deg < 1e-3
    assert ff.hold_momentum_N_m_s.max() > 0 and ff.base_rate_rad_s[0] == 0.0


def test_keep_ends_at_the_start_attitude_certified(kept, chain):
    tr = kept.trajectory
    again = base_poses(kept.chain, tr.q_rad, qd_rad_s=tr.qd_rad_s, t_s=tr.t_s, substeps=16)
    assert rotation_angle_deg(again.R[-1]) <= 0.01
    assert rotation_angle_deg(kept.free_floating.R_final) <= 0.01
    assert kept.free_floating.free_reference["base_attitude_change_deg"] > 1.0
    assert kept.check.success and kept.trajectory.mode == "along-path"
    ap = kept.free_floating.attitude_path  # the smooth path, certified again with s as time
    assert certify_spline(kept.chain, ap.path, clearance_margin_m=0.005).success
    np.testing.assert_allclose(kept.waypoints_rad[0], kept.q_start_rad)
    np.testing.assert_allclose(kept.waypoints_rad[-1], kept.q_goal_rad)
    assert np.all(kept.chain.within_limits(tr.q_rad))


def test_plan_files_carry_the_free_floating_motion(small, run_cli, tmp_path):
    _, start, goal = small
    out = tmp_path / "out"
    r = run_cli("plan", "--from", start, "--to", goal, "--out", out)
    assert r.returncode == 0, r.stderr
    ff = json.loads((out / "plan.json").read_text())["free_floating"]
    for key in (
        "mass_properties",
        "base_rotation_final",
        "base_attitude_change_deg",
        "base_position_final_m",
        "com_drift_m",
        "peak_base_rate_deg_s",
        "hold_momentum_peak_N_m_s",
        "path_geometry",
    ):
        assert key in ff
    assert [m["mass_kg"] for m in ff["mass_properties"]] == [20.0] * 3
    R = np.array(ff["base_rotation_final"])
    assert ff["base_attitude_change_deg"] == pytest.approx(rotation_angle_deg(R))
    assert ff["com_drift_m"] < 1e-5
    with open(out / "trajectory.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0][-4:] == ["base_qw", "base_qx", "base_qy", "base_qz"]
    qw, qx, qy, qz = map(float, rows[-1][-4:])
    assert math.degrees(2 * math.acos(min(1.0, abs(qw)))) == pytest.approx(
        ff["base_attitude_change_deg"], abs=1e-6
    )
    assert "free-floating base" in r.stdout


def test_keep_that_cannot_be_met_is_exit_3_and_writes_nothing(tmp_path, run_cli):
    """One joint in all: the base's rotation is a function of that joint, so no path from 0 to
    40 deg can end with the base where it started."""
    text = (
        'name = "one"\n\n'
        + _module("base", "base", 0)
        + _module("a1", "a", 1)
        + _module("b1", "b", 1)
        + "[[side_a]]\n"
        + ROW.format(d=0.8).replace("alpha_deg = 90.0", "alpha_deg = 0.0")
        + "\n[[side_b]]\n"
        + FIXED.format(d=0.8)
    )
    (tmp_path / "small.toml").write_text(text)
    start = _write_state(tmp_path, "start", [0])
    goal = _write_state(tmp_path, "goal", [40])
    out = tmp_path / "out"
    args = ("plan", "--from", start, "--to", goal, "--base-attitude", "keep", "--out", out)
    r = run_cli(*args, "--quiet")  # no progress lines (a loaded machine makes steps slow)
    assert r.returncode == 3, r.stderr
    assert "--base-attitude keep" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not out.exists()
    r = run_cli(*args)  # without --quiet: the same error line last, after progress lines only
    assert r.returncode == 3, r.stderr
    *before, last = r.stderr.strip().splitlines()
    assert "--base-attitude keep" in last and all(" ..." in x or "done in" in x for x in before)
    assert not out.exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--base-attitude", "sideways"], "invalid choice: 'sideways'"),
        (["--base-attitude", "target"], "needs a goal case"),
    ],
)
def test_bad_base_attitude_requests_are_exit_2(small, run_cli, tmp_path, args, message):
    _, start, goal = small
    r = run_cli("plan", "--from", start, "--to", goal, "--out", tmp_path / "o", *args)
    assert r.returncode == 2
    assert message in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_bad_mass_properties_are_exit_2(tmp_path, run_cli):
    _write_chain(tmp_path, a_extra="mass_kg = -3.0\n")
    start = _write_state(tmp_path, "start", [0] * 6)
    r = run_cli("plan", "--from", start, "--to", start, "--out", tmp_path / "o")
    assert r.returncode == 2
    assert "mass_kg: must be within" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_target_attitude_uses_the_base_target_or_fits_the_task(chain, cases):
    q = np.random.default_rng(4).uniform(chain.q_min_rad, chain.q_max_rad) * 0.5
    R, what = target_attitude(chain, cases["case2"], q)
    np.testing.assert_allclose(R, np.eye(3), atol=1e-12)
    assert "base" in what
    # targets made from a known base attitude are fitted back exactly
    R_true = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]) @ np.array(
        [[1.0, 0.0, 0.0], [0.0, 0.6, -0.8], [0.0, 0.8, 0.6]]
    )
    T = module_poses(chain, q)
    T_I = np.eye(4)
    T_I[:3, :3] = R_true
    for error in ("pose", "attitude", "position"):
        names = ("a2", "a4", "b3") if error == "position" else ("a4", "b4")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            case = make_case({n: T_I @ T[chain.module_index(n)] for n in names}, error, chain=chain)
        R, _ = target_attitude(chain, case, q)
        np.testing.assert_allclose(R, R_true, atol=1e-9)


def test_keep_is_rejected_when_no_path_exists_api(tmp_path):
    text = (
        'name = "one"\n\n'
        + _module("base", "base", 0)
        + _module("a1", "a", 1)
        + _module("b1", "b", 1)
        + "[[side_a]]\n"
        + ROW.format(d=0.8).replace("alpha_deg = 90.0", "alpha_deg = 0.0")
        + "\n[[side_b]]\n"
        + FIXED.format(d=0.8)
    )
    (tmp_path / "small.toml").write_text(text)
    with pytest.raises(PlanningError, match="keep"):
        plan(
            _write_state(tmp_path, "s", [0]),
            _write_state(tmp_path, "g", [40]),
            base_attitude="keep",
        )


# ---- keep on two- and three-module chains (issue 25 item 2) ----------------------------------


def _small_chain(folder, modules):
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from same_results import small_chain

    return load_chain(small_chain(folder, modules))


def _assert_kept(chain, res):
    tr = res.trajectory
    again = base_poses(chain, tr.q_rad, qd_rad_s=tr.qd_rad_s, t_s=tr.t_s, substeps=16)
    assert rotation_angle_deg(again.R[-1]) <= 0.01
    assert res.check.success and tr.mode == "along-path"
    assert certify_spline(chain, res.free_floating.attitude_path.path, clearance_margin_m=0.005)
    assert np.all(chain.within_limits(tr.q_rad))


@pytest.mark.parametrize(
    "modules, goal_rad",
    [(2, [0.3, 0.0, 0.0]), (2, [0.0, 0.3, 0.0]), (3, [0.3, 0.0, 0.0, 0.0, 0.0, 0.0])],
)
def test_keep_plans_on_two_and_three_module_chains(tmp_path, modules, goal_rad):
    """A joint moving alone turns the base about one axis, and the straight path cannot turn it
    back to first order (the attitude Jacobian has rank 2 there); the homotopy from it stalls.
    From a path that loops in two joints it plans (same_results' small2 row exited 3 with
    'a change of the path turns the base about 2 axis/axes only' before)."""
    chain = _small_chain(tmp_path, modules)
    res = plan(np.zeros(chain.n_joints), np.array(goal_rad), chain=chain, base_attitude="keep")
    _assert_kept(chain, res)
    assert res.free_floating.free_reference["base_attitude_change_deg"] > 5.0


def test_keep_refusal_on_a_small_chain_states_what_was_tried(tmp_path):
    """Where neither the base path nor the looped starts get there, the line says what was
    found (short by how much, how the iteration ended, at the last path tried) and that the
    looped starts were tried too, not that no path exists."""
    from smsrs_plan.planning.attitude.smooth import smooth_attitude_path

    chain = _small_chain(tmp_path, 2)
    res = smooth_attitude_path(
        chain, np.zeros(3), np.array([1.0, 0.0, 0.0]), attitude_change=np.eye(3),
        max_iterations=20,
    )  # fmt: skip
    assert not res.success and "\n" not in res.message
    assert res.message.startswith("no smooth path found: ")
    assert "deg short of the goal attitude" in res.message
    assert res.message.endswith("; the same from 6 looped starts")
    assert "leave no room" not in res.message and "leaves no room" not in res.message
