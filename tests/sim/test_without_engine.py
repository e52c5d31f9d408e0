"""smsrs-plan simulate where MuJoCo cannot be imported: exit 2 in one line saying how to get it
(it was exit 70, "internal error: ImportError"). Runs whether MuJoCo is installed or not."""

import sys

import pytest

from smsrs_plan import cli
from smsrs_plan.sim.mujoco import EngineMissing, simulate_plan


def test_simulate_without_mujoco_is_exit_2_in_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco raises ImportError
    assert cli.main(["simulate", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        "smsrs-plan: error: simulate: needs MuJoCo (it is not installed): "
        "pip install 'smsrs-plan[sim]'"
    )


def test_the_api_raises_an_import_error_naming_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(ImportError, match=r"smsrs-plan\[sim\]") as caught:
        simulate_plan(tmp_path)
    assert isinstance(caught.value, EngineMissing)
