"""`smsrs-plan plan`: the files it writes, the PNGs, the summary, and its errors (exit 2 and 3)."""

import csv
import json
import struct
from pathlib import Path

import numpy as np
import pytest

from smsrs_plan import cli
from smsrs_plan.planning.output.figures import CONFIGURATION_SIZE_PX, TRAJECTORY_SIZE_PX
from smsrs_plan.planning.paths import pathopt

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(__file__).resolve().parents[1] / "data"

FAST = ["--iterations", "150", "--no-animation"]  # the film is tested by case1_run alone


def png_size(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


@pytest.fixture(scope="module")
def case1_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("plan") / "case1"
    code = cli.main(
        ["plan", "--from", "current", "--to", "case1", "--out", str(out), "--iterations", "150"]
    )
    return code, out


def test_writes_the_six_files(case1_run, film_name):
    code, out = case1_run
    assert code == 0
    names = sorted(
        [film_name, "configuration.png", "plan.html", "plan.json", "trajectory.csv",
         "trajectory.png"]
    )  # fmt: skip
    assert sorted(p.name for p in out.iterdir()) == names
    assert sorted(json.loads((out / "plan.json").read_text())["files"]) == names
    data = (out / film_name).read_bytes()
    if film_name == "animation.gif":
        assert data[:6] == b"GIF89a"
    else:
        assert data[4:8] == b"ftyp"  # an MP4's first box


def test_no_animation_skips_the_film(tmp_path, film_name):
    out = tmp_path / "still"
    assert cli.main(["plan", "--from", "current", "--to", "case3", "--out", str(out), *FAST]) == 0
    assert not {p.name for p in out.iterdir()} & {"animation.gif", "animation.mp4"}
    assert film_name not in json.loads((out / "plan.json").read_text())["files"]


def test_pngs_are_images_of_the_expected_size(case1_run):
    _, out = case1_run
    assert png_size(out / "configuration.png") == CONFIGURATION_SIZE_PX
    assert png_size(out / "trajectory.png") == TRAJECTORY_SIZE_PX
    for name in ("configuration.png", "trajectory.png"):
        assert (out / name).stat().st_size > 20_000  # drawn, not blank


def test_csv_columns_and_values(case1_run, chain):
    _, out = case1_run
    text = (out / "trajectory.csv").read_text()
    with open(out / "trajectory.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    header, data = rows[0], np.array(rows[1:], dtype=float)
    assert header[0] == "t_s" and len(header) == 1 + 4 * 24 + 4
    assert header[1:5] == ["qa1_q_deg", "qa1_qd_deg_s", "qa1_qdd_deg_s2", "qa1_qddd_deg_s3"]
    assert header[-8:-4] == ["qb12_q_deg", "qb12_qd_deg_s", "qb12_qdd_deg_s2", "qb12_qddd_deg_s3"]
    assert header[-4:] == ["base_qw", "base_qx", "base_qy", "base_qz"]
    np.testing.assert_allclose(np.linalg.norm(data[:, -4:], axis=1), 1.0, atol=1e-12)
    doc = json.loads((out / "plan.json").read_text())
    q = data[:, 1:97:4]
    np.testing.assert_array_equal(q[0], doc["start"]["q_deg"])
    np.testing.assert_allclose(q[-1], doc["ik"]["q_deg"], rtol=0, atol=1e-12)
    assert doc["duration_s"] <= data[-1, 0] < doc["duration_s"] + doc["dt_s"]
    np.testing.assert_allclose(np.diff(data[:, 0]), doc["dt_s"], rtol=0, atol=1e-12)  # regular
    assert [r[0] for r in rows[1:5]] == ["0.0", "0.1", "0.2", "0.3"]  # shortest form
    assert "0.10000000000000001" not in text
    assert np.all(np.abs(data[:, 2:97:4]) <= np.degrees(chain.velocity_max_rad_s) * (1 + 1e-9))
    jerk = data[:, 4:97:4]
    assert np.all(np.abs(jerk) <= np.degrees(chain.jerk_max_rad_s3) * (1 + 1e-9))
    assert np.abs(jerk).max() > 0 and not jerk[-1].any()
    assert "frame of `from`" in doc["units_and_frames"]["ik.pairs"]


def test_plan_json_content(case1_run):
    _, out = case1_run
    doc = json.loads((out / "plan.json").read_text())
    for key in (
        "start",
        "goal",
        "ik",
        "duration_s",
        "min_clearance_m",
        "segments",
        "limits",
        "seed",
        "versions",
        "ik_select",
        "joint_motion_deg",
    ):
        assert key in doc
    assert doc["ik"]["case"] == "case1" and doc["ik"]["success"]
    assert set(doc["ik"]) >= {"q_deg", "fitness", "pairs", "collision_free", "min_clearance_m"}
    assert doc["ik_select"]["mode"] == "nearest"
    assert doc["collision_free_certified"] and doc["min_clearance_m"] > 0
    assert doc["segments"] == len(doc["waypoints_q_deg"]) - 1
    assert doc["limits"]["velocity_max_deg_s"] == pytest.approx([10.0] * 24)
    assert {"ruckig", "casadi", "numpy", "matplotlib"} <= set(doc["versions"])


def test_summary_and_json_on_stdout(tmp_path, capsys):
    out = tmp_path / "o"
    assert cli.main(["plan", "--from", "current", "--to", "case3", "--out", str(out), *FAST]) == 0
    text = capsys.readouterr().out
    assert "joint motion" in text and "clearance" in text and str(out) in text
    assert (
        cli.main(["plan", "--from", "current", "--to", "case3", "--out", str(out), "--json", *FAST])
        == 0
    )
    printed = json.loads(capsys.readouterr().out)
    assert printed == json.loads((out / "plan.json").read_text())


def test_default_out_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert (
        cli.main(
            [
                "plan",
                "--from",
                "current",
                "--to",
                str(DATA / "crossing_goal.toml"),
                "--no-animation",
            ]
        )
        == 0
    )
    assert (tmp_path / "out" / "current-to-crossing_goal" / "plan.json").is_file()


def test_no_path_exits_3_and_writes_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(pathopt, "KNOT_COUNTS", ())
    out = tmp_path / "nothing"
    code = cli.main(
        [
            "plan",
            "--from",
            str(DATA / "crossing_start.toml"),
            "--to",
            str(DATA / "crossing_goal.toml"),
            "--out",
            str(out),
            "--path",
            "pathopt",
        ]
    )
    assert code == 3
    assert "no collision-free path" in capsys.readouterr().err
    assert not out.exists() and not list(tmp_path.iterdir())


def test_rewrite_replaces_an_old_plan(tmp_path):
    out = tmp_path / "again"
    out.mkdir()
    (out / "plan.json").write_text("{}")
    args = [
        "plan",
        "--from",
        str(DATA / "crossing_goal.toml"),
        "--to",
        "current",
        "--out",
        str(out),
        "--no-animation",
    ]
    assert cli.main(args) == 0
    assert json.loads((out / "plan.json").read_text())["goal"]["name"] == "current"


@pytest.mark.parametrize(
    "args, message",
    [
        (["--from", "no_such_state", "--to", "case1"], "no such"),
        (["--from", "current", "--to", "case1", "--chain", "no_such_chain"], "no such chain"),
        (["--from", str(ROOT / "cases" / "smsrs9.toml"), "--to", "case1"], "state file"),
    ],
)
def test_bad_input_exits_2(tmp_path, capsys, args, message):
    out = tmp_path / "x"
    assert cli.main(["plan", *args, "--out", str(out), *FAST]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("smsrs-plan: error:") and message in err[0]
    assert not out.exists()


def test_colliding_start_exits_2(tmp_path, capsys):
    bad = tmp_path / "folded.json"
    q = [0.0] * 24
    q[0] = q[12] = 90.0
    bad.write_text(json.dumps({"q_deg": q}))
    assert (
        cli.main(["plan", "--from", str(bad), "--to", "case1", "--out", str(tmp_path / "x")]) == 2
    )
    err = capsys.readouterr().err
    assert "folded.json: q_deg:" in err and "overlap" in err and "Traceback" not in err


def test_bad_dt_exits_2(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["plan", "--from", "current", "--to", "case1", "--dt", "0"])
    assert exc.value.code == 2
    assert "--dt" in capsys.readouterr().err
