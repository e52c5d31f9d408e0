"""planning/figures.py: the plan's two figures, drawn with matplotlib's object API."""

import json
import struct
import subprocess
import sys

import numpy as np
import pytest
from matplotlib.colors import to_rgb

from smsrs_plan import plan
from smsrs_plan.planning.output import figures
from smsrs_plan.planning.output.figures import CONFIGURATION_SIZE_PX, TRAJECTORY_SIZE_PX, png_bytes
from smsrs_plan.planning.output.scenes import configuration_scene, trajectory_scene


def configuration_figure(res):
    return figures.configuration_figure(configuration_scene(res))


def trajectory_figure(res):
    return figures.trajectory_figure(trajectory_scene(res))


@pytest.fixture(scope="module")
def small_plan(tmp_path_factory):
    goal = tmp_path_factory.mktemp("states") / "goal.toml"
    q_deg = [0.0] * 24
    q_deg[3], q_deg[20] = 30.0, 10.0
    goal.write_text(f"q_deg = {q_deg}\n")
    return plan("current", goal)


def _size(png):
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", png[16:24])


def test_configuration_figure(small_plan):
    fig = configuration_figure(small_plan)
    assert len(fig.axes) == 2 and all(ax.name == "3d" for ax in fig.axes)
    assert _size(png_bytes(fig)) == CONFIGURATION_SIZE_PX


def test_trajectory_figure(small_plan):
    fig = trajectory_figure(small_plan)
    assert len(fig.axes) >= 3
    assert _size(png_bytes(fig)) == TRAJECTORY_SIZE_PX
    assert fig.axes[0].lines  # joint curves are drawn


def test_figures_import_no_pyplot_and_change_no_backend():
    # the raw rcParams entry: reading rcParams["backend"] would resolve (and import) a backend
    code = (
        "import sys, matplotlib; raw = lambda: dict.__getitem__(matplotlib.rcParams, 'backend'); "
        "b = raw(); import smsrs_plan.planning.output.figures, smsrs_plan.bench.figures; "
        "print('matplotlib.pyplot' in sys.modules, raw() == b)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True"]


# what the figures show: a side at rest is not noise, both 3D panels share a scale, velocity and
# acceleration are drawn, every joint its own colour, position-only targets have no frames


@pytest.fixture(scope="module")
def side_a_only(tmp_path_factory):
    goal = tmp_path_factory.mktemp("fig") / "bent_a.json"
    q = [0.0] * 24
    q[0], q[4] = 20.0, 10.0
    goal.write_text(json.dumps({"chain": "smsrs9", "q_deg": q}))
    return plan("current", goal, base_attitude="free")  # side b at rest


def test_a_side_at_rest_is_drawn_on_a_fixed_span_and_says_so(side_a_only):
    fig = trajectory_figure(side_a_only)
    titles = [ax.get_title() for ax in fig.axes]
    assert "side a" in titles and "side b: does not move" in titles
    for ax in fig.axes:
        if ax.get_ylabel().startswith("side b"):
            lo, hi = ax.get_ylim()
            assert hi - lo >= 0.5  # not autoscaled to the rounding noise of a joint at rest


def test_angle_velocity_and_acceleration_panels_for_each_side(side_a_only):
    labels = {ax.get_ylabel() for ax in trajectory_figure(side_a_only).axes}
    for side in "ab":
        assert {
            f"side {side} angle (deg)",
            f"side {side} velocity (deg/s)",
            f"side {side} acceleration (deg/s²)",
        } <= labels
    assert "clearance (mm)" in labels


def test_twelve_joints_of_a_side_have_twelve_colours(side_a_only):
    ax = next(
        a for a in trajectory_figure(side_a_only).axes if a.get_ylabel() == "side a angle (deg)"
    )
    colours = {
        tuple(np.round(to_rgb(line.get_color()), 6))
        for line in ax.get_lines()
        if line.get_label().startswith("qa")
    }
    assert len(colours) == 12


def test_start_and_goal_panels_have_one_scale(side_a_only):
    fig = configuration_figure(side_a_only)
    spans = [[np.ptp(getattr(ax, f"get_{a}lim")()) for a in "xyz"] for ax in fig.axes]
    np.testing.assert_allclose(spans[0], spans[1])


def test_position_task_draws_target_points_not_frames(tmp_path):
    case = tmp_path / "pos.toml"
    case.write_text(
        'name = "pos"\nchain = "smsrs9"\nerror = "position"\n'
        '[[targets]]\nmodule = "a4"\nT_inertial_m = [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\n'
        '[[targets]]\nmodule = "b4"\n'
        "T_inertial_m = [[1,0,0,1.5],[0,1,0,-1.0],[0,0,1,0.8],[0,0,0,1]]\n"
    )
    res = plan("current", case, iterations=150)
    goal = configuration_figure(res).axes[1]
    assert not [
        ln for ln in goal.get_lines() if ln.get_linestyle() == "--"
    ]  # no dashed target frame
    assert len(goal.collections) > 9  # the 9 cubes and the target crosses
    legend = [t.get_text() for t in configuration_figure(res).legends[0].get_texts()]
    assert any("target position" in t for t in legend) and not any("frame" in t for t in legend)


@pytest.mark.parametrize("which", ["configuration", "trajectory"])
def test_a_prepared_layout_draws_the_same_picture(side_a_only, which):
    """A drawer fills a layout it prepared while the plan was computed (its tick objects made,
    or drawn once): the same PNG as a new figure's."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from smsrs_plan.planning.output import drawers

    scene = (configuration_scene if which == "configuration" else trajectory_scene)(side_a_only)
    draw = getattr(figures, f"{which}_figure")
    drawn_once = getattr(figures, f"{which}_layout")()
    FigureCanvasAgg(drawn_once).draw()
    expected = png_bytes(draw(scene))
    assert png_bytes(draw(scene, layout=drawn_once)) == expected
    assert png_bytes(draw(scene, layout=drawers._prepare(which))) == expected
