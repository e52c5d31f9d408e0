"""planning/output/scenes.py and drawers.py: the scenes of a plan's pictures, drawn in this
process or by the drawers."""

import json
import os
import pickle
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

from smsrs_plan.planning.output import drawers, scenes
from smsrs_plan.planning.pipeline import plan


@pytest.fixture(scope="module")
def short_plan(tmp_path_factory):
    goal = tmp_path_factory.mktemp("render") / "bent.json"
    q = [0.0] * 24
    q[0], q[13] = 6.0, -5.0
    goal.write_text(json.dumps({"chain": "smsrs9", "q_deg": q}))
    return plan("current", goal)


@pytest.fixture
def running_drawers(monkeypatch):
    monkeypatch.delenv("SMSRS_PLAN_DRAWERS", raising=False)
    drawers.stop_drawers()
    yield drawers.start_drawers()
    drawers.stop_drawers()


def test_the_drawers_give_the_bytes_this_process_draws(short_plan, running_drawers, film_name):
    assert running_drawers == 2  # this machine has two cores or more
    by_drawers = drawers.render_files(short_plan)
    drawers.stop_drawers()
    here = drawers.render_files(short_plan)
    assert list(by_drawers) == ["configuration.png", "trajectory.png", film_name]
    assert by_drawers == here
    without_film = drawers.render_files(short_plan, animation=False)
    assert list(without_film) == ["configuration.png", "trajectory.png"]
    assert without_film["trajectory.png"] == here["trajectory.png"]


def test_a_lost_drawer_is_replaced_by_this_process(short_plan, running_drawers):
    expected = drawers.render_files(short_plan, animation=False)  # both drawers said their pid
    for drawer in drawers._drawers:
        os.kill(drawer.pid, signal.SIGKILL)
    time.sleep(0.2)
    assert drawers.render_files(short_plan, animation=False) == expected
    assert drawers._drawers == []  # not trusted any more: the pictures are drawn here


def test_no_drawers_when_the_environment_says_so(monkeypatch):
    drawers.stop_drawers()
    monkeypatch.setenv("SMSRS_PLAN_DRAWERS", "0")
    assert drawers.start_drawers() == 0


def test_a_drawing_error_is_raised_here_with_its_message(short_plan, running_drawers):
    scene = scenes.trajectory_scene(short_plan)
    del scene["t_s"]
    with pytest.raises(RuntimeError, match="drawing trajectory: AttributeError: t_s"):
        drawers._draw_jobs(iter([("trajectory", scene)]), animation=False)


def test_warnings_of_a_drawer_reach_the_caller(short_plan, running_drawers):
    scene = scenes.configuration_scene(short_plan)
    scene["title"] = "a title with a missing glyph \U0001f6f0"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        drawers._draw_jobs(iter([("configuration", scene)]), animation=True)
    assert any("Glyph" in str(w.message) for w in caught)


def test_scenes_are_plain_data_and_drawing_needs_no_solver(short_plan, tmp_path, film_name):
    """The drawers import matplotlib and Pillow, never casadi: a scene unpickles and draws in a
    process that has not imported the model."""
    path = tmp_path / "scenes.pkl"
    made = {
        "trajectory": scenes.trajectory_scene(short_plan),
        "configuration": scenes.configuration_scene(short_plan),
        "film": scenes.film_scene(short_plan),
    }
    path.write_bytes(pickle.dumps(made))
    code = (
        "import pickle, sys; from smsrs_plan.planning.output import drawers; "
        f"scenes = pickle.load(open({str(path)!r}, 'rb')); "
        "names = [drawers._draw(k, s)[0] for k, s in scenes.items()]; "
        "print(names, 'casadi' in sys.modules, 'smsrs_plan.model.kinematics' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split("]")[1].split() == ["False", "False"], out.stdout
    assert f"'{film_name}'" in out.stdout


def test_the_drawers_import_this_smsrs_plan():
    """The drawer's module path starts with the folder holding this very package."""
    assert (drawers.PACKAGE_ROOT / "smsrs_plan" / "__init__.py").is_file()
    assert drawers.PACKAGE_ROOT / "smsrs_plan" == Path(drawers.__file__).resolve().parents[2]
