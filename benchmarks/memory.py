"""Peak memory of `smsrs-plan plan --from current --to case1` and `smsrs-plan ik case1`.

    python benchmarks/memory.py                  # 3 runs each, the limits below
    python benchmarks/memory.py --runs 5 --code /path/to/checkout

Each run is a whole process (``python -m smsrs_plan``, the private compile cache filled by a
first run that is not counted). Per run:

- **max RSS** of the command's own process (``ru_maxrss`` of the waited child, which is the
  largest of it and its waited-for children: the plan's drawing processes are smaller), and
- the **largest sum of the RSS** of the process and its descendants (the plan's two drawing
  processes), sampled every 20 ms from /proc (a sample can miss a short peak),
- the **peak address space** (VmPeak) of the command's process, sampled the same way: what an
  address-space limit (``ulimit -v``) is compared with.

Then, per command, the smallest address-space limit (RLIMIT_AS, in steps of ``--step`` MiB)
under which it still succeeds (a bisection), and what it does under 400 MiB (the limit of issue
25): the exit code, its one line, how long it took. The goal: a default plan under 500 MB of RSS.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import describe_machine  # noqa: E402

COMMANDS = {
    "plan current -> case1": [
        "plan", "--from", "current", "--to", "case1", "--no-animation", "--out", "o",
    ],
    "ik case1": ["ik", "case1"],
}  # fmt: skip
GOAL_PLAN_RSS_MB = 500


def _tree(pid: int) -> list[int]:
    """``pid`` and its descendants (from /proc/*/stat's parent ids)."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat", encoding="ascii", errors="replace") as fh:
                    ppid = int(fh.read().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            children.setdefault(ppid, []).append(int(entry))
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo += children.get(p, [])
    return out


def _status_kib(pid: int, field: str) -> int:
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1])
    except (OSError, ValueError):
        pass
    return 0


def measure(argv: list[str], cwd: Path, env: dict, limit_mib: int | None = None) -> dict:
    """One run of ``argv``: exit code, seconds, max RSS (MB), tree RSS peak (MB), VmPeak (MiB)."""

    def limit() -> None:
        if limit_mib is not None:
            resource.setrlimit(resource.RLIMIT_AS, (limit_mib << 20, limit_mib << 20))

    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-m", "smsrs_plan", *argv],
        cwd=cwd,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        preexec_fn=limit,
    )
    peaks = {"tree_kib": 0, "vmpeak_kib": 0}
    done = threading.Event()

    def sample() -> None:
        while not done.is_set():
            pids = _tree(proc.pid)
            peaks["tree_kib"] = max(peaks["tree_kib"], sum(_status_kib(p, "VmRSS") for p in pids))
            peaks["vmpeak_kib"] = max(peaks["vmpeak_kib"], _status_kib(proc.pid, "VmPeak"))
            done.wait(0.02)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    stderr = proc.stderr.read().decode("utf-8", "replace") if proc.stderr else ""
    _, status, usage = os.wait4(proc.pid, 0)
    done.set()
    sampler.join()
    proc.returncode = os.waitstatus_to_exitcode(status)
    lines = [
        line
        for line in stderr.strip().splitlines()
        if not (line.endswith(" ...") or ": done in " in line or ": warning: " in line)
    ]
    return {
        "code": proc.returncode,
        "seconds": time.perf_counter() - t0,
        "max_rss_mb": usage.ru_maxrss * 1024 / 1e6,
        "tree_rss_mb": peaks["tree_kib"] * 1024 / 1e6,
        "vmpeak_mib": peaks["vmpeak_kib"] / 1024,
        "line": lines[-1] if lines else "",
    }


def smallest_limit(argv: list[str], cwd: Path, env: dict, step: int, hi: int) -> int | None:
    """The smallest RLIMIT_AS (MiB, a multiple of ``step``) under which ``argv`` exits 0."""
    if measure(argv, cwd, env, hi)["code"] != 0:
        return None
    lo = 0  # fails (or is not known to succeed) at lo, succeeds at hi
    while hi - lo > step:
        mid = (lo + hi) // 2 // step * step
        if mid <= lo:
            break
        if measure(argv, cwd, env, mid)["code"] == 0:
            hi = mid
        else:
            lo = mid
    return hi


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--step", type=int, default=25, help="MiB of the limit's bisection")
    parser.add_argument("--code", type=Path, default=None, help="the checkout to measure")
    parser.add_argument("--no-limits", action="store_true", help="skip the RLIMIT_AS part")
    args = parser.parse_args()
    env = dict(os.environ)
    if args.code is not None:
        env["PYTHONPATH"] = str(args.code.resolve())
    print(f"memory: {describe_machine()}; code {args.code or 'this tree'}")
    with tempfile.TemporaryDirectory(prefix="smsrs-memory-") as tmp:
        env["SMSRS_PLAN_CACHE"] = str(Path(tmp) / "cache")
        cwd = Path(tmp)
        rows = []
        for label, argv in COMMANDS.items():
            measure(argv, cwd, env)  # fills the compile cache: not counted
            runs = [measure(argv, cwd, env) for _ in range(args.runs)]
            bad = [r for r in runs if r["code"] != 0]
            if bad:
                print(f"{label}: exit {bad[0]['code']}: {bad[0]['line']}")
            rows.append((label, argv, runs))
        print("\n| command | runs | max RSS (MB) | RSS with children (MB) | VmPeak (MiB) | s |")
        print("|---|---|---|---|---|---|")
        for label, _, runs in rows:

            def span(key: str, runs=runs) -> str:
                values = [r[key] for r in runs]
                return f"{statistics.median(values):.0f} ({min(values):.0f}-{max(values):.0f})"

            print(
                f"| {label} | {len(runs)} | {span('max_rss_mb')} | {span('tree_rss_mb')} | "
                f"{span('vmpeak_mib')} | {span('seconds')} |"
            )
        plan_rss = max(r["max_rss_mb"] for r in rows[0][2])
        verdict = "met" if plan_rss < GOAL_PLAN_RSS_MB else "NOT met"
        print(
            f"goal: a default plan under {GOAL_PLAN_RSS_MB} MB of RSS: {verdict} ({plan_rss:.0f})"
        )
        if args.no_limits:
            return 0
        print("\n| command | under RLIMIT_AS 400 MiB | s | its line | smallest limit it runs in |")
        print("|---|---|---|---|---|")
        for label, argv, _ in rows:
            at400 = measure(argv, cwd, env, 400)
            least = smallest_limit(argv, cwd, env, args.step, 2000)
            print(
                f"| {label} | exit {at400['code']} | {at400['seconds']:.1f} | "
                f"{at400['line'][:110] or '-'} | {least if least else '> 2000'} MiB |"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
