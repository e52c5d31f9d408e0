"""planning/outputs.py: the CSV and plan.json of a plan, and all-or-nothing writing."""

import csv
import io
import json

import numpy as np
import pytest

from smsrs_plan import plan
from smsrs_plan.planning.outputs import (PLAN_FILES, plan_document, trajectory_csv,
                                         write_plan_files)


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
    assert tr.duration_s <= float(rows[-1]["t_s"]) < tr.duration_s + tr.dt_s  # regular grid, at rest
    np.testing.assert_allclose([float(r["qa1_qd_deg_s"]) for r in rows],
                               np.degrees(tr.qd_rad_s[:, 0]), rtol=1e-15)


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
    write_plan_files(out, {"a.txt": "old", "plan.json": "{\"old\": 1}"})
    write_plan_files(out, {"a.txt": "new", "plan.json": "{\"new\": 1}"})
    assert (out / "a.txt").read_text() == "new"
    assert json.loads((out / "plan.json").read_text()) == {"new": 1}
