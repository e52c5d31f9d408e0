"""smsrs-plan simulate: plans replayed in MuJoCo agree with the planner's base motion, a tampered
plan is exit 1, a folder that is not a plan exit 2.

Two plans, cheap to make: a short free motion of the bundled nine-module chain, and a keep plan
(the base ends at its start attitude) of a three-module chain with uneven masses, a full inertia
and a centre-of-mass offset. Their folders hold plan.json and trajectory.csv as the plan command
writes them (without the figures, which simulate does not read).
"""

import json
import math
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from small_chain import WHEELS, small_chain_text  # tests/: the small uneven chain

from smsrs_plan import cli, load_chain, load_state, plan
from smsrs_plan.planning.output.files import plan_document, trajectory_csv
from smsrs_plan.sim import ATTITUDE_TOL_DEG
from smsrs_plan.sim.mujoco import simulate_plan


def _state(path, chain_ref, q_deg):
    path.write_text(f'chain = "{chain_ref}"\nq_deg = {[float(v) for v in q_deg]}\n')
    return path


def _write_plan_folder(res, out):
    out.mkdir()
    (out / "trajectory.csv").write_text(trajectory_csv(res))
    (out / "plan.json").write_text(json.dumps(plan_document(res), indent=2) + "\n")
    return out


@pytest.fixture(scope="module")
def free_plan(tmp_path_factory):
    """current -> six joints moved (both sides, unevenly): 3.6 s, the base turns 6.7 deg."""
    folder = tmp_path_factory.mktemp("free")
    chain = load_chain("smsrs9")
    q = np.degrees(load_state("current", chain))
    q[[0, 4, 8, 13, 17, 21]] += [12, -9, 7, 8, 10, -6]
    goal = _state(folder / "goal.toml", "smsrs9", q)
    return _write_plan_folder(plan("current", goal, base_attitude="free"), folder / "plan")


@pytest.fixture(scope="module")
def keep_plan(tmp_path_factory):
    """The small uneven chain, --base-attitude keep: the free motion would turn the base 6 deg."""
    folder = tmp_path_factory.mktemp("keep")
    (folder / "small.toml").write_text(small_chain_text())
    start = _state(folder / "start.toml", "small.toml", [0] * 6)
    goal = _state(folder / "goal.toml", "small.toml", [15, -10, 5, 5, 10, 0])
    return _write_plan_folder(plan(start, goal, base_attitude="keep"), folder / "plan")


def _check_agreement(rep, doc):
    assert rep.success and rep.failures == []
    # far inside the tolerances: the planner's integration, not the 0.05 deg / 1 mm, is the limit
    assert rep.base_attitude_error_final_deg < 1e-3
    assert rep.base_attitude_error_max_deg < 1e-3
    assert rep.base_position_error_final_m < 1e-5
    assert rep.joint_tracking_error_max_deg < 1e-5 and rep.joint_error_final_deg < 1e-5
    # no external force or torque: momentum stays at zero (1e-6 of what the joints exchange)
    scale = doc["free_floating"]["hold_momentum_peak_N_m_s"]
    assert rep.momentum["angular_max_N_m_s"] < 1e-6 * scale
    assert rep.momentum["linear_max_N_s"] < 1e-6 * scale
    assert rep.momentum["external_force_max"] == 0.0
    assert rep.momentum["com_drift_m"] < 1e-6


def test_free_plan_agrees_with_mujoco(free_plan, capsys):
    doc = json.loads((free_plan / "plan.json").read_text())
    assert cli.main(["simulate", str(free_plan)]) == 0
    assert "agrees with the plan" in capsys.readouterr().out
    rep = simulate_plan(free_plan)
    _check_agreement(rep, doc)
    assert rep.base_attitude_change_deg > 5.0  # the base really turns ...
    assert rep.base_position_change_m > 0.1  # ... and moves
    assert rep.base_attitude_change_deg == pytest.approx(
        doc["free_floating"]["base_attitude_change_deg"], abs=1e-3
    )


def test_keep_plan_with_uneven_masses_keeps_the_attitude_in_mujoco(keep_plan, capsys):
    doc = json.loads((keep_plan / "plan.json").read_text())
    assert doc["free_floating"]["free_reference"]["base_attitude_change_deg"] > 5.0
    assert cli.main(["simulate", str(keep_plan), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["base_attitude"] == "keep" and rep["success"] is True
    assert rep["base_attitude_change_deg"] < 0.01 + 1e-3  # MuJoCo's base ends where it started
    rep = simulate_plan(keep_plan)
    _check_agreement(rep, doc)


def _rotated_1_deg(R):
    a = math.radians(1.0)
    Rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    return (np.asarray(R) @ Rz).tolist()


def test_a_tampered_plan_is_exit_1(free_plan, tmp_path, capsys):
    tampered = shutil.copytree(free_plan, tmp_path / "tampered")
    doc = json.loads((tampered / "plan.json").read_text())
    doc["free_floating"]["base_rotation_final"] = _rotated_1_deg(
        doc["free_floating"]["base_rotation_final"]
    )
    (tampered / "plan.json").write_text(json.dumps(doc))
    assert cli.main(["simulate", str(tampered)]) == 1
    out = capsys.readouterr().out
    assert "differs from the plan" in out and "base_rotation_final" in out
    assert "final base attitude 1 deg" in out
    assert cli.main(["simulate", str(tampered), "--json"]) == 1
    rep = json.loads(capsys.readouterr().out)
    assert rep["success"] is False and len(rep["failures"]) == 1
    assert rep["base_attitude_error_final_deg"] == pytest.approx(1.0, abs=ATTITUDE_TOL_DEG / 10)


@pytest.mark.parametrize(
    "spoil, named",
    [
        (lambda d, f: (f / "trajectory.csv").unlink(), "trajectory.csv: no such file"),
        (lambda d, f: d.__setitem__("joint_names", 5), "plan.json: joint_names: must be"),
        (lambda d, f: d["free_floating"].pop("base_rotation_final"), "base_rotation_final: is"),
        (
            lambda d, f: d["free_floating"]["mass_properties"][1].__setitem__("mass_kg", 25.0),
            "mass_properties[1].mass_kg: differs from the chain file",
        ),
        (lambda d, f: (f / "plan.json").unlink(), "plan.json: no such file"),
    ],
)
def test_a_folder_that_is_not_a_plan_is_exit_2(free_plan, tmp_path, capsys, spoil, named):
    bad = shutil.copytree(free_plan, tmp_path / "bad")
    doc = json.loads((bad / "plan.json").read_text())
    spoil(doc, bad)
    if (bad / "plan.json").exists():
        (bad / "plan.json").write_text(json.dumps(doc))
    assert cli.main(["simulate", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert named in err and len(err.splitlines()) == 1, err


def test_a_plan_that_does_not_move_agrees(tmp_path, capsys):
    """start = goal: one sample; nothing moves, in the plan and in MuJoCo."""
    folder = _write_plan_folder(plan("current", "current"), tmp_path / "still")
    assert json.loads((folder / "plan.json").read_text())["samples"] == 1
    assert cli.main(["simulate", str(folder)]) == 0
    assert "agrees with the plan" in capsys.readouterr().out


@pytest.fixture(scope="module")
def hold_plans(tmp_path_factory):
    """The small uneven chain, --base-attitude hold (band 1 deg), without and with reaction
    wheels (0.5 N m s, 0.05 N m per axis): the free motion would turn the base 6 deg."""
    folder = tmp_path_factory.mktemp("hold")
    (folder / "small.toml").write_text(small_chain_text())
    (folder / "wheels.toml").write_text(small_chain_text(WHEELS))
    out = {}
    for name in ("small", "wheels"):
        start = _state(folder / f"{name}_start.toml", f"{name}.toml", [0] * 6)
        goal = _state(folder / f"{name}_goal.toml", f"{name}.toml", [15, -10, 5, 5, 10, 0])
        out[name] = _write_plan_folder(plan(start, goal, base_attitude="hold"), folder / name)
    return out


def test_a_hold_plan_stays_within_its_band_in_mujoco(hold_plans, tmp_path, capsys):
    folder = hold_plans["small"]
    doc = json.loads((folder / "plan.json").read_text())
    rep = simulate_plan(folder)
    _check_agreement(rep, doc)
    assert rep.band_deg == pytest.approx(1.0)
    planned = doc["free_floating"]["hold"]["largest_excursion_deg"]
    assert 0.5 < rep.base_largest_excursion_deg < 1.0  # the base does turn, within the band
    assert rep.base_largest_excursion_deg == pytest.approx(planned, abs=1e-3)
    tampered = shutil.copytree(folder, tmp_path / "narrow")
    doc["free_floating"]["hold"]["band_deg"] = 0.5
    (tampered / "plan.json").write_text(json.dumps(doc))
    assert cli.main(["simulate", str(tampered)]) == 1
    out = capsys.readouterr().out
    assert "beyond the 0.5 deg band" in out and "free_floating.hold.band_deg" in out


def test_reaction_wheels_hold_the_base_in_mujoco(hold_plans, capsys):
    folder = hold_plans["wheels"]
    doc = json.loads((folder / "plan.json").read_text())
    assert doc["free_floating"]["hold"]["held_by"] == "reaction wheels"
    assert cli.main(["simulate", str(folder)]) == 0
    assert "reaction wheels: momentum up to" in capsys.readouterr().out
    rep = simulate_plan(folder)
    _check_agreement(rep, doc)
    assert rep.base_largest_excursion_deg < 1e-3  # the rotors hold it: no band needed
    w = rep.wheels
    planned = doc["free_floating"]["hold"]["momentum_peak_N_m_s"]
    assert w["momentum_peak_N_m_s"] == pytest.approx(planned, rel=1e-6)
    assert w["momentum_error_max_N_m_s"] < 1e-6 * planned
    assert w["momentum_share"] <= 1.0 and w["torque_share"] <= 1.0


def _fifo(path):
    path.unlink()
    os.mkfifo(path)


def _sparse_6_gib(path):
    with open(path, "r+b") as fh:
        fh.truncate(6 << 30)  # a hole: no disk, but read whole it was a MemoryError


def _zero_link(path):
    path.unlink()
    path.symlink_to("/dev/zero")


def _folder(path):
    path.unlink()
    path.mkdir()


def _rows_times(k):
    def spoil(path):
        lines = path.read_text().splitlines()
        path.write_text("\n".join(lines + lines[1:] * (k - 1)) + "\n")

    return spoil


@pytest.mark.parametrize(
    "name, spoil, named",
    [
        ("trajectory.csv", _fifo, "trajectory.csv: is not a regular file"),
        ("plan.json", _fifo, "plan.json: is not a regular file"),
        ("trajectory.csv", _sparse_6_gib, "trajectory.csv: holds 6442450944 bytes, more than"),
        ("plan.json", _sparse_6_gib, "plan.json: holds 6442450944 bytes, more than the 67108864"),
        ("trajectory.csv", _zero_link, "trajectory.csv: is not a regular file"),
        ("trajectory.csv", _folder, "trajectory.csv: is a folder, not a file"),
        ("trajectory.csv", _rows_times(30), "bytes of a trajectory.csv of"),
        ("trajectory.csv", _rows_times(2), "rows of samples, but plan.json says samples"),
    ],
)
def test_simulate_reads_its_inputs_as_every_input_is_read(free_plan, tmp_path, name, spoil, named):
    """trajectory.csv and plan.json under the size bounds and special-file rules of every input
    (design §8): a FIFO hung, a 6 GiB sparse file was read whole. A process of its own, so that a
    hang is a failure (the deadline), not a stuck test session."""
    bad = shutil.copytree(free_plan, tmp_path / "bad")
    spoil(bad / name)
    done = subprocess.run(
        [sys.executable, "-m", "smsrs_plan", "simulate", str(bad)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    err = done.stderr.strip()
    assert done.returncode == 2 and named in err and len(err.splitlines()) == 1, err


def test_trajectory_csv_bound_is_what_the_plan_samples_can_take(free_plan):
    """The bound on trajectory.csv: its header and, per sample of plan.json, every column at the
    longest repr of a float (24 characters) and its comma; the planner's own file is well within."""
    from smsrs_plan.sim.mujoco import CSV_CELL_MAX_BYTES

    assert max(len(repr(v)) for v in (-1.2345678901234567e-100, -2.2250738585072014e-308)) < 25
    assert CSV_CELL_MAX_BYTES == 25
    doc = json.loads((free_plan / "plan.json").read_text())
    columns = len((free_plan / "trajectory.csv").read_text().splitlines()[0].split(","))
    size = (free_plan / "trajectory.csv").stat().st_size
    assert size < doc["samples"] * columns * CSV_CELL_MAX_BYTES / 1.2
