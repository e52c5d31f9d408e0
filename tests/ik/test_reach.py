"""solve_ik says whether the target was reached; unreachable targets come back flagged."""

import json

import numpy as np
import pytest

from smsrs_plan import load_chain, make_case, module_poses, solve_ik
from smsrs_plan.cli import main

pytestmark = pytest.mark.filterwarnings("ignore:.*rotation projected:UserWarning")


def test_reachable_target_is_reached_with_fast_method():
    chain = load_chain()
    q = np.radians(np.linspace(-40, 40, chain.n_joints))
    T = module_poses(chain, q)
    index = {m: i for i, m in enumerate(chain.module_names)}
    case = make_case({m: T[index[m]] for m in ("a2", "a4", "b3")}, "pose", chain=chain)
    res = solve_ik(case, chain, method="fast", seed=0)
    assert res.reached and res.success and res.collision_free
    assert res.fitness <= 1e-10 and res.reached_tol == 1e-10
    assert res.residual_pairs == []
    assert abs(sum(p["fitness"] for p in res.pairs) - res.f_pose) <= 1e-15


def test_position_beyond_reach_is_flagged_with_its_residual_pair():
    chain = load_chain()
    # a4 sits at most 4 x 0.8 m = 3.2 m from the base: ask for 5 m
    target = np.eye(4)
    target[:3, 3] = [0.0, 3.0, 4.0]
    case = make_case({"base": np.eye(4), "a4": target}, "position", chain=chain)
    res = solve_ik(case, chain, method="fast", seed=1)
    assert not res.reached and not res.success  # a compromise, never reported as a success
    assert res.fitness > 1e-10
    assert [(p["from"], p["to"]) for p in res.residual_pairs] == [("base", "a4")]
    assert "target not reached" in res.message
    # the best compromise stretches the side straight: a4 is 3.2 m from the base
    assert res.pairs[0]["position_error_m"] == pytest.approx(5.0 - 3.2, abs=1e-4)
    doc = res.to_json_dict()
    assert doc["reached"] is False and doc["residual_pairs"][0]["to"] == "a4"
    assert set(doc) >= {"active_joint_limits", "contacts", "reached_tol"}


def test_active_constraints_name_joints_and_modules(capsys):
    # case2's best compromise holds two joints at their limits (measured: qb1 max, qb11 min)
    assert main(["ik", "case2", "--json"]) == 1  # best compromise, target not reached
    doc = json.loads(capsys.readouterr().out)
    assert doc["reached"] is False and doc["fitness"] <= 1.01 * 2.842e-3
    assert doc["residual_pairs"] and doc["residual_pairs"][0]["to"] in ("a4", "b4")
    limits = {(a["joint"], a["limit"]) for a in doc["active_joint_limits"]}
    assert limits and all(j in doc["joint_names"] for j, _ in limits)
    for a in doc["active_joint_limits"]:
        assert abs(abs(a["q_deg"]) - 90.0) < 1e-4
    assert all(len(c["modules"]) == 2 for c in doc["contacts"])


def test_contact_case_names_the_touching_modules():
    res = solve_ik("contact", method="fast", seed=0)
    assert not res.reached and res.collision_free
    assert res.fitness == pytest.approx(0.385641, abs=1e-5)
    assert [sorted(c["modules"]) for c in res.contacts] == [["a1", "b1"]]
    assert all(0 < c["clearance_m"] < 1e-5 for c in res.contacts)


def test_fast_is_reproducible_and_respects_the_time_budget():
    a = solve_ik("case3", method="fast", seed=4)
    b = solve_ik("case3", method="fast", seed=4)
    np.testing.assert_array_equal(a.q_rad, b.q_rad)
    assert a.fitness <= 1e-12
    # case2 cannot reach ftol, so only the budget stops the screening after the first start
    # of each stage (Levenberg-Marquardt, then IPOPT)
    short = solve_ik("case2", method="fast", seed=0, time_budget_s=1e-9)
    assert [s["stage"] for s in short.history["screen"]] == ["lm", "ipopt"]
    assert short.fitness < 1e4 and not short.reached
