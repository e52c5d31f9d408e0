"""Memory that runs out is exit 70 in one line, quickly (issue 25 item 7): under a 400 MiB
address-space limit `plan current -> case1` spun in IPOPT (CasADi's OpenBLAS retrying its buffer
for ever), under 250 MiB it exited 130 (an OpenBLAS that cannot start a thread raises SIGINT).
Each run is a process of its own under RLIMIT_AS; the timeout is a hang detector, not a speed
goal (such a run ends in seconds)."""

import errno
import resource
import subprocess
import sys

import pytest

from smsrs_plan import cli, memory

HANG_S = 300


def _limited(mib):
    def apply():
        resource.setrlimit(resource.RLIMIT_AS, (mib << 20, mib << 20))

    return apply


def _run_limited(mib, *args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "smsrs_plan", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=HANG_S,
        preexec_fn=_limited(mib),
    )


def _lines(stderr):
    return [
        line
        for line in stderr.strip().splitlines()
        if not (line.endswith(" ...") or ": done in " in line or ": warning: " in line)
    ]


@pytest.mark.parametrize("mib", [250, 400])
def test_a_plan_out_of_address_space_is_exit_70_in_one_line(tmp_path, mib):
    done = _run_limited(
        mib, "plan", "--from", "current", "--to", "case1", "--no-animation", "--out", "o",
        cwd=tmp_path,
    )  # fmt: skip
    lines = _lines(done.stderr)
    assert done.returncode == 70, done.stderr
    assert len(lines) == 1 and lines[0].startswith("smsrs-plan: internal error: MemoryError: ")
    assert not (tmp_path / "o").exists()


def test_the_ipopt_blas_buffer_is_refused_when_the_limit_cannot_hold_it():
    """prepare_ipopt checks the address space left before CasADi's OpenBLAS allocates its
    128 MiB buffer (whose failed allocation retries for ever): 64 MiB more than the process
    holds is a MemoryError at once."""
    code = (
        "import resource, casadi, numpy\n"
        "from smsrs_plan import memory\n"
        "import smsrs_plan.ik.nlp\n"
        "size = int(open('/proc/self/status').read().split('VmSize:')[1].split()[0]) * 1024\n"
        "limit = size + (64 << 20)\n"
        "resource.setrlimit(resource.RLIMIT_AS, (limit, resource.RLIM_INFINITY))\n"
        "try:\n"
        "    memory.prepare_ipopt()\n"
        "except MemoryError as err:\n"
        "    print('MemoryError', err)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=HANG_S
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("MemoryError out of memory: ")
    assert "libcasadi-tp-openblas.so.0 needs 132 MiB" in done.stdout


def test_prepare_ipopt_leaves_casadis_blas_on_one_thread_with_its_buffer():
    code = (
        "import ctypes, os, casadi\n"
        "from smsrs_plan import memory\n"
        "import smsrs_plan.ik.nlp\n"
        "memory.prepare_ipopt()\n"
        "lib = ctypes.CDLL(os.path.join(os.path.dirname(casadi.__file__), "
        "'libcasadi-tp-openblas.so.0'))\n"
        "print(lib.openblas_get_num_threads(), len(memory._warmed) >= 2)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["1", "True"]


@pytest.mark.parametrize(
    "err, is_memory",
    [
        (MemoryError(), True),
        (OSError(errno.ENOMEM, "Cannot allocate memory"), True),
        (ImportError("libx.so: failed to map segment from shared object"), True),
        (RuntimeError("can't start new thread"), True),
        (RuntimeError(".../casadi.cpp:12: std::bad_alloc"), True),
        (ImportError("No module named 'x'"), False),
        (RuntimeError("a bug"), False),
        (ValueError("out of memory"), False),
    ],
)
def test_what_counts_as_memory_running_out(err, is_memory):
    assert memory.out_of_memory(err) is is_memory


def test_the_command_line_says_memory_ran_out_in_one_line(monkeypatch, capsys):
    import smsrs_plan.export.urdf as urdf

    def failing(chain):
        raise ImportError("libcasadi.so.3.7: failed to map segment from shared object")

    monkeypatch.setattr(urdf, "urdf_text", failing)
    assert cli.main(["export", "urdf", "--out", "-"]) == 70
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "smsrs-plan: internal error: MemoryError: out of memory (ImportError: libcasadi.so.3.7: "
        "failed to map segment from shared object)"
    ]
