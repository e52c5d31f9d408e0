"""Issue 20 (second hardening campaign): the command line's reproducers, each a separate process.

Every answer is a documented exit code, one line on stderr for an error, no traceback and no
"Exception ignored" noise, nothing written on failure; Ctrl-C is exit 130 at any moment.
"""

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import tomllib
from pathlib import Path

import pytest

from smsrs_plan import interrupts
from smsrs_plan.model.files import bundled_dir
from smsrs_plan.writing import name_as_file_part

DATA = Path(__file__).parent / "data"
CLI = [sys.executable, "-m", "smsrs_plan.cli"]


def _one_clean_line(proc, code):
    assert proc.returncode == code, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr and "Exception ignored" not in proc.stderr
    return lines[0]


# --- standard output -----------------------------------------------------------------------


def test_standard_output_full_or_closed_is_exit_4_in_one_line(tmp_path):
    with open("/dev/full", "w") as full:
        proc = subprocess.run(
            [*CLI, "ik", "case1", "--json", "-q"], stdout=full, stderr=-1, text=True
        )
    assert "standard output: cannot be written (No space left" in _one_clean_line(proc, 4)
    proc = subprocess.run([*CLI, "ik", "case1", "-q"], stdout=subprocess.DEVNULL, stderr=-1)
    assert proc.returncode == 0
    closed = subprocess.run(  # the shell's >&-: no stdout at all
        f"exec {' '.join(CLI)} ik case1 -q >&-", shell=True, capture_output=True, text=True
    )
    assert "standard output: is closed" in _one_clean_line(closed, 4)


def test_a_reader_that_went_away_is_exit_4_without_noise():
    r, w = os.pipe()
    os.close(r)  # the pipe's reader is gone (| head -c1 that has exited)
    proc = subprocess.run([*CLI, "ik", "case1", "--json", "-q"], stdout=w, stderr=-1, text=True)
    os.close(w)
    assert "Broken pipe" in _one_clean_line(proc, 4)


# --- output folders ------------------------------------------------------------------------


def test_out_dot_and_out_link_fail_before_planning(tmp_path):
    (tmp_path / "real").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "real")
    for out, why in ((".", "names no folder of its own"), ("link", "is a symbolic link")):
        t0 = time.perf_counter()
        proc = subprocess.run(
            [*CLI, "plan", "--from", "current", "--to", "case1", "--out", out],
            cwd=tmp_path,
            capture_output=True,
            text=True,
        )
        assert why in _one_clean_line(proc, 4)
        assert time.perf_counter() - t0 < 30  # refused at once: the IK of case1 was not solved
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "real"]
    assert list((tmp_path / "real").iterdir()) == []


def test_a_plan_json_name_never_becomes_a_path(tmp_path):
    """goal.name / start.name with / or .. stay inside out/ (default_plan_dir)."""
    from types import SimpleNamespace

    from smsrs_plan.planning.output.files import default_plan_dir

    for start, goal in (("../../etc", "x"), ("a/b", "/abs"), ("..", "."), ("ok", "é x\n")):
        res = SimpleNamespace(start=SimpleNamespace(name=start), goal=SimpleNamespace(name=goal))
        path = default_plan_dir(res)
        assert path.parent == Path("out") and "/" not in path.name and not path.name.startswith(".")
    assert name_as_file_part("g" * 5000).encode() == b"g" * 100
    assert name_as_file_part("é" * 80) == "é" * 50  # cut at a character boundary (100 bytes)


# --- bounds ---------------------------------------------------------------------------------


def test_clearance_margin_and_long_names_are_bad_input(tmp_path):
    proc = subprocess.run(
        [*CLI, "ik", "case1", "--clearance-margin-m", "1e200"], capture_output=True, text=True
    )
    assert "--clearance-margin-m: must be <= 10, not 1e+200" in _one_clean_line(proc, 2)
    doc = tomllib.loads((bundled_dir() / "smsrs9.toml").read_text())
    doc["modules"][3]["name"] = "m" * 20_000
    (tmp_path / "long.json").write_text(json.dumps(doc))
    proc = subprocess.run(
        [*CLI, "ik", "case3", "--chain", str(tmp_path / "long.json")],
        capture_output=True,
        text=True,
    )
    assert "modules[3].name: must be at most 64 characters long, not 20000" in _one_clean_line(
        proc, 2
    )


def test_a_file_larger_than_its_kind_allows_is_refused_unread(tmp_path):
    huge = tmp_path / "huge.json"
    with open(huge, "wb") as fh:
        fh.truncate(64 << 30)  # 64 GiB, sparse: reading it would exhaust the memory
    t0 = time.perf_counter()
    proc = subprocess.run([*CLI, "ik", str(huge)], capture_output=True, text=True)
    line = _one_clean_line(proc, 2)
    assert "holds 68719476736 bytes, more than the 1048576 bytes of a case file" in line
    assert time.perf_counter() - t0 < 30


# --- the scheduler --------------------------------------------------------------------------


class _Listener:
    """A loopback listener that accepts and never answers (or answers garbage)."""

    def __init__(self, garbage: bool = False):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.port = self.sock.getsockname()[1]
        self.conns = []
        self.garbage = garbage
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(conn)
            if self.garbage:
                conn.sendall(b"\x00\x01garbage" * 64)

    def close(self):
        for c in self.conns:
            c.close()
        self.sock.close()


@pytest.mark.parametrize("kind", ["tls", "ucx", "{}", "[1,2]", "empty", "silent", "garbage"])
def test_scheduler_addresses_that_are_not_a_scheduler_are_bad_input(tmp_path, kind, monkeypatch):
    from smsrs_plan.cli import main

    monkeypatch.setattr("smsrs_plan.bench.cluster.CONNECT_TIMEOUT_S", 2)
    listener = None
    if kind in ("tls", "ucx"):
        address = f"{kind}://127.0.0.1:8786"
    elif kind in ("silent", "garbage"):
        listener = _Listener(garbage=kind == "garbage")
        address = f"tcp://127.0.0.1:{listener.port}"
    else:
        address = str(tmp_path / "scheduler.json")
        Path(address).write_text("" if kind == "empty" else kind)
    t0 = time.perf_counter()
    try:
        code = main(
            [
                "bench",
                "--cases",
                "case1",
                "--algorithms",
                "shcp",
                "--runs",
                "1",
                "-q",
                "--scheduler",
                address,
                "--out",
                str(tmp_path / "b"),
            ]
        )
    finally:
        if listener:
            listener.close()
    assert code == 2
    assert time.perf_counter() - t0 < 20  # the 2 s deadline holds (a silent one hung before)
    assert not (tmp_path / "b").exists()


# --- interrupts -----------------------------------------------------------------------------


def test_a_swallowed_interrupt_still_counts():
    """A SIGINT whose KeyboardInterrupt a library swallowed stays pending: check() raises."""
    with interrupts.handling():
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.1)
        except KeyboardInterrupt:
            pass  # what IPOPT or an OMPL callback does with it
        assert interrupts.pending()
        with pytest.raises(KeyboardInterrupt):
            interrupts.check()
    assert not interrupts.pending()
    interrupts.check()  # outside the command line's handling nothing is pending


@pytest.mark.parametrize("delay_s", [0.5, 1.5, 3.0])
def test_ctrl_c_during_a_detour_plan_is_130_with_nothing_written(tmp_path, delay_s):
    """Ctrl-C (SIGINT to the process group, as a terminal sends it) at a few moments of a plan
    whose straight segment collides (OMPL detour, its Python callbacks called from C++)."""
    proc = subprocess.Popen(
        [
            *CLI,
            "plan",
            "--from",
            str(DATA / "crossing_start.toml"),
            "--to",
            str(DATA / "crossing_goal.toml"),
            "--out",
            str(tmp_path / "o"),
        ],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    time.sleep(delay_s)
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    if proc.returncode == 0:  # finished before the signal (a fast machine): nothing to judge
        pytest.skip("the plan ended before the interrupt")
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "smsrs-plan: interrupted" and "Traceback" not in err
    assert out == "" and list(tmp_path.iterdir()) == []


def test_quiet_keeps_only_the_programs_own_lines_whatever_the_libraries_write():
    """--quiet at the root: CasADi's C++ warning (through Python's sys.stderr) and a C library's
    write to descriptor 2 are dropped, the program's own error line is kept; without --quiet
    both pass (as before), and after an interrupt only the program's lines do."""
    code = """
import os, casadi as ca
from smsrs_plan import cli, interrupts
x = ca.SX.sym("x")
s = ca.nlpsol("s", "ipopt", {"x": x, "f": ca.log(x)}, {"ipopt": {"print_level": 0, "sb": "yes"}, "print_time": False})
for quiet in (True, False):
    with cli._output_streams(quiet) as err:
        s(x0=-1)  # CasADi: WARNING(... NaN detected ...)
        os.write(2, b"C library line\\n")
        cli._say(err, f"smsrs-plan: error: own line, quiet={quiet}")
with interrupts.handling(), cli._output_streams(False) as err:
    try:
        os.kill(os.getpid(), 2)
        import time; time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    s(x0=-1)
    cli._say(err, "smsrs-plan: interrupted")
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    lines = proc.stderr.splitlines()
    assert proc.returncode == 0, proc.stderr
    quiet, loud, interrupted = lines[:1], lines[1:-1], lines[-1:]
    assert quiet == ["smsrs-plan: error: own line, quiet=True"]
    assert any("CasADi" in line and "NaN detected" in line for line in loud)
    assert "C library line" in loud and loud[-1] == "smsrs-plan: error: own line, quiet=False"
    assert interrupted == ["smsrs-plan: interrupted"]


def test_ctrl_c_during_a_bench_leaves_no_file(tmp_path):
    """The bench's files are staged and renamed into --out together (files.staged_files): an
    interrupt while they are written (the plots) leaves none of them, nor the folder."""
    argv = [*CLI, "bench", "--cases", "case1", "--algorithms", "pso", "--runs", "1", "--jobs", "1"]
    proc = subprocess.Popen(
        [*argv, "--iterations", "50", "--out", "res/bench"],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:  # until the run is over: the writing
        stage = [p for p in tmp_path.glob("res/.bench.smsrs-tmp-*") if any(p.iterdir())]
        if stage:
            break
        time.sleep(0.01)
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    if proc.returncode == 0:
        pytest.skip("the bench ended before the interrupt")
    assert proc.returncode == 130, err
    assert list(tmp_path.iterdir()) == [] and out == ""


def test_a_chain_name_never_becomes_a_path(tmp_path):
    """export urdf's default file is named after the chain: a name of ../../x stays here."""
    doc = tomllib.loads((bundled_dir() / "smsrs9.toml").read_text())
    doc["name"] = "../../escape"
    (tmp_path / "c.json").write_text(json.dumps(doc))
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    proc = subprocess.run(
        [*CLI, "export", "urdf", "--chain", str(tmp_path / "c.json")],
        cwd=work,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    assert [p.name for p in work.iterdir()] == ["_._.._escape.urdf"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "c.json"]


def test_a_command_started_with_sigint_ignored_keeps_ignoring_it(tmp_path):
    """A background job of a script starts with SIGINT ignored (so that the terminal's Ctrl-C,
    meant for the foreground, leaves it be): the command keeps it so, as Python does."""
    proc = subprocess.Popen(
        [*CLI, "ik", "case2", "-q"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode in (0, 1), err  # it ran to its end (case2 is a best compromise: 1)
    assert "interrupted" not in err and out


def test_ctrl_c_during_the_start_up_imports_is_130_without_a_traceback():
    """interrupts.early() (the first line of smsrs_plan/__main__.py: the smsrs-plan script and
    python -m smsrs_plan) records a SIGINT while the command line's modules load; the command
    then ends with exit 130 in one line at once (before: a KeyboardInterrupt traceback from
    inside an import and a death by SIGINT). The signal is sent right after early(), before
    the imports, so the moment does not depend on the machine's speed."""
    code = (
        "import os, signal, sys\n"
        "from smsrs_plan import interrupts\n"
        "interrupts.early()\n"
        "os.kill(os.getpid(), signal.SIGINT)\n"
        "from smsrs_plan.cli import run\n"
        "sys.argv = ['smsrs-plan', 'ik', 'case2']\n"
        "run()\n"
    )
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 130 and proc.stderr == "smsrs-plan: interrupted\n", proc.stderr
    assert proc.stdout == "" and time.perf_counter() - t0 < 30  # no IK was solved
