"""Whole plans under different OpenBLAS thread counts, interleaved: wall and CPU time, exit code.

    python benchmarks/blas_threads.py --rounds 3 --code /path/to/main

Each round runs every command under every setting, one after the other (so a change of the
machine's load hits all of them alike): ``OPENBLAS_NUM_THREADS`` unset (OpenBLAS's default, one
thread a core) and ``1``, on this tree and, with ``--code``, on another checkout. This tree's
command line sets ``OPENBLAS_NUM_THREADS=1`` itself unless it is set, and loads CasADi's OpenBLAS
(the one under IPOPT) on one thread whatever it says (smsrs_plan/memory.py): its "unset" and
"2" runs are that, with numpy's and scipy's on the default and on two threads.

The commands: ``plan --from current --to case1`` and the first colliding pair of
benchmarks/same_results.py (a keep detour), ``--no-animation -q``, the compile cache filled by a
first, uncounted run of each.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import describe_machine  # noqa: E402
from same_results import _state_file, colliding_pairs  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def run(code: Path, threads: str | None, argv: list[str], env: dict) -> tuple[float, float, int]:
    env = dict(env)
    env.pop("OPENBLAS_NUM_THREADS", None)
    if threads is not None:
        env["OPENBLAS_NUM_THREADS"] = threads
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "smsrs_plan.cli", *argv], cwd=code, env=env, capture_output=True
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    return wall, cpu, done.returncode


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--code", type=Path, default=None, help="another checkout beside this")
    args = parser.parse_args()
    codes = [("this tree", ROOT)] + ([(str(args.code), args.code.resolve())] if args.code else [])
    settings = [(label, code, t) for label, code in codes for t in (None, "1")]
    if not args.code:
        settings.append(("this tree", ROOT, "2"))
    print(f"blas_threads: {describe_machine()}")
    with tempfile.TemporaryDirectory(prefix="smsrs-blas-") as tmp:
        folder = Path(tmp)
        ((a, b),) = colliding_pairs(1)
        pair = [_state_file(folder, "start0", a), _state_file(folder, "goal0", b)]
        commands = {
            "current -> case1": ["plan", "--from", "current", "--to", "case1"],
            "pair0 (keep detour)": ["plan", "--from", pair[0], "--to", pair[1]],
        }
        tail = ["--no-animation", "-q", "--out", str(folder / "out")]
        env = dict(os.environ, SMSRS_PLAN_CACHE=str(folder / "cache"))
        for argv in commands.values():
            for _, code, threads in settings:
                run(code, threads, argv + tail, env)  # fills the cache: not counted
        results: dict = {}
        for r in range(args.rounds):
            for name, argv in commands.items():
                for label, code, threads in settings:
                    wall, cpu, exit_code = run(code, threads, argv + tail, env)
                    results.setdefault((name, label, threads), []).append((wall, cpu, exit_code))
                    print(
                        f"round {r}: {name}, {label}, OPENBLAS_NUM_THREADS={threads or 'unset'}: "
                        f"wall {wall:.1f} s, CPU {cpu:.1f} s, exit {exit_code}; "
                        f"load {os.getloadavg()[0]:.1f}",
                        flush=True,
                    )
    print(
        "\n| plan | code | OPENBLAS_NUM_THREADS | wall s: median (runs) | CPU s: median | exits |"
    )
    print("|---|---|---|---|---|---|")
    for (name, label, threads), runs in results.items():
        walls = ", ".join(f"{w:.1f}" for w, _, _ in runs)
        print(
            f"| {name} | {label} | {threads or 'unset'} | "
            f"{statistics.median(w for w, _, _ in runs):.1f} ({walls}) | "
            f"{statistics.median(c for _, c, _ in runs):.1f} | {' '.join(str(e) for *_, e in runs)} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
