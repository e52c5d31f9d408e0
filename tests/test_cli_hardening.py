"""Issue 13: the command line's reproducers -- each crashed, hung or printed a block before.

Every run is a separate process; the answer must be a documented exit code, one line on stderr
for an error, and never a traceback.
"""

import json
import os
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from smsrs_plan import cli
from smsrs_plan.model.files import InputError, bundled_dir

DATA = Path(__file__).parent / "data"


def _case1_with(path_value):
    doc = tomllib.loads((bundled_dir() / "case1.toml").read_text())
    doc["chain"] = "smsrs9"
    path, value = path_value
    node = doc
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return json.dumps(doc)


# (name, file name, file text or None, argument list with {f} for the file) -> exit code
REPRODUCERS = [
    (
        "400-digit integer",
        "big.json",
        _case1_with((["targets", 0, "T_inertial_m", 0, 3], 10**400)),
        ["ik", "{f}"],
        2,
    ),
    (
        "5000-digit integer",
        "digits.json",
        '{"q_deg": [' + "9" * 5000 + "]}",
        ["plan", "--from", "{f}", "--to", "current"],
        2,
    ),
    (
        "arrays 5000 deep",
        "deep.json",
        '{"q_deg": ' + "[" * 5000 + "]" * 5000 + "}",
        ["plan", "--from", "{f}", "--to", "current"],
        2,
    ),
    (
        "translation 1e155 m",
        "far.json",
        _case1_with((["targets", 0, "T_inertial_m", 0, 3], 1e155)),
        ["ik", "{f}"],
        2,
    ),
    ("name of 251 characters", None, None, ["ik", "x" * 251], 2),
    (
        "file name with a newline",
        "a\nb.toml",
        "q_deg = [1]\n",
        ["plan", "--from", "{f}", "--to", "current"],
        2,
    ),
    ("--dt 1e-5", None, None, ["plan", "--from", "current", "--to", "current", "--dt", "1e-5"], 2),
    ("--dt 1e-9", None, None, ["plan", "--from", "current", "--to", "current", "--dt", "1e-9"], 2),
    ("--iterations 1e12", None, None, ["ik", "case1", "--iterations", "1000000000000"], 2),
    ("--runs 1e9", None, None, ["bench", "--runs", "1000000000"], 2),
    ("--algorithms bogus", None, None, ["bench", "--algorithms", "bogus", "--runs", "1"], 2),
    ("seed 10**30", None, None, ["ik", "case1", "--seed", str(10**30)], 2),
]


@pytest.mark.parametrize(
    "name, fname, text, args, code", REPRODUCERS, ids=[r[0] for r in REPRODUCERS]
)
def test_reproducers_exit_with_one_line(tmp_path, run_cli, name, fname, text, args, code):
    f = ""
    if fname is not None:
        f = tmp_path / fname
        f.write_text(text)
    argv = [a.replace("{f}", str(f)) for a in args]
    t0 = time.perf_counter()
    proc = (
        run_cli(*argv, "--out", str(tmp_path / "o"))
        if args[0] in ("plan", "bench")
        else run_cli(*argv)
    )
    assert proc.returncode == code, proc.stderr
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert time.perf_counter() - t0 < 60  # refused at once, not after a solve
    assert not (tmp_path / "o").exists()


def test_a_file_name_that_is_not_utf8_plans(tmp_path, capsys):
    name = os.fsdecode(b"goal-\xff\xfe.toml")  # what sys.argv holds for such a name
    (tmp_path / name).write_text("q_deg = [" + ", ".join(["5.0"] * 24) + "]\n")
    out = tmp_path / "o"
    assert (
        cli.main(["plan", "--from", "current", "--to", str(tmp_path / name), "--out", str(out)])
        == 0
    )
    text = capsys.readouterr().out
    assert "goal-\\xff\\xfe" in text
    assert json.loads((out / "plan.json").read_text())["goal"]["name"] == "goal-\\xff\\xfe"


def test_touching_states_are_refused_at_load(tmp_path, run_cli):
    """One rule for touching: closer than bounds.STATE_CLEARANCE_M is refused in one line
    (before: accepted, then 50-83 s of path search and exit 3, even with no motion)."""
    touching = DATA / "touching_state.toml"
    t0 = time.perf_counter()
    for args in (
        ["--from", touching, "--to", touching],
        ["--from", "current", "--to", touching],
        ["--from", touching, "--to", "current"],
    ):
        proc = run_cli("plan", *args, "--out", tmp_path / "o")
        assert proc.returncode == 2 and "touch" in proc.stderr, proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1
    assert time.perf_counter() - t0 < 60


def test_a_state_the_rule_accepts_is_one_the_motion_check_leaves(tmp_path):
    near = DATA / "near_state.toml"
    for start, goal in ((near, near), (near, "current"), ("current", near)):
        out = tmp_path / f"o{len(list(tmp_path.iterdir()))}"
        assert (
            cli.main(
                [
                    "plan",
                    "--from",
                    str(start),
                    "--to",
                    str(goal),
                    "--out",
                    str(out),
                    "-q",
                    "--clearance-margin-m",
                    "0",
                    "--no-animation",
                ]
            )
            == 0
        )
        doc = json.loads((out / "plan.json").read_text())
        assert doc["collision_free_certified"] and doc["direct_segment_collision_free"]


def test_samples_are_bounded():
    from smsrs_plan.model.chain import load_chain
    from smsrs_plan.planning.timing.trajectory import plan_trajectory

    chain = load_chain()
    W = np.vstack([np.zeros(24), np.full(24, 1.0)])
    with pytest.raises(InputError, match="--dt"):
        plan_trajectory(W, chain, dt_s=0.001, max_samples=1000)
    assert plan_trajectory(W, chain, dt_s=0.1).t_s.size < 1000


def test_help_states_the_name_rule(run_cli):
    text = run_cli("plan", "--help").stdout
    assert "bundled name" in text and "./case1" in text
