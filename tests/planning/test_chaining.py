"""Plans that chain: a plan.json (its end configuration), a PlanResult or joint arrays as start."""

import json
import re
import warnings

import numpy as np
import pytest

from smsrs_plan import PlanResult, cli, plan
from smsrs_plan.model.cases import checked_pose
from smsrs_plan.model.files import InputError
from smsrs_plan.model.result import Result


@pytest.fixture(scope="module")
def forward(tmp_path_factory):
    """current -> case1 through the command line, then back: from its plan.json to current."""
    root = tmp_path_factory.mktemp("chain")
    there, back = root / "there", root / "back"
    assert (
        cli.main(
            [
                "plan",
                "--from",
                "current",
                "--to",
                "case1",
                "--out",
                str(there),
                "-q",
                "--no-animation",
                "--base-attitude",
                "free",
            ]
        )
        == 0
    )
    assert (
        cli.main(
            [
                "plan",
                "--from",
                str(there / "plan.json"),
                "--to",
                "current",
                "--out",
                str(back),
                "-q",
                "--no-animation",
                "--base-attitude",
                "free",
            ]
        )
        == 0
    )
    return root, (
        json.loads((there / "plan.json").read_text()),
        json.loads((back / "plan.json").read_text()),
    )


def _q_deg(path):
    """The joint-angle columns (deg) of a trajectory.csv, one row per sample."""
    header = path.read_text().splitlines()[0].split(",")
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    return table[:, [i for i, name in enumerate(header) if name.endswith("_q_deg")]]


def test_the_way_back_starts_where_the_plan_ended(forward):
    root, (there, back) = forward
    assert back["start"]["kind"] == "plan" and back["start"]["name"] == "case1"
    np.testing.assert_allclose(back["start"]["q_deg"], there["goal"]["q_deg"], rtol=0, atol=1e-12)
    # the first sample of the way back is the last sample of the way there
    a, b = _q_deg(root / "there" / "trajectory.csv"), _q_deg(root / "back" / "trajectory.csv")
    assert a.shape[1] == b.shape[1] == 24
    np.testing.assert_allclose(b[0], a[-1], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(b[-1], np.zeros(24))  # and it ends at current
    # no IK was solved for the start, so nothing moved that the forward plan did not move
    np.testing.assert_allclose(
        back["joint_motion_deg"], -np.array(there["joint_motion_deg"]), rtol=0, atol=1e-9
    )


def test_the_way_back_starts_where_the_plan_left_the_base(forward):
    """The base's inertial pose carries over from the plan.json; and as the base's motion depends
    only on the geometric path, the same straight segment driven back returns it home."""
    _, (there, back) = forward
    ff_there, ff_back = there["free_floating"], back["free_floating"]
    assert ff_there["base_attitude_change_deg"] > 1.0  # the way there turns the base
    np.testing.assert_allclose(
        ff_back["base_rotation_start"], ff_there["base_rotation_final"], rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(
        ff_back["base_position_start_m"], ff_there["base_position_final_m"], rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(ff_back["base_rotation_final"], np.eye(3), rtol=0, atol=1e-6)
    np.testing.assert_allclose(ff_back["base_position_final_m"], np.zeros(3), rtol=0, atol=1e-6)


def test_plan_json_with_a_bad_base_pose_is_refused(forward, tmp_path, capsys):
    root, (there, _) = forward
    R = np.array(there["free_floating"]["base_rotation_final"])
    doc = json.loads(json.dumps(there))
    doc["free_floating"]["base_rotation_final"] = (2 * R).tolist()
    bad = tmp_path / "plan.json"
    bad.write_text(json.dumps(doc))
    out = tmp_path / "o"
    assert cli.main(["plan", "--from", str(bad), "--to", "current", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert (
        len(err) == 1 and "free_floating.base_rotation_final" in err[0] and "orthonormal" in err[0]
    )
    assert not out.exists()


def test_default_out_folder_is_named_after_the_plans_goal(forward, tmp_path, monkeypatch):
    root, _ = forward
    monkeypatch.chdir(tmp_path)
    assert (
        cli.main(
            [
                "plan",
                "--from",
                str(root / "there" / "plan.json"),
                "--to",
                "current",
                "-q",
                "--no-animation",
            ]
        )
        == 0
    )
    assert (tmp_path / "out" / "case1-to-current" / "plan.json").is_file()


def test_a_plan_is_not_a_goal(forward, tmp_path, capsys):
    root, _ = forward
    out = tmp_path / "x"
    assert (
        cli.main(
            [
                "plan",
                "--from",
                "current",
                "--to",
                str(root / "there" / "plan.json"),
                "--out",
                str(out),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "plan.json of a plan" in err[0] and "not a goal" in err[0]
    assert not out.exists()


def test_plan_json_of_another_chain_is_refused(forward, tmp_path, capsys):
    root, (there, _) = forward
    doc = dict(there, joint_names=there["joint_names"][:-1])
    bad = tmp_path / "plan.json"
    bad.write_text(json.dumps(doc))
    assert (
        cli.main(["plan", "--from", str(bad), "--to", "current", "--out", str(tmp_path / "o")]) == 2
    )
    assert "joint_names" in capsys.readouterr().err


def quiet_plan(*args, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return plan(*args, **kw)


def test_api_takes_joint_arrays_and_results():
    q_start = np.zeros(24)
    res = quiet_plan(q_start, "case3")
    assert isinstance(res, PlanResult) and res.start.kind == "state"
    np.testing.assert_array_equal(res.trajectory.q_rad[0], q_start)
    back = quiet_plan(res, q_start)  # from the end of a PlanResult to joint angles
    assert back.start.kind == "plan" and back.goal.kind == "state"
    np.testing.assert_array_equal(back.q_start_rad, res.q_goal_rad)
    np.testing.assert_array_equal(back.trajectory.q_rad[-1], q_start)
    assert back.ik is None and back.check.success
    # the base starts where the first plan left it, checked by the rule of a plan.json's end
    # pose (cases.checked_pose): its rotation projected onto SO(3), to rounding the same
    ff = res.free_floating
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = ff.R_final, ff.p_final_m
    np.testing.assert_array_equal(
        back.free_floating.R_start, checked_pose(T, source="", where="")[0][:3, :3]
    )
    np.testing.assert_allclose(back.free_floating.R_start, ff.R_final, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(back.free_floating.p_start_m, ff.p_final_m)
    # and refused by that rule: a rotation off by more than ORTHO_TOL, a position too far out
    for field, value, words in (
        ("R_final", 2 * ff.R_final, "free_floating.R_final: rotation block is not orthonormal"),
        ("p_final_m", np.full(3, 1e4), "free_floating.p_final_m: translation is"),
    ):
        bad = PlanResult(res, free_floating=Result(ff, **{field: value}))
        with pytest.raises(InputError, match=re.escape(f"start (PlanResult): {words}")):
            quiet_plan(bad, q_start)


def test_api_rejects_bad_arrays():
    with pytest.raises(ValueError, match="24 entries"):
        quiet_plan(np.zeros(23), "case1")
    with pytest.raises(ValueError, match="outside its limits"):
        quiet_plan(np.full(24, 10.0), "case1")
    q = np.zeros(24)
    q[0] = q[12] = np.pi / 2  # a1 folded onto b1
    with pytest.raises(InputError, match="overlap"):
        quiet_plan(q, "case1")
