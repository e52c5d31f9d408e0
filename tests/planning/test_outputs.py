"""planning/outputs.py: the CSV and plan.json of a plan, and all-or-nothing writing; issue 13: a
plan folder survives a kill at any moment, races, and a bad --out fails first."""

import csv
import io
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from smsrs_plan import cli, plan
from smsrs_plan.planning.output.files import (
    PLAN_FILES,
    check_plan_dir,
    plan_document,
    trajectory_csv,
    write_plan_files,
)
from smsrs_plan.writing import OutputError

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))
from kill_writer import plan_files, state  # noqa: E402


@pytest.fixture(scope="module")
def small_plan(tmp_path_factory):
    folder = tmp_path_factory.mktemp("states")
    goal = folder / "goal.toml"
    q_deg = [0.0] * 24
    q_deg[0], q_deg[13] = 20.0, -15.0
    goal.write_text(f"q_deg = {q_deg}\n")
    return plan("current", goal)


def test_csv_has_one_row_per_sample_and_degrees(small_plan):
    rows = list(csv.DictReader(io.StringIO(trajectory_csv(small_plan))))
    tr = small_plan.trajectory
    assert len(rows) == tr.t_s.size
    assert float(rows[-1]["qa1_q_deg"]) == pytest.approx(20.0, abs=1e-9)
    assert float(rows[-1]["qb2_q_deg"]) == pytest.approx(-15.0, abs=1e-9)
    assert float(rows[0]["t_s"]) == 0.0
    assert (
        tr.duration_s <= float(rows[-1]["t_s"]) < tr.duration_s + tr.dt_s
    )  # regular grid, at rest
    np.testing.assert_allclose(
        [float(r["qa1_qd_deg_s"]) for r in rows], np.degrees(tr.qd_rad_s[:, 0]), rtol=1e-15
    )


def test_plan_document_is_json_with_units_in_names(small_plan):
    doc = json.loads(json.dumps(plan_document(small_plan)))
    assert doc["goal"]["kind"] == "state" and doc["ik"] is None
    assert doc["total_joint_motion_deg"] == pytest.approx(35.0)
    assert doc["collision_free_certified"] is True
    assert doc["files"] == list(PLAN_FILES)
    assert len(doc["joint_names"]) == 24 and doc["joint_names"][12] == "qb1"


def test_new_folder_appears_complete_or_not_at_all(tmp_path):
    out = tmp_path / "new"
    write_plan_files(out, {"a.txt": "1", "plan.json": "{}"})
    assert sorted(p.name for p in out.iterdir()) == ["a.txt", "plan.json"]
    assert [p.name for p in tmp_path.iterdir()] == ["new"]  # no temporary folder left

    failed = tmp_path / "failed"
    with pytest.raises(TypeError):
        write_plan_files(failed, {"a.txt": "1", "b.txt": object()})
    assert not failed.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["new"]


def test_existing_folder_gets_plan_json_last(tmp_path):
    out = tmp_path / "old"
    write_plan_files(out, {"a.txt": "old", "plan.json": '{"old": 1}'})
    write_plan_files(out, {"a.txt": "new", "plan.json": '{"new": 1}'})
    assert (out / "a.txt").read_text() == "new"
    assert json.loads((out / "plan.json").read_text()) == {"new": 1}


def test_a_kill_at_any_step_of_a_replacement_leaves_the_old_or_the_new_plan(tmp_path):
    out = tmp_path / "plan"
    proc = subprocess.run(
        [sys.executable, str(HERE / "kill_writer.py"), str(out), "old"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    records = json.loads(proc.stdout)
    killed = [r for r in records if r["killed"]]
    assert len(killed) >= 10  # every file-system step of the replacement was a kill point
    assert all(r["state"] in ("old", "new") for r in records), records
    assert {"old", "new"} <= {r["state"] for r in killed}  # kills before and after the swap
    assert not records[-1]["killed"] and records[-1]["state"] == "new"
    assert records[-1]["leftovers"] == []  # a completed run leaves no temporary folder


def test_the_cli_killed_at_random_moments_leaves_a_complete_plan(tmp_path, run_cli):
    """The real command, SIGKILLed after random delays: whatever moment the kill hits (the
    machine may be loaded: every outcome but a mix is allowed), the folder holds one complete plan."""
    out = tmp_path / "o"
    goal = tmp_path / "goal.toml"
    goal.write_text("q_deg = [" + ", ".join(["10.0"] * 24) + "]\n")
    base = [sys.executable, "-m", "smsrs_plan.cli", "plan", "--from", "current", "--out", str(out)]
    assert run_cli(*base[3:], "--to", "current").returncode == 0
    first = json.loads((out / "plan.json").read_text())
    t0 = time.perf_counter()
    assert run_cli(*base[3:], "--to", str(goal)).returncode == 0
    duration = time.perf_counter() - t0
    rng = random.Random(13)
    for k in range(4):
        to = str(goal) if k % 2 else "current"
        proc = subprocess.Popen(
            [*base, "--to", to], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        try:
            proc.wait(timeout=rng.uniform(0.5, 1.0) * duration)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
        doc = json.loads((out / "plan.json").read_text())
        assert sorted(p.name for p in out.iterdir()) == sorted(doc["files"])
        assert doc["goal"]["name"] in ("current", "goal") and set(PLAN_FILES) <= set(doc["files"])
    assert first["goal"]["name"] == "current"
    assert run_cli(*base[3:], "--to", "current").returncode == 0
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def _race_child(out, tag):
    pid = os.fork()
    if pid == 0:
        try:
            write_plan_files(out, plan_files(tag))
            os._exit(0)
        except BaseException:
            os._exit(1)
    return pid


def test_racing_writers_each_put_a_complete_plan_in_place(tmp_path):
    out = tmp_path / "race"
    pids = [_race_child(out, f"w{k}") for k in range(16)]
    codes = [os.waitpid(pid, 0)[1] for pid in pids]
    assert codes == [0] * 16  # nobody crashes (no "Directory not empty")
    assert state(out) in {f"w{k}" for k in range(16)}  # the last to finish wins, complete
    assert [p.name for p in tmp_path.iterdir()] == ["race"]


def test_stale_temporary_folders_of_dead_runs_are_removed(tmp_path):
    out = tmp_path / "p"
    dead = tmp_path / ".p.smsrs-tmp-999999999-abcd"  # no such pid
    alive = tmp_path / f".p.smsrs-tmp-{os.getpid()}-efgh"  # a run still writing
    dead.mkdir()
    alive.mkdir()
    write_plan_files(out, plan_files("x"))
    assert not dead.exists() and alive.exists() and state(out) == "x"


def test_a_folder_of_other_things_is_never_replaced(tmp_path):
    precious = tmp_path / "home"
    precious.mkdir()
    (precious / "thesis.tex").write_text("years of work")
    with pytest.raises(OutputError, match="thesis.tex"):
        check_plan_dir(precious)
    with pytest.raises(OutputError):
        write_plan_files(precious, plan_files("x"))
    assert (precious / "thesis.tex").read_text() == "years of work"


@pytest.mark.parametrize(
    "setup", ["file", "under_file", "dangling", "long", "plan_json_dir", "other_files"]
)
def test_a_bad_out_fails_in_milliseconds_with_exit_4(tmp_path, setup, capsys):
    (tmp_path / "f").write_text("x")
    out = {
        "file": tmp_path / "f",
        "under_file": tmp_path / "f" / "o",
        "dangling": tmp_path / "link",
        "long": tmp_path / ("y" * 300),
        "plan_json_dir": tmp_path / "p",
        "other_files": tmp_path / "q",
    }[setup]
    if setup == "dangling":
        os.symlink(tmp_path / "nowhere", out)
    if setup == "plan_json_dir":
        (out / "plan.json").mkdir(parents=True)
    if setup == "other_files":
        out.mkdir()
        (out / "notes.txt").write_text("mine")
    before = sorted(p.name for p in tmp_path.rglob("*"))
    t0 = time.perf_counter()
    code = cli.main(["plan", "--from", "current", "--to", "case1", "--out", str(out)])
    assert code == cli.EXIT_OUTPUT
    assert time.perf_counter() - t0 < 5  # before the solve (which takes seconds)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("smsrs-plan: cannot write output:")
    assert sorted(p.name for p in tmp_path.rglob("*")) == before  # nothing written


def test_bench_checks_its_out_before_running(tmp_path, capsys):
    (tmp_path / "f").write_text("x")
    t0 = time.perf_counter()
    assert cli.main(["bench", "--out", str(tmp_path / "f" / "b"), "--runs", "1"]) == cli.EXIT_OUTPUT
    assert time.perf_counter() - t0 < 5
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_a_write_that_fails_after_the_solve_is_exit_4(tmp_path, monkeypatch, capsys):
    """A full disk shows only when the files are written: still exit 4, one line, nothing left."""
    from smsrs_plan import writing as files

    def full(path, data):
        raise OSError(28, "No space left on device", str(path))

    monkeypatch.setattr(files, "write_atomic", full)
    out = tmp_path / "o"
    assert cli.main(["plan", "--from", "current", "--to", "current", "--out", str(out), "-q"]) == 4
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "No space left on device" in err[0]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "command", [["plan", "--from", "current", "--to", "case1"], ["bench", "--runs", "1"]]
)
def test_a_read_only_file_system_is_found_before_the_work(tmp_path, monkeypatch, capsys, command):
    """The tests may run as root, for whom chmod 555 is no obstacle: the probe folder's mkdir
    failing with EROFS stands for the read-only (or full) file system."""
    from smsrs_plan import writing as files

    def read_only(*args, **kwargs):
        raise OSError(30, "Read-only file system")

    monkeypatch.setattr(files.tempfile, "mkdtemp", read_only)
    t0 = time.perf_counter()
    assert cli.main([*command, "--out", str(tmp_path / "o")]) == cli.EXIT_OUTPUT
    assert time.perf_counter() - t0 < 5
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Read-only file system" in err[0]
