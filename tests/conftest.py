"""Fixtures shared by every test folder (tests/<subpackage>/ mirrors smsrs_plan/<subpackage>/)."""

import os
import signal
import subprocess
import sys
import warnings

import numpy as np
import pytest

# The interrupt tests send SIGINT to the programs they start and expect Ctrl-C's behaviour. A shell
# without job control (a script, `make test &`, nohup) starts its background commands with SIGINT
# ignored, and an ignored signal stays ignored across exec: every program the tests started would
# ignore the interrupt (found when .ci/run ran in the background). A handler of our own is reset to
# the default at exec, so the programs started here get Ctrl-C as a terminal gives it.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session", autouse=True)
def _private_compile_cache(tmp_path_factory):
    """Compiled fitness libraries go to a folder of this test session, not the user's cache
    (subprocesses started by the tests inherit it)."""
    old = os.environ.get("SMSRS_PLAN_CACHE")
    os.environ["SMSRS_PLAN_CACHE"] = str(tmp_path_factory.mktemp("compile-cache"))
    yield
    if old is None:
        os.environ.pop("SMSRS_PLAN_CACHE", None)
    else:
        os.environ["SMSRS_PLAN_CACHE"] = old


def _load_quiet(name, chain=None):
    """load_case without the SO(3)-projection warnings the paper's printed targets trigger."""
    from smsrs_plan import load_case

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_case(name, chain)


@pytest.fixture(scope="session")
def load_quiet():
    return _load_quiet


@pytest.fixture(scope="session")
def chain():
    from smsrs_plan import load_chain

    return load_chain("smsrs9")


@pytest.fixture(scope="session")
def cases(chain):
    return {name: _load_quiet(name, chain) for name in ("case1", "case2", "case3", "contact")}


@pytest.fixture(scope="session")
def run_cli():
    """``run_cli(*args, cwd=None)``: the command line as a separate process."""

    def run(*args, cwd=None):
        return subprocess.run(
            [sys.executable, "-m", "smsrs_plan.cli", *map(str, args)],
            capture_output=True,
            text=True,
            cwd=cwd,
        )

    return run


@pytest.fixture(scope="session")
def single_joint_duration():
    """The time-optimal rest-to-rest duration of one joint alone (1-DoF ruckig)."""
    from ruckig import InputParameter, Ruckig, Trajectory

    def duration(q0, q1, v, a, j):
        inp = InputParameter(1)
        inp.current_position, inp.target_position = [q0], [q1]
        inp.current_velocity = inp.current_acceleration = [0.0]
        inp.target_velocity = inp.target_acceleration = [0.0]
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
        traj = Trajectory(1)
        Ruckig(1).calculate(inp, traj)
        return traj.duration

    return duration


@pytest.fixture(scope="session")
def assert_within_limits():
    """Sampled values and finite differences (mean values over each step) against the limits."""

    def check(tr, chain, rel=1e-9):
        v, a, j = chain.velocity_max_rad_s, chain.acceleration_max_rad_s2, chain.jerk_max_rad_s3
        dt = np.diff(tr.t_s)[:, None]
        assert np.all(dt > 0)
        assert np.all(tr.q_rad >= chain.q_min_rad - 1e-12)
        assert np.all(tr.q_rad <= chain.q_max_rad + 1e-12)
        assert np.all(np.abs(tr.qd_rad_s) <= v * (1 + rel))
        assert np.all(np.abs(tr.qdd_rad_s2) <= a * (1 + rel))
        assert np.all(np.abs(np.diff(tr.q_rad, axis=0)) / dt <= v * (1 + rel) + 1e-12)
        assert np.all(np.abs(np.diff(tr.qd_rad_s, axis=0)) / dt <= a * (1 + rel) + 1e-12)
        assert np.all(np.abs(np.diff(tr.qdd_rad_s2, axis=0)) / dt <= j * (1 + rel) + 1e-9)

    return check


@pytest.fixture(scope="session")
def film_name():
    """The film of a plan folder on this machine: ``animation.mp4`` when matplotlib finds
    ffmpeg, else ``animation.gif`` (output/film.py)."""
    from matplotlib import animation

    return "animation.mp4" if animation.writers.is_available("ffmpeg") else "animation.gif"
