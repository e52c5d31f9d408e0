"""--base-attitude hold (planning/attitude/hold.py, hold_solver.py, problem.HoldProblem): the
attitudes' and rates' Jacobians against central differences, the bounds the band's certificate
rests on against sampled paths, the certificate itself (it bounds a dense integration, and a
band below the excursion is refused), the hold path of a small chain certified again here, a
pair that cannot be held refused in one line, the band option; with reaction wheels (the chain
file's attitude_control): the wheels' torque is their momentum's rate, the timing keeps their
capacity, and a plan's files carry them.

The chains are small (three modules, six joints) where a path is solved: a hold plan of the
nine-module chain belongs in benchmarks/free_floating.py.
"""

import json
import math

import numpy as np
import pytest
from small_chain import GOAL_DEG, WHEELS, small_chain_text, write_one_joint_pair, write_pair

from smsrs_plan import cli, load_chain, plan
from smsrs_plan.model.dynamics import momentum_maps, momentum_rate_bounds, rate_bound_geometry
from smsrs_plan.planning.attitude.hold import certify_band, hold_attitude_path
from smsrs_plan.planning.attitude.physics import (
    WheelRows,
    base_poses,
    free_floating_report,
    wheel_momentum,
)
from smsrs_plan.planning.attitude.problem import HoldProblem
from smsrs_plan.planning.attitude.smooth import certify_spline
from smsrs_plan.planning.attitude.spline import SplinePath, straight_spline
from smsrs_plan.planning.options import PlanOptions
from smsrs_plan.planning.result import PlanningError
from smsrs_plan.planning.timing.along_path import plan_along_path


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    folder = tmp_path_factory.mktemp("hold")
    return write_pair(folder, small_chain_text())


@pytest.fixture(scope="module")
def hold_plan(small):
    _, start, goal = small
    return plan(start, goal, base_attitude="hold")


# ---- the problem's derivatives ----------------------------------------------------------------


@pytest.fixture(scope="module")
def problem():
    chain = load_chain("smsrs9")
    rng = np.random.default_rng(7)
    q0, q1 = rng.uniform(-0.5, 0.5, (2, chain.n_joints))
    pb = HoldProblem(
        chain, straight_spline(q0, q1, 10), band_rad=math.radians(1.0), compiled=False,
        n_steps=16, n_clear=8, margin_m=0.005, buffer_m=0.002, band_m=0.03, max_rows=100,
    )  # fmt: skip
    x = pb.x_base + rng.normal(0.0, 0.1, pb.x_base.size)  # a bent path: every axis turns
    return pb, x, rng


def test_the_attitudes_along_the_path_and_the_end_have_exact_jacobians(problem):
    pb, x, rng = problem
    it = pb.evaluate(x)
    for _ in range(2):
        dx = rng.normal(size=x.size)
        e = 1e-6
        plus, minus = pb.evaluate(x + e * dx), pb.evaluate(x - e * dx)
        np.testing.assert_allclose(it.G @ dx, (plus.th - minus.th) / (2 * e), rtol=1e-5, atol=1e-8)
        np.testing.assert_allclose(
            it.J_end @ dx, (plus.r_end - minus.r_end) / (2 * e), rtol=1e-5, atol=1e-8
        )
    assert it.e == pytest.approx(np.linalg.norm(it.th[:-1], axis=1).max())


def test_the_rates_have_an_exact_jacobian(problem):
    pb, x, rng = problem
    it = pb.rates(x)
    dx = rng.normal(size=x.size)
    e = 1e-6
    fd = (pb.rates(x + e * dx).u - pb.rates(x - e * dx).u).ravel() / (2 * e)
    np.testing.assert_allclose(it.Ju @ dx, fd, rtol=1e-5, atol=1e-9)


# ---- the bounds and the certificate -----------------------------------------------------------


def _bent_path(chain, rng, scale=0.3):
    q0, q1 = rng.uniform(-0.5, 0.5, (2, chain.n_joints))
    P = straight_spline(q0, q1, 8).control_points_rad.copy()
    P[1:-1] += rng.normal(0.0, scale, P[1:-1].shape)
    return SplinePath(P)


@pytest.mark.parametrize("name", ["smsrs9", "uneven"])
def test_momentum_rate_bounds_hold_along_sampled_paths(name, small):
    """|dh/ds| and ||dI/ds|| by central differences on 2001 points of bent paths stay below
    momentum_rate_bounds with |q'| bounded on each interval as the certificate bounds it."""
    chain = load_chain("smsrs9" if name == "smsrs9" else small[0])
    geom = rate_bound_geometry(chain)
    rng = np.random.default_rng(3)
    for _ in range(3):
        path = _bent_path(chain, rng)
        s = np.linspace(0.0, 1.0, 2001)
        mm = momentum_maps(chain, path(s))
        h = np.einsum("kij,kj->ki", mm.H, path(s, 1))
        w = s[1] - s[0]
        dh = np.linalg.norm(np.diff(h, axis=0), axis=1) / w
        dI = np.linalg.norm(np.diff(mm.inertia_kg_m2, axis=0), ord=2, axis=(1, 2)) / w
        A2 = path.derivative_bound(2)
        V = (np.abs(path(s[:-1], 1)) + np.abs(path(s[1:], 1)) + A2 * w) / 2
        h_rate, I_rate = momentum_rate_bounds(geom, V, A2)
        assert np.all(dh <= h_rate) and np.all(dI <= I_rate)
        assert dh.max() > 1e-3 * h_rate.max()  # the bound means something


def test_the_band_certificate_bounds_a_dense_integration_and_refuses_a_narrower_band(small):
    chain = load_chain(small[0])
    path = straight_spline(np.zeros(6), np.radians(GOAL_DEG), 10)
    s = np.linspace(0.0, 1.0, 8193)
    dense = base_poses(chain, path(s), qd_rad_s=path(s, 1), t_s=s, substeps=4)
    turn = math.radians(float(dense.attitude_change_deg.max()))
    ok = certify_band(chain, path, 1.5 * turn)
    assert ok.success and ok.status == "certified"
    assert turn - 1e-6 <= ok.bound_rad <= 1.5 * turn
    assert ok.sampled_max_rad == pytest.approx(turn, rel=1e-4)
    narrow = certify_band(chain, path, 0.5 * turn)
    assert not narrow.success and narrow.status == "exceeded"


# ---- the path -----------------------------------------------------------------------------------


def test_a_hold_path_of_a_small_chain_is_certified_again_here(small):
    chain = load_chain(small[0])
    band = math.radians(1.0)
    res = hold_attitude_path(chain, np.zeros(6), np.radians(GOAL_DEG), band_rad=band,
                             compiled=False)  # fmt: skip
    assert res.success, res.message
    path = res.path
    s = np.linspace(0.0, 1.0, 4097)
    dense = base_poses(chain, path(s), qd_rad_s=path(s, 1), t_s=s, substeps=4)
    assert dense.attitude_change_deg.max() <= res.band.sampled_max_rad * 180 / math.pi + 1e-3
    assert res.band.bound_rad <= band and dense.attitude_change_deg.max() < 1.0
    assert dense.attitude_change_deg[-1] <= 1e-3
    assert certify_spline(chain, path, clearance_margin_m=0.005).success
    lo, hi = path.range_rad()
    assert np.all(lo >= chain.q_min_rad) and np.all(hi <= chain.q_max_rad)


def test_hold_plans_the_motion_within_the_band(hold_plan):
    res = hold_plan
    ff = res.free_floating
    assert res.success and res.check.success and res.trajectory.mode == "along-path"
    assert ff.free_reference["largest_excursion_deg"] > 6.0  # the free motion turns it 6.2 deg
    assert ff.poses.attitude_change_deg.max() < 1.0  # every sample within the band
    assert ff.poses.attitude_change_deg[-1] <= 0.01
    assert ff.attitude_path.band.bound_rad <= math.radians(1.0)
    assert res.timing_s["attitude_cpu"] > 0


def test_hold_writes_its_band_in_plan_json(hold_plan, tmp_path):
    from smsrs_plan.planning.output.files import plan_document
    from smsrs_plan.planning.output.report import describe_plan

    doc = json.loads(json.dumps(plan_document(hold_plan)))
    hold = doc["free_floating"]["hold"]
    assert hold["band_deg"] == pytest.approx(1.0)
    assert hold["largest_excursion_deg"] < 1.0 and hold["path_certified_excursion_deg"] <= 1.0
    assert doc["free_floating"]["base_attitude"] == "hold"
    assert "held within" in describe_plan(hold_plan)


def test_a_pair_that_cannot_be_held_is_refused_in_one_line(tmp_path):
    """One joint in all: the base's attitude is a function of that joint, so nothing holds it
    while the joint moves 40 deg."""
    start, goal = write_one_joint_pair(tmp_path)
    with pytest.raises(PlanningError) as err:
        plan(start, goal, base_attitude="hold")
    message = str(err.value)
    assert "\n" not in message and message.startswith("--base-attitude hold: no path holds")
    assert "the smallest largest excursion reached is" in message
    assert "--attitude-band-deg" in message and "keep" in message and "attitude_control" in message
    out = tmp_path / "out"
    code = cli.main(["plan", "--from", str(tmp_path / "start.toml"), "--to",
                     str(tmp_path / "goal.toml"), "--base-attitude", "hold", "--out", str(out),
                     "--no-animation"])  # fmt: skip
    assert code == 3 and not out.exists()


def test_the_band_option_is_checked_and_given_in_degrees(capsys):
    assert PlanOptions().attitude_band_rad == pytest.approx(math.radians(1.0))
    for bad in (0.0, -1.0, math.radians(91.0), math.nan):
        with pytest.raises(ValueError, match="attitude_band_rad"):
            PlanOptions(attitude_band_rad=bad)
    parser = cli.build_parser()
    args = parser.parse_args(["plan", "--from", "current", "--to", "case1",
                              "--attitude-band-deg", "0.2"])  # fmt: skip
    assert cli._plan_options(args).attitude_band_rad == pytest.approx(math.radians(0.2))
    with pytest.raises(SystemExit) as code:
        parser.parse_args(["plan", "--from", "current", "--to", "case1",
                           "--attitude-band-deg", "100"])  # fmt: skip
    assert code.value.code == 2
    err = capsys.readouterr().err
    assert "--attitude-band-deg" in err and "0.01 .. 90" in err and len(err.splitlines()) == 1


# ---- reaction wheels ----------------------------------------------------------------------------


def test_the_wheels_torque_is_the_rate_of_their_momentum():
    from smsrs_plan.planning.timing.trajectory import plan_trajectory

    chain = load_chain("smsrs9")
    rng = np.random.default_rng(0)
    q0, q1 = rng.uniform(-0.5, 0.5, (2, chain.n_joints))
    tr = plan_trajectory(np.vstack([q0, q1]), chain, dt_s=0.002)
    h, tau = wheel_momentum(chain, tr.q_rad, tr.qd_rad_s, tr.qdd_rad_s2)
    rate = np.gradient(h, tr.t_s, axis=0)
    assert np.abs(rate - tau)[3:-3].max() < 2e-3 * np.abs(tau).max()
    held = free_floating_report(chain, tr, held=True)
    assert held.poses.attitude_change_deg.max() == 0.0 and held.poses.com_drift_m < 1e-9
    free = free_floating_report(chain, tr)
    np.testing.assert_allclose(np.linalg.norm(h, axis=1), free.hold_momentum_N_m_s, rtol=1e-12)


@pytest.mark.parametrize("wheels", ["0.5", "[0.3, 0.4, 0.5]"])
def test_the_timing_keeps_the_wheels_within_their_capacity(tmp_path, wheels):
    text = small_chain_text(WHEELS.replace("= 0.5", f"= {wheels}", 1))
    chain = load_chain(write_pair(tmp_path, text)[0])
    ctl = chain.attitude_control
    path = straight_spline(np.zeros(6), np.radians(GOAL_DEG), 10)
    free = plan_along_path(path, chain, check=False)
    tr = plan_along_path(path, chain, check=False, extra=WheelRows(chain, ctl, path))
    rep = free_floating_report(chain, tr, held=True)
    h_share = ctl.momentum_share(rep.wheel_momentum_N_m_s).max()
    tau_share = ctl.torque_share(rep.wheel_torque_N_m).max()
    assert max(h_share, tau_share) <= 1.0 and max(h_share, tau_share) > 0.8
    assert tr.duration_s > free.duration_s  # the wheels are what slows it
    assert any(p["binding_joint"].startswith("wheel") for p in tr.pieces)


def test_hold_with_wheels_holds_the_base_and_writes_them(tmp_path):
    from smsrs_plan.planning.output.files import WHEEL_COLUMNS, plan_document, trajectory_csv
    from smsrs_plan.planning.output.report import describe_plan

    _, start, goal = write_pair(tmp_path, small_chain_text(WHEELS), "wheels")
    res = plan(start, goal, base_attitude="hold")
    ff = res.free_floating
    assert res.success and ff.held and ff.poses.attitude_change_deg.max() == 0.0
    assert ff.wheel_momentum_share <= 1.0 + 1e-3 and ff.wheel_torque_share <= 1.0 + 1e-3
    hold = json.loads(json.dumps(plan_document(res)))["free_floating"]["hold"]
    assert hold["held_by"] == "reaction wheels" and hold["path"] in ("straight", "reactionless")
    assert len(hold["wheel_momentum_N_m_s"]) == res.trajectory.t_s.size
    assert hold["wheels"]["torque_max_N_m"] == [0.05, 0.05, 0.05]
    header = trajectory_csv(res).splitlines()[0].split(",")
    assert header[-6:] == list(WHEEL_COLUMNS)
    assert "held by the reaction wheels" in describe_plan(res)


def test_attitude_control_is_read_per_axis_or_as_a_norm(tmp_path):
    chain = load_chain(write_pair(tmp_path, small_chain_text(WHEELS))[0])
    ctl = chain.attitude_control
    assert ctl.momentum_norm and not ctl.torque_norm
    assert ctl.momentum_share(np.array([0.3, 0.4, 0.0])) == pytest.approx(1.0)
    assert ctl.torque_share(np.array([0.0, 0.05, -0.025])) == pytest.approx(1.0)
    assert load_chain("smsrs9").attitude_control is None
    assert chain != load_chain(write_pair(tmp_path, small_chain_text(), "plain")[0])


@pytest.mark.parametrize(
    "table, named",
    [
        ("momentum_max_N_m_s = -1\ntorque_max_N_m = 1\n", "momentum_max_N_m_s: must be within"),
        ("momentum_max_N_m_s = [1, 2]\ntorque_max_N_m = 1\n", "momentum_max_N_m_s: must be a 3"),
        ("momentum_max_N_m_s = 1\n", "torque_max_N_m: is missing"),
        ("momentum_max_N_m_s = 1\ntorque_max_N_m = 0\n", "torque_max_N_m: must be within"),
        ("momentum_max_N_m_s = 1\ntorque_max_N_m = 1\nwheels = 3\n", "wheels: is not a known"),
    ],
)
def test_a_bad_attitude_control_is_one_line_naming_the_field(tmp_path, table, named):
    from smsrs_plan import InputError

    path = write_pair(tmp_path, small_chain_text("[attitude_control]\n" + table + "\n"))[0]
    with pytest.raises(InputError) as err:
        load_chain(path)
    assert f"attitude_control.{named}" in str(err.value) and "\n" not in str(err.value)
