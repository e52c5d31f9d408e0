"""Hostile inputs through the command line and the Python API, each run a whole process.

    python benchmarks/fuzz.py                   # the default campaign (minutes), seed 0
    python benchmarks/fuzz.py --quick           # a short one for development
    python benchmarks/fuzz.py --code DIR        # the same inputs against another checkout
    python benchmarks/fuzz.py --surfaces interrupt --interrupts 20 --interrupt-commands ipopt,detour

Surfaces (``--surfaces``, default all):

- ``case``, ``state``, ``chain``: a bundled file (case1, current, smsrs9) with one to three
  fields mutated (hostile numbers: huge integers, NaN, inf, 1e300, 1e-9; a string, a list, a
  deep array, a removed or unknown key), written as JSON, run by the command that reads it:
  ``ik FILE``, ``plan --from current --to FILE``, ``ik case3 --chain FILE``;
- ``mass``: smsrs9 with mutated mass properties (mass_kg, inertia_kg_m2 as 3 x 3 or 3 values,
  com_offset_m; magnitudes up to the float range, one module or all), planned from current to
  the twenty-degree state (``plan ... --chain FILE``): the free-floating physics runs on it;
- ``plan``: tests/data/plan_current_to_case1.json (a plan.json) mutated, as ``plan --from``;
  its ``goal.name`` / ``start.name`` also get ``/``, ``..``, 100 kB names, control characters;
- ``names``: 20 kB module names, 100 kB case and goal names (a hang is the failure here);
- ``args``, ``out``: odd argument lists; bad ``--out`` paths (a file, ``.``, a link to a
  folder, a dangling link, a name longer than the file system allows, /proc);
- ``stdout``: the result printed to /dev/full, to a pipe whose reader has gone, to a closed
  stdout; ``--quiet`` runs whose stderr must hold nothing but the program's own lines;
- ``scheduler``: ``bench --scheduler`` at other schemes, non-scheduler files, and loopback
  listeners this script starts on 127.0.0.1 (accept and never answer; answer garbage; accept
  and close);
- ``interrupt``: SIGINT to the process group (what Ctrl-C sends) at a random moment of a random
  command (``--interrupt-commands``: ipopt = plan current -> case2 --method ipopt, detour = a
  plan whose straight segment collides, ik = ik case2, ik-quiet = ik case2 --method ipopt -q,
  bench, film = a plan with its animation, i.e. matplotlib);
- ``api``: misuse of the Python API (solve_ik, plan, make_case, base_poses, load_chain) in
  ``python -c``: the answer must be a TypeError or ValueError naming the argument;
- the third campaign's (issue 25; ``--surfaces third`` for all of them): ``cache``,
  ``simulate``, ``memory``, ``bench_interrupt``, ``margins``, ``keep_small``, ``threads``,
  ``determinism``, described in benchmarks/fuzz_third.py. They also count a death by a signal
  (crash), a plannable input refused, a different answer (threads, determinism), an
  interrupt answered late or followed by more lines, and build folders left behind; each of
  their runs is listed in a table of its own (input, exit, seconds, what is wrong).

Every run is ``python -m smsrs_plan ...`` (what the ``smsrs-plan`` script runs; for a checkout
without ``smsrs_plan/__main__.py``, ``python -m smsrs_plan.cli``) in its own empty working
folder (a default ``out/`` lands there), its files under it. A run is bad when: an internal error (exit 70, or an API call raising anything but
TypeError/ValueError), a traceback or "Exception ignored" on stderr, an exit code its surface
does not allow (e.g. not 2 for a bad scheduler, not 130 for an interrupt), an error that is not
one line, anything written on failure (a new file in its folder, or on stdout after an
interrupt), a plan.json with NaN/Infinity (a wrong answer), an API misuse accepted or not
naming the argument, or a hang (past ``--timeout``). Prints one table per surface and totals;
``--show`` the first bad runs of each kind.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import json
import math
import os
import random
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import tomllib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fuzz_third  # noqa: E402
from machine import describe_machine  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
PROGRAM = [sys.executable, "-m", "smsrs_plan"]  # the command line (main: its checkout's entry)
PLAN_JSON = ROOT / "tests" / "data" / "plan_current_to_case1.json"
DATA = ROOT / "tests" / "data"
SURFACES = (
    "case",
    "state",
    "chain",
    "mass",
    "plan",
    "names",
    "args",
    "out",
    "stdout",
    "scheduler",
    "interrupt",
    "api",
    *fuzz_third.SURFACES,
)
HOSTILE = [
    10**400,
    -(10**310),
    "__5000_DIGITS__",
    float("nan"),
    float("inf"),
    -float("inf"),
    1e300,
    -1e300,
    1e155,
    1e-9,
    -1e-9,
    5e-324,
    0,
    -1,
    1,
    0.5,
    91.0,
    1e4,
    True,
    False,
    None,
    "",
    "a4",
    "x\ny",
    [],
    [1.0],
    [[1.0]],
    {"k": 1},
]
MASSIVE = [1e308, 1e300, 1e200, 1e103, 1e30, 1e9, 1e5, 20.0, 1.0, 1e-3, 1e-9, 1e-30, 1e-300, 5e-324]
HOSTILE_NAMES = [
    "../../escaped",
    "/tmp/abs",
    "..",
    ".",
    "a/b/c",
    "x\ny",
    "\x00nul",
    "é" * 300,
    "n" * 100_000,
    "",
    5,
    None,
    ["list"],
]
ODD_ARGS = [
    ["ik", "x" * 251],
    ["ik", "case1", "--seed", "-1"],
    ["ik", "case1", "--iterations", "0"],
    ["ik", "case1", "--iterations", "1000000000000"],
    ["plan", "--from", "current", "--to", "current", "--dt", "1e-9"],
    ["plan", "--from", "current"],
    ["bench", "--runs", "0"],
    ["bench", "--algorithms", "bogus"],
    ["ik", "case1", "--reached-tol", "nan"],
    ["ik", "case1", "--time-budget", "-1"],
    ["ik", "case1", "--clearance-margin-m", "1e200"],
    ["ik", "case1", "--clearance-margin-m", "inf"],
    ["plan", "--from", "current", "--to", "case1", "--clearance-margin-m", "1e200"],
    ["ik", "/"],
    ["ik", "."],
    ["ik", ""],
    ["ik", "/dev/zero"],
    ["plan", "--from", "current", "--to", "case9"],
    ["bogus"],
    ["ik", "case1", "-q", "-v"],
]
# SIGINT commands: (argv, typical duration in s; replaced by a measured one: calibrate)
INTERRUPT_COMMANDS = {
    "ipopt": (["plan", "--from", "current", "--to", "case2", "--method", "ipopt"], 20.0),
    "detour": (
        [
            "plan",
            "--from",
            str(DATA / "crossing_start.toml"),
            "--to",
            str(DATA / "crossing_goal.toml"),
        ],
        8.0,
    ),
    "ik": (["ik", "case2"], 2.0),
    "ik-quiet": (["ik", "case2", "--method", "ipopt", "-q"], 3.0),  # CasADi warns on the stop
    "bench": (
        ["bench", "--cases", "case1", "--algorithms", "pso,fast", "--runs", "2", "--jobs", "2"],
        6.0,
    ),
    "film": (["plan", "--from", "current", "--to", "__TWENTY__"], 12.0),
}


# --- inputs ---------------------------------------------------------------------------------


def deep(depth: int):
    value = 1.0
    for _ in range(depth):
        value = [value]
    return value


def _paths(node, prefix=()):
    items = (
        node.items()
        if isinstance(node, dict)
        else enumerate(node)
        if isinstance(node, list)
        else ()
    )
    for key, value in items:
        yield prefix + (key,)
        yield from _paths(value, prefix + (key,))


def mutate(doc: dict, rng: random.Random, values=None) -> dict:
    values = values or HOSTILE + [deep(20), "__DEEP__"]
    for _ in range(rng.randint(1, 3)):
        paths = list(_paths(doc))
        if not paths:
            break
        path = rng.choice(paths)
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        action = rng.random()
        value = rng.choice(values)
        if action < 0.15 and isinstance(parent, dict):
            del parent[path[-1]]
        elif action < 0.25 and isinstance(parent, dict):
            parent[rng.choice(["x", "module\nname", "q_deg ", "radius"])] = value
        else:
            parent[path[-1]] = value
    return doc


def _dump(doc) -> str:
    return (
        json.dumps(doc)
        .replace('"__5000_DIGITS__"', "9" * 5000)
        .replace('"__DEEP__"', "[" * 5000 + "1" + "]" * 5000)
    )


def _bundled(name: str) -> dict:
    return tomllib.loads((ROOT / "cases" / f"{name}.toml").read_text())


def _mass_variant(rng: random.Random) -> dict:
    doc = _bundled("smsrs9")
    modules = doc["modules"]
    chosen = modules if rng.random() < 0.4 else [rng.choice(modules)]
    for m in chosen:
        what = rng.choice(["mass", "inertia33", "inertia3", "com", "scale"])
        v = rng.choice(MASSIVE)
        if what == "mass":
            m["mass_kg"] = v
        elif what == "inertia33":
            m["inertia_kg_m2"] = [[v, 0, 0], [0, v, 0], [0, 0, v * rng.choice([1, 1.5, 2.5])]]
        elif what == "inertia3":
            m["inertia_kg_m2"] = [v, v * rng.choice([1, 0.7]), v]
        elif what == "com":
            m["com_offset_m"] = [0.0, 0.0, rng.choice([0.1, 9.9, 10.1, 1e300])]
        else:
            m["mass_kg"] = min(v, 1e5) if v >= 1e-3 else 1e-3
            m["inertia_kg_m2"] = [v * 0.0267, v * 0.0267, v * 0.0267]
    return doc


def make_run(k: int, rng: random.Random, kind: str, work: Path, twenty: Path) -> dict:
    """The spec of run k of surface ``kind`` (its input files written under ``work``)."""
    inputs = work / "inputs"
    spec: dict = {"kind": kind, "expect": {0, 1, 2, 3}, "stdout": "pipe", "timeout": None}
    if kind in ("case", "state", "chain"):
        name = {"case": "case1", "state": "current", "chain": "smsrs9"}[kind]
        doc = _bundled(name)
        if kind == "case":
            doc["chain"] = "smsrs9"
        path = inputs / f"{kind}{k}.json"
        path.write_text(_dump(mutate(doc, rng)))
        spec["argv"] = {
            "case": ["ik", str(path), "--time-budget", "2"],
            "state": [
                "plan",
                "--from",
                "current",
                "--to",
                str(path),
                "--out",
                "o",
                "--no-animation",
            ],
            "chain": ["ik", "case3", "--chain", str(path), "--time-budget", "2"],
        }[kind]
    elif kind == "mass":
        path = inputs / f"mass{k}.json"
        path.write_text(json.dumps(_mass_variant(rng)))
        argv = [
            "plan",
            "--from",
            "current",
            "--to",
            str(twenty),
            "--chain",
            str(path),
            "--out",
            "o",
        ]
        spec["argv"] = argv + ["--no-animation"]
    elif kind == "plan":
        doc = json.loads(PLAN_JSON.read_text())
        if rng.random() < 0.35:
            doc[rng.choice(["goal", "start"])]["name"] = rng.choice(HOSTILE_NAMES)
        else:
            doc = mutate(doc, rng)
        path = inputs / f"plan{k}" / "plan.json"
        path.parent.mkdir()
        path.write_text(_dump(doc))
        spec["argv"] = ["plan", "--from", str(path), "--to", "current", "--no-animation"]
        spec["default_out"] = True  # no --out: the default folder, named after the plan's goal
    elif kind == "names":
        which = rng.choice(["module", "case", "goal"])
        if which == "module":
            doc = _bundled("smsrs9")
            for m in doc["modules"][1:]:
                m["name"] = m["name"] + "m" * 20_000
            path = inputs / f"names{k}.json"
            path.write_text(json.dumps(doc))
            spec["argv"] = [
                "plan",
                "--from",
                "current",
                "--to",
                str(twenty),
                "--chain",
                str(path),
                "--out",
                "o",
            ]
        elif which == "case":
            doc = _bundled("case1")
            doc["chain"], doc["name"] = "smsrs9", "c" * 100_000
            path = inputs / f"names{k}.json"
            path.write_text(json.dumps(doc))
            spec["argv"] = ["plan", "--from", "current", "--to", str(path), "--out", "o"]
        else:
            doc = json.loads(PLAN_JSON.read_text())
            doc["goal"]["name"] = "g" * 100_000
            path = inputs / f"names{k}" / "plan.json"
            path.parent.mkdir()
            path.write_text(json.dumps(doc))
            spec["argv"] = ["plan", "--from", str(path), "--to", "current"]
            spec["default_out"] = True
        spec["timeout"] = 120.0  # a plan with its film: a minute; minutes were the failure
    elif kind == "args":
        spec["argv"] = list(rng.choice(ODD_ARGS))
        spec["expect"] = {0, 1, 2}
    elif kind == "out":
        f = inputs / f"file{k}"
        f.write_text("x")
        target = inputs / f"folder{k}"
        target.mkdir()
        bad = rng.choice(
            [
                str(f),
                str(f / "sub"),
                "y" * 300,
                "/proc/nope",
                ".",
                "..",
                "@link",
                "@dangling",
                "/".join(["abcdefghi"] * 460),
            ]
        )
        spec["links"] = {"@link": target, "@dangling": inputs / "nothing"}
        spec["argv"] = ["plan", "--from", "current", "--to", "case1", "--out", bad]
        spec["expect"] = {4}
        spec["timeout"] = 60.0  # refused before the IK: seconds
    return spec


def fixed_runs(
    kind: str, rng: random.Random, work: Path, twenty: Path, n: int, commands
) -> list[dict]:
    """The runs of the surfaces that are lists rather than mutations."""
    runs = []
    if kind == "stdout":
        for mode in ("full", "gone", "closed"):
            for argv in (["ik", "case1", "--json", "-q"], ["export", "urdf", "--out", "-"]):
                runs.append({"kind": kind, "argv": argv, "expect": {4}, "stdout": mode})
        runs.append(
            {
                "kind": kind,
                "argv": [
                    "ik",
                    str(_nan_case(work)),
                    "-q",
                    "--method",
                    "ipopt",
                    "--time-budget",
                    "3",
                ],
                "expect": {0, 1},
                "stdout": "pipe",
                "quiet_stderr": True,
            }
        )
    elif kind == "scheduler":
        files = {
            "{}": "{}",
            "[1,2]": "[1,2]",
            "empty": "",
            "not json": "tcp://",
            "tls in file": '{"address": "tls://127.0.0.1:8786"}',
        }
        addresses = [
            "tls://127.0.0.1:8786",
            "ucx://127.0.0.1:8786",
            "inproc://x",
            "tcp://127.0.0.1",
            "tcp://127.0.0.1:9",
        ]
        for i, text in enumerate(files.values()):
            p = work / "inputs" / f"scheduler-{i}.json"
            p.write_text(text)
            addresses.append(str(p))
        addresses += ["@silent", "@garbage", "@close", "@silent-file"]
        for address in addresses:
            runs.append(
                {
                    "kind": kind,
                    "argv": [
                        "bench",
                        "--cases",
                        "case1",
                        "--algorithms",
                        "pso",
                        "--runs",
                        "1",
                        "--no-plots",
                        "--out",
                        "b",
                        "--scheduler",
                        address,
                    ],
                    "expect": {2},
                    "timeout": 90.0,
                }
            )
    elif kind == "interrupt":
        for _ in range(n):
            name = rng.choice(commands)
            argv, typical = INTERRUPT_COMMANDS[name]
            argv = [str(twenty) if a == "__TWENTY__" else a for a in argv]
            runs.append(
                {
                    "kind": kind,
                    "command": name,
                    "argv": argv,
                    "expect": {130},
                    # a fraction of its duration, after the interpreter's own start-up (~50 ms:
                    # site and its .pth files run before any code of the program can)
                    "signal_at": max(0.1, rng.uniform(0.02, 0.9) * typical),
                    "typical_s": typical,
                    "timeout": 180.0,
                }
            )
    elif kind == "api":
        for label, code, argument in API_MISUSE:
            runs.append(
                {
                    "kind": kind,
                    "label": label,
                    "python": API_PRELUDE.replace("__TWENTY__", str(twenty)).replace(
                        "__DATA__", str(DATA)
                    )
                    + code,
                    "argument": argument,
                    "timeout": 240.0,
                }
            )
    return runs


def _nan_case(work: Path) -> Path:
    """A case whose IPOPT polish evaluates NaN (so CasADi warns) for the --quiet check: case2."""
    return ROOT / "cases" / "case2.toml"


API_PRELUDE = """
import json, sys, warnings
import numpy as np
warnings.simplefilter("ignore")
def report(f):
    try:
        value = f()
    except (TypeError, ValueError) as err:
        print(json.dumps({"outcome": "raised", "type": type(err).__name__, "message": str(err)}))
    except BaseException as err:
        print(json.dumps({"outcome": "other", "type": type(err).__name__, "message": str(err)[:300]}))
    else:
        print(json.dumps({"outcome": "returned", "type": type(value).__name__, "message": ""}))
from smsrs_plan import solve_ik, plan, make_case, load_case, load_chain, base_poses
TWENTY = "__TWENTY__"
from pathlib import Path
DATA = Path("__DATA__")
T1 = np.eye(4)
T1[0, 3] = 1.0
"""
# (label, the call, the argument its error must name)
API_MISUSE = [
    (
        "solve_ik clearance_margin_m='x'",
        "report(lambda: solve_ik('case1', clearance_margin_m='x'))",
        "clearance_margin_m",
    ),
    (
        "solve_ik clearance_margin_m=1e200",
        "report(lambda: solve_ik('case1', clearance_margin_m=1e200))",
        "clearance_margin_m",
    ),
    (
        "solve_ik global_options='x'",
        "report(lambda: solve_ik('case1', method='pso', iterations=2, global_options='x'))",
        "global_options",
    ),
    (
        "solve_ik ipopt_options={'bogus': 1}",
        "report(lambda: solve_ik('case1', ipopt_options={'bogus': 1}))",
        "ipopt_options",
    ),
    (
        "plan clearance_margin_m='x'",
        "report(lambda: plan('current', TWENTY, clearance_margin_m='x'))",
        "clearance_margin_m",
    ),
    (
        "plan clearance_margin_m=1e200",
        "report(lambda: plan('current', TWENTY, clearance_margin_m=1e200))",
        "clearance_margin_m",
    ),
    (
        "plan detour_time_s=-1",
        "report(lambda: plan(str(DATA / 'crossing_start.toml'), str(DATA / 'crossing_goal.toml'), detour_time_s=-1))",
        "detour_time_s",
    ),
    (
        "plan knot_counts='x'",
        "report(lambda: plan('current', TWENTY, knot_counts='x', base_attitude='keep'))",
        "knot_counts",
    ),
    (
        "plan start=PlanResult of another chain",
        "r = plan('current', TWENTY)\nreport(lambda: plan(r, str(DATA / 'ring_goal.toml'), chain=str(DATA / 'ring.toml')))",
        "chain",
    ),
    (
        "plan start=PlanResult whose end is NaN",
        "r = plan('current', TWENTY)\nr['q_goal_rad'] = np.full(24, np.nan)\nreport(lambda: plan(r, 'current'))",
        "start",
    ),
    (
        "plan start=PlanResult whose end is outside the limits",
        "r = plan('current', TWENTY)\nr['q_goal_rad'] = np.full(24, 10.0)\nreport(lambda: plan(r, 'current'))",
        "start",
    ),
    (
        "plan start=PlanResult whose base attitude is no rotation",
        "r = plan('current', TWENTY)\nr.free_floating['R_final'] = np.ones((3, 3))\nreport(lambda: plan(r, 'current'))",
        "start",
    ),
    (
        "make_case name of 100 kB",
        "report(lambda: make_case({'a1': np.eye(4), 'b1': T1}, name='n' * 100_000))",
        "name",
    ),
    ("base_poses chain='x'", "report(lambda: base_poses('x', np.zeros((2, 24))))", "chain"),
    (
        "base_poses NaN samples",
        "report(lambda: base_poses(load_chain(), np.full((3, 24), np.nan)))",
        "Q_rad",
    ),
    (
        "base_poses no samples",
        "report(lambda: base_poses(load_chain(), np.zeros((0, 24))))",
        "Q_rad",
    ),
    ("load_chain(5)", "report(lambda: load_chain(5))", "load_chain"),
    ("plan seed=-1", "report(lambda: plan('current', TWENTY, seed=-1))", "seed"),
    ("plan dt_s=1e-9", "report(lambda: plan('current', TWENTY, dt_s=1e-9))", "dt_s"),
    (
        "plan base_attitude='sideways'",
        "report(lambda: plan('current', TWENTY, base_attitude='sideways'))",
        "base_attitude",
    ),
    ("plan start=5", "report(lambda: plan(5, TWENTY))", "start"),
    ("plan chain=5", "report(lambda: plan('current', TWENTY, chain=5))", "chain"),
    ("plan goal=NaN angles", "report(lambda: plan('current', np.full(24, np.nan)))", "goal"),
    (
        "make_case NaN target",
        "report(lambda: make_case({'a1': np.eye(4), 'b1': np.full((4, 4), np.nan)}))",
        "targets",
    ),
    (
        "base_poses wrong shape",
        "report(lambda: base_poses(load_chain(), np.zeros((3, 5))))",
        "Q_rad",
    ),
    ("solve_ik q0 of NaN", "report(lambda: solve_ik('case1', q0=np.full(24, np.nan)))", "q0"),
]


# --- loopback listeners (the scheduler surface) -------------------------------------------------


class Listener:
    """A TCP listener on 127.0.0.1 that accepts and then stays silent, answers garbage, or closes."""

    def __init__(self, mode: str):
        self.mode = mode
        self.sock = socket.socket()
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(64)
        self.port = self.sock.getsockname()[1]
        self.conns: list[socket.socket] = []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            if self.mode == "close":
                conn.close()
                continue
            self.conns.append(conn)
            if self.mode == "garbage":
                try:
                    conn.sendall(bytes(range(256)) * 16)
                except OSError:
                    pass

    def close(self) -> None:
        for c in self.conns:
            c.close()
        self.sock.close()


# --- running ------------------------------------------------------------------------------------


def calibrate(commands: list[str], work: Path, env: dict, twenty: Path) -> None:
    """Run each interrupt command twice, uninterrupted: the shorter time is its duration, its
    SIGINT moments are fractions 0.02 .. 0.9 of it (the same fractions for every checkout), and
    at least 0.1 s (before that the interpreter is still starting: Python's own, no program's)."""
    for name in commands:
        argv, typical = INTERRUPT_COMMANDS[name]
        cwd = work / f"calibrate-{name}"
        cwd.mkdir()
        argv = [str(twenty) if a == "__TWENTY__" else a for a in argv]
        took = math.inf
        for _ in range(2):  # the first run fills the compiled cache: the second is typical
            t0 = time.perf_counter()
            subprocess.run(
                [*PROGRAM, *argv],
                cwd=cwd,
                env=env,
                capture_output=True,
                timeout=600,
            )
            took = min(took, time.perf_counter() - t0)
            shutil.rmtree(cwd / "out", ignore_errors=True)
        INTERRUPT_COMMANDS[name] = (INTERRUPT_COMMANDS[name][0], took)
        print(f"calibration: {name} ran {took:.1f} s uninterrupted (the faster of 2)", flush=True)
        if took < 0.5:
            print(f"calibration: {name} ended at once: its moments are meaningless", flush=True)
        shutil.rmtree(cwd, ignore_errors=True)


def _snapshot(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")} if folder.exists() else set()


def _read_lines(stream, sink: list, t0: float) -> None:
    """Collect ``stream``'s lines with the time each was read (s after ``t0``)."""
    for raw in iter(stream.readline, b""):
        sink.append((time.perf_counter() - t0, raw.decode("utf-8", "backslashreplace")))
    stream.close()


def _group_members(pgid: int) -> str:
    """What still runs in the process group ``pgid`` (pid, state, command; not the zombies,
    which are dead and wait for init), for the report; '' when nothing does."""
    ps = subprocess.run(["ps", "-eo", "pgid=,pid=,stat=,args="], capture_output=True, text=True)
    rows = [
        line.split(None, 1)[1] for line in ps.stdout.splitlines() if line.split()[:1] == [str(pgid)]
    ]
    rows = [row for row in rows if not row.split()[1].startswith("Z")]
    return "; ".join(row[:80] for row in rows[:3])


def _command(spec: dict, argv: list[str]) -> list[str]:
    if "python" in spec:
        return [sys.executable, "-c", spec["python"]]
    if "python_cli" in spec:  # the command line started by code of the run's own
        return [sys.executable, "-c", spec["python_cli"]]
    return [*PROGRAM, *argv]


def run(spec: dict, k: int, work: Path, env: dict, default_timeout: float, listeners: dict) -> dict:
    cwd = work / f"run{k}"
    cwd.mkdir()
    for name, target in spec.get("links", {}).items():
        (cwd / name.lstrip("@")).symlink_to(target)
    argv = [a.lstrip("@") if a in spec.get("links", {}) else a for a in spec.get("argv", [])]
    if spec["kind"] == "scheduler" and argv and argv[-1].startswith("@"):
        mode = argv[-1][1:]
        listener = listeners[mode.removesuffix("-file")]
        address = f"tcp://127.0.0.1:{listener.port}"
        if mode.endswith("-file"):
            (cwd / "scheduler.json").write_text(json.dumps({"address": address}))
            address = str(cwd / "scheduler.json")
        argv = argv[:-1] + [address]
    env = dict(env)
    try:
        if spec.get("prelude"):
            spec["prelude"](cwd, env)
    except fuzz_third.SkipRun as why:
        return {"spec": spec, "argv": argv, "code": "skipped", "stdout": "", "stderr": str(why),
                "stderr_lines": [], "elapsed_s": 0.0, "signalled_at_s": None, "new_files": [],
                "cwd": cwd}  # fmt: skip
    cmd = _command(spec, argv)
    timeout = spec.get("timeout") or default_timeout
    before = _snapshot(cwd)
    stdout_target, close_after = subprocess.PIPE, None
    if spec.get("stdout") == "full":
        stdout_target = open("/dev/full", "w")  # noqa: SIM115
        close_after = stdout_target
    elif spec.get("stdout") == "gone":
        r, w = os.pipe()
        os.close(r)
        stdout_target, close_after = w, w
    elif spec.get("stdout") == "closed":
        cmd = ["/bin/sh", "-c", 'exec "$@" >&-', "sh", *cmd]
        stdout_target = subprocess.DEVNULL
    limit = spec.get("rlimit_as")
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        cmd,
        cwd=cwd,
        env=env,
        stdout=stdout_target,
        stderr=subprocess.PIPE,
        start_new_session=True,
        preexec_fn=fuzz_third.limit_address_space(limit) if limit else None,
    )
    out_lines: list = []
    err_lines: list = []
    readers = [threading.Thread(target=_read_lines, args=(proc.stderr, err_lines, t0))]
    if proc.stdout is not None:
        readers.append(threading.Thread(target=_read_lines, args=(proc.stdout, out_lines, t0)))
    for reader in readers:
        reader.start()
    signalled_at = None
    if spec.get("signal_at") is not None:
        try:
            proc.wait(timeout=spec["signal_at"])
        except subprocess.TimeoutExpired:
            signalled_at = time.perf_counter() - t0
            os.killpg(proc.pid, signal.SIGINT)
    try:
        proc.wait(timeout=timeout - (time.perf_counter() - t0))
        code: int | str = proc.returncode
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        code = "hang"
    elapsed = time.perf_counter() - t0
    left_running = ""
    for _ in range(20):  # a second for the group to go (a pool's workers, the drawers)
        left_running = _group_members(proc.pid)
        if not left_running:
            break
        time.sleep(0.05)
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)  # what the run left running
    for reader in readers:
        reader.join(30)
    if isinstance(close_after, int):
        os.close(close_after)
    elif close_after is not None:
        close_after.close()
    new = sorted(_snapshot(cwd) - before)
    return {
        "spec": spec,
        "argv": argv,
        "code": code,
        "stdout": "".join(line for _, line in out_lines),
        "stderr": "".join(line for _, line in err_lines),
        "stderr_lines": err_lines,
        "elapsed_s": elapsed,
        "signalled_at_s": signalled_at,
        "new_files": new,
        "cwd": cwd,
        "left_running": left_running,
    }


# progress lines a run may print before its one error line (smsrs_plan/progress.py, planning/output/drawers.py)
PROGRESS = re.compile(r"smsrs-plan: (.*( \.\.\.|: done in [0-9.]+ s)|\[\d+/\d+\] .*)$")
INTERRUPTED = "smsrs-plan: interrupted"
SETTLED_S = 1.0  # a run that exits 0/1 this soon after the signal had finished its work


def _ended_as_signalled(r: dict) -> bool:
    """The run ended before the signal, or so soon after it that its result was decided and
    being printed (the command line then ignores SIGINT): it ran at least 0.7 of its measured
    duration (the run was not cut short: a stage that swallowed the interrupt and returned early
    with a worse answer, exit 0 or 1, is judged) and ended within SETTLED_S of the signal (a
    swallowed interrupt can also go on far longer: seconds, to the end of the plan)."""
    if r["signalled_at_s"] is None:
        return True
    finished = r["elapsed_s"] >= 0.7 * r["spec"]["typical_s"]  # not cut short by the signal
    return finished and r["elapsed_s"] - r["signalled_at_s"] < SETTLED_S


def judge(r: dict) -> list[str]:
    """What is wrong with one run (empty: nothing)."""
    spec, code, err = r["spec"], r["code"], r["stderr"]
    bad = []
    if code == "skipped":
        return []
    if spec.get("post"):
        bad += spec["post"](r)  # first: it also cleans up (a mount)
    if code == "hang":
        return bad + ["hang"]
    if spec["kind"] in fuzz_third.SURFACES:
        bad += fuzz_third.judge_third(r)
        if spec.get("answer"):
            return bad
    if "Traceback (most recent call last)" in err or "Exception ignored" in err:
        bad.append("traceback")
    if spec["kind"] == "api":
        try:
            answer = json.loads(r["stdout"].strip().splitlines()[-1])
        except (IndexError, ValueError):
            return bad + ["internal"]
        r["answer"] = answer
        if answer["outcome"] == "other":
            bad.append("internal")
        elif answer["outcome"] == "returned":
            bad.append("misuse accepted")
        elif spec["argument"] not in answer["message"]:
            bad.append("argument not named")
        return bad
    lines = [line for line in err.strip().splitlines() if not PROGRESS.match(line)]
    if code == 70 and not (spec.get("memory_ok") and fuzz_third.memory_line_ok(r, lines)):
        bad.append("internal")
    if spec["kind"] == "interrupt" and code in (0, 1) and _ended_as_signalled(r):
        r["ended_before_signal"] = True
        return bad  # it had finished (or was printing its result): nothing to judge
    if code not in spec["expect"]:
        bad.append("wrong exit code")
    if code not in (0, 1):
        interrupted = spec["kind"] in ("interrupt", "bench_interrupt")
        if interrupted:  # what the run said before the signal stays said
            lines = [line for line in lines if not line.startswith("smsrs-plan: warning:")]
        if len(lines) != 1 or (interrupted and lines[-1] != INTERRUPTED):
            bad.append("not one line")
        if r["new_files"]:
            bad.append("written on failure")
        if interrupted and r["stdout"]:
            bad.append("written on failure")
    if spec.get("quiet_stderr") and any(
        not line.startswith("smsrs-plan:") for line in err.splitlines()
    ):
        bad.append("not quiet")
    if code == 0:
        for name in r["new_files"]:
            if name.endswith("plan.json"):
                text = (r["cwd"] / name).read_text()
                if "NaN" in text or "Infinity" in text:
                    bad.append("NaN in the answer")
        if spec.get("default_out"):
            outside = [n for n in r["new_files"] if n != "out" and not n.startswith("out/")]
            said = re.search(r"files in (.*)/: ", r["stdout"] + r["stderr"])
            if said:  # where the command says it wrote (an absolute name escapes the folder)
                folder = (r["cwd"] / said.group(1)).resolve()
                if not folder.is_relative_to((r["cwd"] / "out").resolve()):
                    outside.append(str(folder))
                if folder.name.startswith("."):
                    outside.append(str(folder))  # a hidden folder: a name turned into a path
            if outside:
                bad.append("written outside out/")
    return bad


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--runs", type=int, default=None, help="mutation runs (default 160; --quick 40)"
    )
    parser.add_argument(
        "--interrupts", type=int, default=None, help="SIGINT runs (default 16; --quick 4)"
    )
    parser.add_argument("--interrupt-commands", default="ipopt,detour,ik,ik-quiet,bench,film")
    parser.add_argument("--surfaces", default=",".join(SURFACES))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument(
        "--timeout", type=float, default=300.0, help="seconds after which a run is a hang"
    )
    parser.add_argument("--quick", action="store_true", help="a short campaign (development)")
    parser.add_argument(
        "--code", type=Path, default=None, help="run the CLI of this checkout (PYTHONPATH)"
    )
    parser.add_argument("--show", type=int, default=2, help="bad runs printed per kind of failure")
    parser.add_argument("--json", type=Path, default=None, help="write every run's outcome here")
    args = parser.parse_args()
    # Started in the background of a script, this process may have SIGINT ignored, and an
    # ignored signal stays ignored in the children (Python then installs no KeyboardInterrupt
    # handler): a handler of its own here gives every child the default disposition.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    n_runs = args.runs if args.runs is not None else (40 if args.quick else 160)
    n_int = args.interrupts if args.interrupts is not None else (4 if args.quick else 16)
    surfaces = [s.strip() for s in args.surfaces.split(",") if s.strip()]
    if "third" in surfaces:  # the third campaign's surfaces (issue 25)
        at = surfaces.index("third")
        surfaces[at : at + 1] = [s for s in fuzz_third.SURFACES if s not in surfaces]
    unknown = set(surfaces) - set(SURFACES)
    if unknown:
        parser.error(f"unknown surfaces {sorted(unknown)}; choose from {', '.join(SURFACES)}")
    commands = [c.strip() for c in args.interrupt_commands.split(",")]
    env = dict(os.environ)
    if args.code is not None:
        env["PYTHONPATH"] = str(args.code.resolve())
    # the program as a user starts it: python -m smsrs_plan (what the smsrs-plan script runs);
    # a checkout without smsrs_plan/__main__.py (before this campaign) has only its cli module
    code_root = args.code.resolve() if args.code is not None else ROOT
    if not (code_root / "smsrs_plan" / "__main__.py").exists():
        PROGRAM[:] = [sys.executable, "-m", "smsrs_plan.cli"]
    env["SMSRS_PLAN_CACHE"] = tempfile.mkdtemp(prefix="smsrs-fuzz-cache-")
    rng = random.Random(args.seed)
    mutation_kinds = [
        s
        for s in surfaces
        if s in ("case", "state", "chain", "mass", "plan", "names", "args", "out")
    ]
    t0 = time.perf_counter()
    listeners = {m: Listener(m) for m in ("silent", "garbage", "close")}
    with tempfile.TemporaryDirectory(prefix="smsrs-fuzz-") as tmp:
        work = Path(tmp)
        (work / "inputs").mkdir()
        twenty = work / "inputs" / "twenty.toml"
        twenty.write_text("q_deg = [" + ", ".join(["20.0"] * 24) + "]\n")
        specs = []
        for k in range(n_runs if mutation_kinds else 0):
            kind = mutation_kinds[k % len(mutation_kinds)]
            specs.append(make_run(k, rng, kind, work, twenty))
        if "interrupt" in surfaces:
            calibrate(commands, work, env, twenty)
        for kind in surfaces:
            if kind in ("stdout", "scheduler", "interrupt", "api"):
                specs += fixed_runs(kind, rng, work, twenty, n_int, commands)
        third = [s for s in surfaces if s in fuzz_third.SURFACES]
        if third:
            fuzz_third.PROGRAM_OF[0] = list(PROGRAM)
            ready = {"twenty": twenty}
            if {"cache", "simulate"} & set(third):
                ready = fuzz_third.prepare(work, env, PROGRAM, twenty)
            specs += fuzz_third.third_runs(third, ready, work, DATA, rng)
        order = list(range(len(specs)))
        try:
            with ThreadPoolExecutor(args.jobs) as pool:
                results = list(
                    pool.map(lambda k: run(specs[k], k, work, env, args.timeout, listeners), order)
                )
            for r in results:
                r["bad"] = judge(r)
        finally:
            fuzz_third.unmount_all(work)  # the tmpfs mounts of the cache surface
        for listener in listeners.values():
            listener.close()
        report(results, args, time.perf_counter() - t0)
        if args.json:
            args.json.write_text(
                json.dumps(
                    [
                        {
                            "kind": r["spec"]["kind"],
                            "argv": r["argv"] if "python" not in r["spec"] else r["spec"]["label"],
                            "code": r["code"],
                            "bad": r["bad"],
                            "elapsed_s": r["elapsed_s"],
                            "stderr": r["stderr"][-400:],
                            "stdout": r["stdout"][-400:],
                            "signalled_at_s": r["signalled_at_s"],
                            "label": r["spec"].get("label"),
                            "note": r.get("note"),
                        }
                        for r in results
                    ],
                    indent=1,
                )
            )
    shutil.rmtree(env["SMSRS_PLAN_CACHE"], ignore_errors=True)


KINDS_OF_BAD = (
    "internal",
    "traceback",
    "wrong exit code",
    "not one line",
    "written on failure",
    "hang",
    "NaN in the answer",
    "written outside out/",
    "misuse accepted",
    "argument not named",
    "not quiet",
    "crash",
    "refused",
    "wrong answer",
    "slow",
    "said after interrupt",
    "left behind",
)


def report(results: list[dict], args, elapsed_s: float) -> None:
    code_label = f"code {args.code}" if args.code else "this tree"
    print(
        f"fuzz: {len(results)} runs ({code_label}), seed {args.seed}, {args.jobs} at a time, "
        f"{elapsed_s:.0f} s; machine: {describe_machine()}"
    )
    by_kind = collections.defaultdict(list)
    for r in results:
        by_kind[r["spec"]["kind"]].append(r)
    header = "| surface | runs | exit codes | " + " | ".join(KINDS_OF_BAD) + " |"
    print(header)
    print("|" + "---|" * (3 + len(KINDS_OF_BAD)))
    totals = collections.Counter()
    for kind, rs in by_kind.items():
        codes = collections.Counter(
            str(r["code"]) if kind != "api" else r.get("answer", {}).get("type", "?") for r in rs
        )
        counts = collections.Counter(b for r in rs for b in set(r["bad"]))
        totals.update(counts)
        cells = " ".join(f"{c}:{n}" for c, n in sorted(codes.items()))
        print(
            f"| {kind} | {len(rs)} | {cells} | "
            + " | ".join(str(counts[b]) for b in KINDS_OF_BAD)
            + " |"
        )
    print(
        "| all | "
        + str(len(results))
        + " | | "
        + " | ".join(str(totals[b]) for b in KINDS_OF_BAD)
        + " |"
    )
    ints = [r for r in results if r["spec"]["kind"] == "interrupt"]
    if ints:
        hit = [r for r in ints if not r.get("ended_before_signal")]
        ok = [r for r in hit if not r["bad"]]
        lat = sorted(r["elapsed_s"] - r["signalled_at_s"] for r in hit)
        per_cmd = collections.Counter(r["spec"]["command"] for r in hit)
        print(
            f"interrupts: {len(hit)} signalled ({', '.join(f'{c} {n}' for c, n in sorted(per_cmd.items()))}), "
            f"{len(ok)}/{len(hit)} exit 130 with nothing written; "
            f"{len(ints) - len(hit)} ended before the signal (or within {SETTLED_S:g} s of it, "
            "exit 0, complete); "
            + (
                f"signal to exit: median {lat[len(lat) // 2]:.1f} s, max {lat[-1]:.1f} s"
                if lat
                else ""
            )
        )
    third = [r for r in results if r["spec"]["kind"] in fuzz_third.SURFACES]
    if third:
        print("| surface | input | exit | s | what is wrong |")
        print("|---|---|---|---|---|")
        for r in third:
            what = ", ".join(dict.fromkeys(r["bad"])) or "-"
            if r.get("note"):
                what += f" ({r['note']})"
            if r["code"] == "skipped":
                what = r["stderr"]
            print(
                f"| {r['spec']['kind']} | {r['spec']['label']} | {r['code']} | "
                f"{r['elapsed_s']:.1f} | {what} |"
            )
    slowest = max(results, key=lambda r: r["elapsed_s"])
    print(f"slowest run {slowest['elapsed_s']:.1f} s ({slowest['spec']['kind']})")
    shown = collections.Counter()
    for r in results:
        for b in r["bad"]:
            if shown[b] < args.show:
                shown[b] += 1
                what = r["spec"].get("label") or " ".join(map(str, r["argv"]))[:240]
                print(f"--- {b}: {r['spec']['kind']}, exit {r['code']}: {what}")
                if r["new_files"] and b.startswith("written"):
                    print(f"    new files: {r['new_files'][:6]}")
                tail = r["stderr"].strip()[-1200:] or r["stdout"].strip()[-600:]
                print("    " + tail.replace("\n", "\n    "))


if __name__ == "__main__":
    main()
