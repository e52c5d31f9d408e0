"""Ctrl-C of a long bench (issue 25 item 8): exit 130 at once whatever --jobs, no run reported
after the signal, no worker left running, nothing written. Before, leaving the process pool
waited for every running run: `bench --runs 1000 --iterations 100000 --jobs 16` exited 75-129 s
after the signal and logged runs that finished meanwhile. The deadline below is a hang detector
(such runs take minutes); the 5 s goal is measured by benchmarks/fuzz.py (bench_interrupt)."""

import os
import signal
import subprocess
import sys
import threading
import time

import pytest

HANG_S = 60


def _lines(stream, sink, t0):
    for raw in iter(stream.readline, b""):
        sink.append((time.monotonic() - t0, raw.decode("utf-8", "replace").rstrip("\n")))


def _group_alive(pgid):
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.mark.parametrize("jobs", [1, 4])
def test_ctrl_c_of_a_long_bench_exits_130_at_once(tmp_path, jobs):
    argv = ["bench", "--runs", "1000"]  # the paper's cases and algorithms
    argv += ["--iterations", "100000", "--jobs", str(jobs), "--out", "b"]
    t0 = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "smsrs_plan", *argv],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    err: list = []
    reader = threading.Thread(target=_lines, args=(proc.stderr, err, t0))
    reader.start()
    try:
        while len([line for _, line in err if "IK of" in line]) < min(jobs, 2):
            assert proc.poll() is None and time.monotonic() - t0 < 120, err
            time.sleep(0.05)
        time.sleep(1.0)  # the runs are under way
        signalled = time.monotonic() - t0
        os.killpg(proc.pid, signal.SIGINT)
        code = proc.wait(timeout=HANG_S)
    finally:
        if _group_alive(proc.pid):
            time.sleep(1.0)
            left = _group_alive(proc.pid)
            os.killpg(proc.pid, signal.SIGKILL)
        else:
            left = False
        proc.wait()
        reader.join(10)
    assert code == 130
    assert not left, "processes of the bench left running after its exit"
    assert err[-1][1] == "smsrs-plan: interrupted", err[-3:]
    after = [line for t, line in err[:-1] if t > signalled + 0.25]  # read 0.25 s after: said after
    assert after == [], after
    assert proc.stdout.read() == b"" and not (tmp_path / "b").exists()
