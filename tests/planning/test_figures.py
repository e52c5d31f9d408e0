"""planning/figures.py: the plan's two figures, drawn with matplotlib's object API."""

import struct
import subprocess
import sys

import pytest

from smsrs_plan import plan
from smsrs_plan.planning.figures import (CONFIGURATION_SIZE_PX, TRAJECTORY_SIZE_PX,
                                         configuration_figure, png_bytes, trajectory_figure)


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
    code = ("import sys, matplotlib; raw = lambda: dict.__getitem__(matplotlib.rcParams, 'backend'); "
            "b = raw(); import smsrs_plan.planning.figures, smsrs_plan.bench.figures; "
            "print('matplotlib.pyplot' in sys.modules, raw() == b)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True"]
