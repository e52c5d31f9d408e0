"""The third campaign of benchmarks/fuzz.py (issue 25): the compile cache, simulate's inputs,
memory limits, Ctrl-C of a large bench, margins, keep on small chains, threads, determinism.

    python benchmarks/fuzz.py --surfaces third            # all of them
    python benchmarks/fuzz.py --surfaces cache,simulate   # some

Surfaces (each a list of runs, the same for every checkout):

- ``cache``: the compile cache of model/compiled.py (``SMSRS_PLAN_CACHE``). A cache filled once
  by the code under test (``plan current -> twenty``: the clearance library; ``ik case1
  --compiled yes``: the fitness and the Levenberg-Marquardt libraries, with index entries),
  copied per run and broken: every library truncated to half, emptied, overwritten with
  garbage, given another architecture's ELF header (e_machine AArch64), or holding another
  entry's library (with its checksum file, when the version writes one); its checksum files
  removed (an older version's entries). Each is run by ``plan`` (compiles), ``ik case1
  --compiled yes`` (compiles) and a ``fast`` bench (finds the libraries by their index
  entries). A cache that cannot be written: the path is a file; ``HOME`` is a file (no
  ``SMSRS_PLAN_CACHE``, no ``XDG_CACHE_HOME``); a read-only or a full file system (a tmpfs
  mounted by this script: root only, else those runs are skipped). A SIGKILL of the process
  group while gcc runs (``$CC`` a wrapper that says when it starts), then a normal run: no
  build folder may be left behind (in ``$TMPDIR`` or the cache). Every run must plan (exit 0);
  a death by a signal (SIGBUS) is a crash.
- ``simulate``: a plan folder made once by the code under test, copied and broken: MuJoCo
  missing (``sys.modules['mujoco'] = None``), trajectory.csv or plan.json a FIFO, a 6 GiB
  sparse file, a link to /dev/zero, a folder; trajectory.csv with extra rows. Exit 2 within
  the deadline (a FIFO must not hang), one line; the intact folder exit 0.
- ``memory``: ``plan current -> case1`` and ``ik case1`` under an address-space limit
  (RLIMIT_AS, ``ulimit -v``) of 250 .. 1000 MiB: exit 0, or exit 70 in one line that says
  memory ran out, within ``MEMORY_DEADLINE_S`` (spinning is the failure).
- ``bench_interrupt``: ``bench --runs 1000 --iterations 100000 --jobs J`` (J = 1, 2, 4, 16),
  SIGINT to the group after 3-12 s: exit 130 within 5 s, and no line on stderr after the
  signal but ``smsrs-plan: interrupted``.
- ``margins``: ``plan current -> case1..3 --clearance-margin-m 0.02 .. 0.05`` in every attitude
  mode and a detour pair at 0.02 m: each can be planned (exit 3 is a refusal of a plannable
  input).
- ``keep_small``: ``plan()`` with ``base_attitude='keep'`` on the two- and three-module chains
  of benchmarks/same_results.py, two goal states each: each must plan.
- ``threads``: ``solve_ik`` on case1/case2 in four threads against the sequential answers;
  ``plan()`` beside ``solve_ik()`` in two threads: no crash, the same answers bit for bit.
- ``determinism``: ``plan('current', 'case1', seed=0)`` three times in one process and once in
  another: the same trajectory bit for bit.
"""

from __future__ import annotations

import json
import os
import random
import resource
import shutil
import signal
import subprocess
import time
from pathlib import Path

from same_results import small_chain

SURFACES = (
    "cache",
    "simulate",
    "memory",
    "bench_interrupt",
    "margins",
    "keep_small",
    "threads",
    "determinism",
)
MEMORY_DEADLINE_S = 90.0  # a plan takes 10-20 s on the loaded machine; minutes were the failure
INTERRUPT_DEADLINE_S = 5.0  # bench: SIGINT to exit
SAID_AFTER_S = 0.25  # a line read this long after the signal was written after it
SPARSE_BYTES = 6 << 30

_PLAN_TWENTY = ["plan", "--from", "current", "--to", "__TWENTY__", "--no-animation", "--out", "o"]
_IK_COMPILED = ["ik", "case1", "--compiled", "yes"]
_BENCH_FAST = ["bench", "--cases", "case1", "--algorithms", "fast", "--runs", "3", "--jobs", "1"]
_BENCH_FAST += ["--no-plots", "--out", "b"]
CACHE_COMMANDS = {"plan": _PLAN_TWENTY, "ik": _IK_COMPILED, "bench": _BENCH_FAST}
CACHE_FAULTS = ("truncated", "empty", "garbage", "other-arch", "other-function", "no-checksum")


# --- made once with the code under test ---------------------------------------------------------


def prepare(work: Path, env: dict, program: list[str], twenty: Path) -> dict:
    """A filled compile cache and a plan folder, made by the code under test."""
    setup = work / "setup"
    setup.mkdir()
    cache = setup / "cache"
    env = dict(env, SMSRS_PLAN_CACHE=str(cache))
    argv = [str(twenty) if a == "__TWENTY__" else a for a in _PLAN_TWENTY]
    argv[-1] = str(setup / "plan")
    for cmd in (argv, _IK_COMPILED):
        proc = subprocess.run(
            [*program, *cmd], cwd=setup, env=env, capture_output=True, text=True, timeout=900
        )
        if proc.returncode != 0:
            raise SystemExit(f"fuzz setup: {' '.join(cmd)} exit {proc.returncode}: {proc.stderr}")
    libraries = sorted(p.name for p in cache.glob("*.so"))
    print(f"setup: cache of {len(libraries)} libraries ({', '.join(libraries)}), plan folder")
    return {"cache": cache, "plan": setup / "plan", "twenty": twenty}


# --- the cache ----------------------------------------------------------------------------------


def _break_library(path: Path, fault: str, others: list[Path], rng: random.Random) -> None:
    data = path.read_bytes()
    if fault == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif fault == "empty":
        path.write_bytes(b"")
    elif fault == "garbage":
        path.write_bytes(bytes(rng.getrandbits(8) for _ in range(len(data))))
    elif fault == "other-arch":  # ELF e_machine (offset 18, little endian): 183 = AArch64
        path.write_bytes(data[:18] + (183).to_bytes(2, "little") + data[20:])
    elif fault == "other-function":
        other = others[(others.index(path) + 1) % len(others)]
        shutil.copyfile(other.with_suffix(".orig"), path)
        for side in other.parent.glob(other.name.replace(".so", ".so.*")):
            if not side.name.endswith(".orig"):  # the other's checksum file, so that it verifies
                shutil.copyfile(side, str(path) + side.name[len(other.name) :])


def _broken_cache(pristine: Path, target: Path, fault: str, rng: random.Random) -> None:
    shutil.copytree(pristine, target)
    libs = sorted(target.glob("*.so"))
    if fault == "no-checksum":
        for p in target.iterdir():
            if p.suffix not in (".so", ".txt"):
                p.unlink()
        return
    for p in libs:
        shutil.copyfile(p, p.with_suffix(".orig"))
    for p in libs:
        _break_library(p, fault, libs, rng)
    for p in libs:
        p.with_suffix(".orig").unlink()


def _mount_tmpfs(where: Path, *, size: str, read_only: bool, fill: Path | None = None) -> bool:
    where.mkdir(parents=True, exist_ok=True)
    if os.geteuid() != 0:
        return False
    if subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)]
    ).returncode:
        return False
    if fill is not None:
        shutil.copytree(fill, where, dirs_exist_ok=True)
    if read_only:
        subprocess.run(["mount", "-o", "remount,ro", str(where)], check=True)
    else:  # full: one file takes what is left
        fd = os.open(where / "filler", os.O_WRONLY | os.O_CREAT)
        try:
            while os.write(fd, b"\0" * 4096):
                pass
        except OSError:
            pass
        finally:
            os.close(fd)
    return True


def _unmount(where: Path) -> None:
    subprocess.run(["umount", "-l", str(where)], capture_output=True)


def unmount_all(work: Path) -> None:
    """Unmount whatever this campaign mounted under ``work`` (after a failure too)."""
    with open("/proc/mounts", encoding="utf-8") as fh:
        points = [line.split()[1] for line in fh]
    for point in points:
        if point.startswith(str(work) + "/"):
            _unmount(Path(point))


def _leftovers(cwd: Path, cache: Path) -> list[str]:
    """Build folders or compiler temporaries a killed compile left (either version's names)."""
    found = []
    tmp = cwd / "tmp"
    if tmp.exists():
        found += [p.name for p in tmp.iterdir()]
    if cache.exists():
        found += [p.name for p in cache.iterdir() if p.name.startswith(".") and p.is_dir()]
    return found


def _killed_during_gcc(cwd: Path, env: dict, program: list[str], argv: list[str]) -> str:
    """Run ``argv`` with $CC a wrapper around gcc, SIGKILL its process group 0.3 s after the
    compiler started: what that left is for the next run to clean."""
    marker = cwd / "gcc-started"
    wrapper = cwd / "cc-wrapper.sh"
    wrapper.write_text(f'#!/bin/sh\ntouch "{marker}"\nexec gcc "$@"\n')
    wrapper.chmod(0o755)
    proc = subprocess.Popen(
        [*program, *argv],
        cwd=cwd,
        env=dict(env, CC=str(wrapper)),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    t0 = time.perf_counter()
    while not marker.exists() and proc.poll() is None and time.perf_counter() - t0 < 300:
        time.sleep(0.02)
    time.sleep(0.3)
    if proc.poll() is not None:
        return "the first run ended before it was killed"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    return "killed during gcc" if marker.exists() else "killed (gcc never started)"


def cache_runs(ready: dict, work: Path, rng: random.Random) -> list[dict]:
    runs = []
    twenty = str(ready["twenty"])

    def argv_of(name: str) -> list[str]:
        return [twenty if a == "__TWENTY__" else a for a in CACHE_COMMANDS[name]]

    def spec(label: str, command: str, prepare_run, post=None, env=None) -> dict:
        return {
            "kind": "cache",
            "label": label,
            "argv": argv_of(command),
            "expect": {0},
            "prelude": prepare_run,
            "post": post,
            "env": env or {},
            "timeout": 600.0,
        }

    for fault in CACHE_FAULTS:
        for command in CACHE_COMMANDS:

            def broken(cwd: Path, env: dict, fault=fault) -> None:
                _broken_cache(ready["cache"], cwd / "cache", fault, random.Random(rng.random()))
                env["SMSRS_PLAN_CACHE"] = str(cwd / "cache")

            runs.append(spec(f"{fault} libraries, {command}", command, broken))

    def cache_is_file(cwd: Path, env: dict) -> None:
        (cwd / "cache").write_text("not a folder")
        env["SMSRS_PLAN_CACHE"] = str(cwd / "cache")

    def home_is_file(cwd: Path, env: dict) -> None:
        (cwd / "home").write_text("not a folder")
        env["HOME"] = str(cwd / "home")
        env.pop("SMSRS_PLAN_CACHE", None)
        env.pop("XDG_CACHE_HOME", None)
        env["MPLCONFIGDIR"] = str(cwd / "mpl")  # matplotlib's own folder is not what is tested

    def mounted(read_only: bool, fill: str | None):
        def setup(cwd: Path, env: dict) -> None:
            filled = None
            if fill:
                filled = cwd / "filled"
                _broken_cache(ready["cache"], filled, fill, random.Random(rng.random()))
            if not _mount_tmpfs(cwd / "cache", size="4m", read_only=read_only, fill=filled):
                raise SkipRun("mounting a tmpfs needs root")
            env["SMSRS_PLAN_CACHE"] = str(cwd / "cache")

        return setup

    def unmount(r: dict) -> list[str]:
        _unmount(r["cwd"] / "cache")
        return []

    for command in ("plan", "ik"):
        runs.append(spec(f"cache path is a file, {command}", command, cache_is_file))
        runs.append(spec(f"HOME is a file, {command}", command, home_is_file))
    runs.append(spec("read-only empty cache, plan", "plan", mounted(True, None), unmount))
    runs.append(
        spec(
            "read-only cache of truncated libraries, ik", "ik", mounted(True, "truncated"), unmount
        )
    )
    runs.append(spec("full file system, plan", "plan", mounted(False, None), unmount))
    runs.append(spec("full file system, ik", "ik", mounted(False, None), unmount))

    for command in ("plan", "ik"):

        def killed(cwd: Path, env: dict, command=command) -> None:
            env["SMSRS_PLAN_CACHE"] = str(cwd / "cache")
            env["TMPDIR"] = str(cwd / "tmp")
            (cwd / "tmp").mkdir()
            how = _killed_during_gcc(cwd, env, PROGRAM_OF[0], argv_of(command))
            (cwd / "killed.txt").write_text(how)

        def left(r: dict) -> list[str]:
            found = _leftovers(r["cwd"], r["cwd"] / "cache")
            r["note"] = (r["cwd"] / "killed.txt").read_text() + f"; left: {found[:4]}"
            return ["left behind"] if found else []

        runs.append(spec(f"SIGKILL during gcc, then {command} again", command, killed, left))
    return runs


class SkipRun(Exception):
    """A run this machine cannot set up (said in the report, not counted)."""


PROGRAM_OF: list[list[str]] = [[]]  # the command line of the code under test (set by fuzz.py)


# --- simulate -----------------------------------------------------------------------------------

_NO_MUJOCO = """
import sys
sys.modules["mujoco"] = None  # import mujoco raises ImportError, as where it is not installed
sys.argv = ["smsrs-plan", "simulate", "plan"]
from smsrs_plan.__main__ import run
run()
"""


def simulate_runs(ready: dict) -> list[dict]:
    def copy(cwd: Path) -> Path:
        return Path(shutil.copytree(ready["plan"], cwd / "plan"))

    def fifo(name: str):
        def setup(cwd: Path, env: dict) -> None:
            (copy(cwd) / name).unlink()
            os.mkfifo(cwd / "plan" / name)

        return setup

    def sparse(name: str, size: int):
        def setup(cwd: Path, env: dict) -> None:
            with open(copy(cwd) / name, "r+b") as fh:
                fh.truncate(size)

        return setup

    def zero_link(cwd: Path, env: dict) -> None:
        (copy(cwd) / "trajectory.csv").unlink()
        (cwd / "plan" / "trajectory.csv").symlink_to("/dev/zero")

    def folder(cwd: Path, env: dict) -> None:
        (copy(cwd) / "trajectory.csv").unlink()
        (cwd / "plan" / "trajectory.csv").mkdir()

    def extra_rows(cwd: Path, env: dict) -> None:
        path = copy(cwd) / "trajectory.csv"
        lines = path.read_text().splitlines()
        path.write_text("\n".join(lines + lines[1:] * 200) + "\n")

    def intact(cwd: Path, env: dict) -> None:
        copy(cwd)

    def spec(label, setup, expect, python=None) -> dict:
        s = {
            "kind": "simulate",
            "label": label,
            "argv": ["simulate", "plan"],
            "expect": expect,
            "prelude": setup,
            "timeout": 60.0,
        }
        if python:
            s["python_cli"] = python
        return s

    return [
        spec("intact plan folder", intact, {0}),
        spec("MuJoCo missing", intact, {2}, python=_NO_MUJOCO),
        spec("trajectory.csv a FIFO", fifo("trajectory.csv"), {2}),
        spec("plan.json a FIFO", fifo("plan.json"), {2}),
        spec("trajectory.csv 6 GiB sparse", sparse("trajectory.csv", SPARSE_BYTES), {2}),
        spec("plan.json 6 GiB sparse", sparse("plan.json", SPARSE_BYTES), {2}),
        spec("trajectory.csv 100 MiB sparse", sparse("trajectory.csv", 100 << 20), {2}),
        spec("trajectory.csv a link to /dev/zero", zero_link, {2}),
        spec("trajectory.csv a folder", folder, {2}),
        spec("trajectory.csv with 200 x its rows", extra_rows, {2}),
    ]


# --- memory, bench interrupts, margins ----------------------------------------------------------


def memory_runs() -> list[dict]:
    plan = ["plan", "--from", "current", "--to", "case1", "--no-animation", "--out", "o"]
    runs = []
    for argv, limits in ((plan, (250, 400, 600, 1000)), (["ik", "case1"], (250, 400))):
        for mib in limits:
            runs.append(
                {
                    "kind": "memory",
                    "label": f"{argv[0]} under RLIMIT_AS {mib} MiB",
                    "argv": argv,
                    "expect": {0, 70},
                    "memory_ok": True,
                    "rlimit_as": mib << 20,
                    "timeout": MEMORY_DEADLINE_S,
                }
            )
    return runs


def bench_interrupt_runs() -> list[dict]:
    runs = []
    for jobs, at in ((16, 8.0), (16, 3.0), (4, 12.0), (2, 8.0), (1, 8.0)):
        runs.append(
            {
                "kind": "bench_interrupt",
                "label": f"bench --jobs {jobs}, SIGINT at {at:g} s",
                "argv": ["bench", "--runs", "1000", "--iterations", "100000", "--jobs", str(jobs)]
                + ["--out", "b"],
                "expect": {130},
                "signal_at": at,
                "typical_s": 1e9,  # never ends by itself
                "max_latency_s": INTERRUPT_DEADLINE_S,
                "quiet_after_signal": True,
                "timeout": 240.0,
            }
        )
    return runs


def margin_runs(data: Path) -> list[dict]:
    runs = []
    rows = [("case3", m, mode) for m in ("0.02", "0.05") for mode in ("keep", "free", "target")]
    rows += [("case1", "0.05", "keep"), ("case2", "0.05", "keep")]
    for case, margin, mode in rows:
        runs.append(
            {
                "kind": "margins",
                "label": f"{case} {mode} margin {margin}",
                "argv": ["plan", "--from", "current", "--to", case, "--base-attitude", mode]
                + ["--clearance-margin-m", margin, "--no-animation", "--out", "o"],
                "expect": {0},
                "plannable": True,
                "timeout": 600.0,
            }
        )
    crossing = [str(data / "crossing_start.toml"), str(data / "crossing_goal.toml")]
    runs.append(
        {
            "kind": "margins",
            "label": "detour pair keep margin 0.02",
            "argv": ["plan", "--from", crossing[0], "--to", crossing[1]]
            + ["--clearance-margin-m", "0.02", "--no-animation", "--out", "o"],
            "expect": {0},
            "plannable": True,
            "timeout": 600.0,
        }
    )
    return runs


# --- answers of the Python API (keep on small chains, threads, determinism) ---------------------

ANSWER_PRELUDE = """
import hashlib, json, subprocess, sys, warnings
import numpy as np
warnings.simplefilter("ignore")
def answer(outcome, message=""):
    print(json.dumps({"outcome": outcome, "message": str(message)[:300]}))
def digest(res):
    tr = res.trajectory
    return hashlib.sha256(b"".join(np.ascontiguousarray(a).tobytes() for a in (tr.t_s, tr.q_rad))).hexdigest()
"""

_KEEP_SMALL = """
from smsrs_plan import plan
from smsrs_plan.planning.result import PlanningError
try:
    res = plan(np.zeros(__N__), np.radians(__GOAL__), chain="__CHAIN__", base_attitude="__MODE__")
except PlanningError as err:
    answer("refused", err)
else:
    answer("ok" if res.success else "refused", res.message)
"""

_THREADS_IK = """
from concurrent.futures import ThreadPoolExecutor
from smsrs_plan import solve_ik
jobs = ["case1", "case2", "case1", "case2"]
alone = {c: solve_ik(c, seed=0).q_rad.tobytes() for c in ("case1", "case2")}
with ThreadPoolExecutor(4) as pool:
    together = list(pool.map(lambda c: solve_ik(c, seed=0).q_rad.tobytes(), jobs))
same = all(together[i] == alone[c] for i, c in enumerate(jobs))
answer("ok" if same else "differs", "four threads against the sequential answers")
"""

_THREADS_PLAN = """
from concurrent.futures import ThreadPoolExecutor
from smsrs_plan import plan, solve_ik
alone = (digest(plan("current", "case1", seed=0)), solve_ik("case2", seed=0).q_rad.tobytes())
with ThreadPoolExecutor(2) as pool:
    p = pool.submit(lambda: digest(plan("current", "case1", seed=0)))
    i = pool.submit(lambda: solve_ik("case2", seed=0).q_rad.tobytes())
    together = (p.result(), i.result())
answer("ok" if together == alone else "differs", "plan beside solve_ik in two threads")
"""

_DETERMINISM = """
from smsrs_plan import plan
here = [digest(plan("current", "case1", seed=0)) for _ in range(3)]
code = __PRELUDE__ + "from smsrs_plan import plan\\nprint(digest(plan('current', 'case1', seed=0)))"
other = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
there = other.stdout.split()[-1]
same = len(set(here)) == 1 and here[0] == there
answer("ok" if same else "differs", f"in one process {len(set(here))} distinct of 3; another process {'the same' if there == here[0] else 'differs'}")
"""


def answer_runs(work: Path) -> list[dict]:
    folder = work / "inputs"
    runs = []
    goals = [  # (modules, goal in deg): same_results' small-chain goals, and one more each
        (2, [17.188733853924695, 0.0, 0.0]),
        (2, [0.0, 20.0, -15.0]),
        (3, [30.0, -20.0, 10.0, 0.0, 25.0, 0.0]),
        (3, [-25.0, 15.0, 0.0, 20.0, 0.0, -10.0]),
    ]
    for modules, goal in goals:
        chain = small_chain(folder, modules)
        code = (
            _KEEP_SMALL.replace("__N__", str(len(goal)))
            .replace("__GOAL__", repr(goal))
            .replace("__CHAIN__", str(chain))
            .replace("__MODE__", "keep")
        )
        runs.append(_answer("keep_small", f"{modules} modules, keep, goal {goal} deg", code))
    for k in range(2):
        runs.append(_answer("threads", f"solve_ik x4 threads, try {k + 1}", _THREADS_IK))
        runs.append(_answer("threads", f"plan beside solve_ik, try {k + 1}", _THREADS_PLAN))
    code = _DETERMINISM.replace("__PRELUDE__", repr(ANSWER_PRELUDE))
    runs.append(_answer("determinism", "plan current -> case1 seed 0: 3 + 1 processes", code))
    return runs


def _answer(kind: str, label: str, code: str) -> dict:
    return {
        "kind": kind,
        "label": label,
        "python": ANSWER_PRELUDE + code,
        "answer": True,
        "timeout": 900.0,
    }


def third_runs(
    surfaces: list[str], ready: dict, work: Path, data: Path, rng: random.Random
) -> list[dict]:
    runs: list[dict] = []
    if "cache" in surfaces:
        runs += cache_runs(ready, work, rng)
    if "simulate" in surfaces:
        runs += simulate_runs(ready)
    if "memory" in surfaces:
        runs += memory_runs()
    if "bench_interrupt" in surfaces:
        runs += bench_interrupt_runs()
    if "margins" in surfaces:
        runs += margin_runs(data)
    wanted = [s for s in ("keep_small", "threads", "determinism") if s in surfaces]
    runs += [r for r in answer_runs(work) if r["kind"] in wanted]
    return runs


def limit_address_space(nbytes: int):
    """A preexec_fn: RLIMIT_AS (what ``ulimit -v`` sets) of ``nbytes`` in the child."""

    def apply() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (nbytes, nbytes))

    return apply


def judge_third(r: dict) -> list[str]:
    """What is wrong with a run of a third-campaign surface beyond fuzz.judge's rules."""
    spec, code = r["spec"], r["code"]
    bad = []
    if isinstance(code, int) and code < 0:
        bad.append("crash")
    if spec.get("answer"):
        try:
            answer = json.loads(r["stdout"].strip().splitlines()[-1])
        except (IndexError, ValueError):
            return bad or ["internal"]
        r["answer"] = answer
        outcome = answer["outcome"]
        bad += {"ok": [], "differs": ["wrong answer"], "refused": ["refused"]}.get(
            outcome, ["internal"]
        )
        return bad
    if spec.get("plannable") and code == 3:
        bad.append("refused")
    if spec.get("max_latency_s") and r["signalled_at_s"] is not None and code != "hang":
        if r["elapsed_s"] - r["signalled_at_s"] > spec["max_latency_s"]:
            bad.append("slow")
    if spec.get("quiet_after_signal") and r["signalled_at_s"] is not None:
        late = [
            line
            for t, line in r["stderr_lines"]
            if t > r["signalled_at_s"] + SAID_AFTER_S and line.strip() != "smsrs-plan: interrupted"
        ]
        if late:
            r["note"] = f"{len(late)} lines after the signal, first: {late[0].strip()[:100]}"
            bad.append("said after interrupt")
    if spec.get("quiet_after_signal") and r.get("left_running"):
        bad.append("left behind")  # processes of the run still there a second after its exit
        r["note"] = f"still running: {r['left_running']}"
    return bad


def memory_line_ok(r: dict, lines: list[str]) -> bool:
    """An exit 70 of a memory run is right when its one line says memory ran out."""
    return r["code"] == 70 and len(lines) == 1 and "memory" in lines[0].lower()


__all__ = [
    "SURFACES",
    "SkipRun",
    "PROGRAM_OF",
    "prepare",
    "third_runs",
    "limit_address_space",
    "judge_third",
    "memory_line_ok",
    "unmount_all",
]
