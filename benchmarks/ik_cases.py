"""Accuracy and wall time of solve_ik on the paper's three cases, and SHCP alone vs the paper.

    .venv/bin/python benchmarks/ik_cases.py [--seeds 10] [--out FILE.md]

For each case and seed 0..N-1 it runs ``solve_ik`` with the paper's pipeline ``shcp+ipopt`` and with
``shcp`` alone (the paper's 1000 iterations), one solve at a time so the wall times are not
disturbed by each other, and prints Markdown tables: fitness reached per seed, the median wall
time, and SHCP's mean/best/worst/std/median beside the paper's SHCP column (Tables 3-5, f1-f3).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from smsrs_plan import load_case, solve_ik

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import describe_machine  # noqa: E402

# The paper's SHCP ("MY-PSO") column, Table 4 (the same numbers open Tables 3 and 5).
PAPER_SHCP = {
    "case1": {
        "mean": 8.29e-3,
        "best": 7.21e-12,
        "worst": 4.12e-2,
        "std": 1.66e-2,
        "median": 5.20e-6,
    },
    "case2": {
        "mean": 3.92e-2,
        "best": 1.48e-2,
        "worst": 8.47e-2,
        "std": 1.90e-2,
        "median": 3.97e-2,
    },
    "case3": {
        "mean": 1.21e-2,
        "best": 9.97e-16,
        "worst": 6.99e-2,
        "std": 2.58e-2,
        "median": 1.21e-15,
    },
}
BARS = {"case1": 1e-12, "case2": 1.01 * 2.842e-3, "case3": 1e-12}


def stats(values: list[float]) -> dict[str, float]:
    v = np.array(values)
    return {
        "mean": v.mean(),
        "best": v.min(),
        "worst": v.max(),
        "std": v.std(ddof=1),
        "median": float(np.median(v)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--cases", nargs="+", default=["case1", "case2", "case3"])
    parser.add_argument("--out", help="also write the Markdown to this file")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    out = [
        f"Machine: {describe_machine()}. Command: `python benchmarks/ik_cases.py --seeds {args.seeds}`.",
        "",
    ]
    rows_fast, rows_paper = [], []
    for name in args.cases:
        case = load_case(name)
        solved, shcp_only = [], []
        for seed in range(args.seeds):
            t0 = time.perf_counter()
            res = solve_ik(case, method="shcp+ipopt", seed=seed)
            wall = time.perf_counter() - t0
            solved.append((res.fitness, res.collision_free, wall))
            g = solve_ik(case, method="shcp", seed=seed)
            shcp_only.append(g.fitness)
            print(
                f"{name} seed {seed}: shcp+ipopt {res.fitness:.6e} "
                f"({'free' if res.collision_free else 'COLLIDES'}, {wall:.2f} s), "
                f"shcp {g.fitness:.3e}",
                file=sys.stderr,
                flush=True,
            )
        fits = [f for f, _, _ in solved]
        ok = sum(f <= BARS[name] and free for f, free, _ in solved)
        rows_fast.append(
            f"| {name} | {min(fits):.4e} | {max(fits):.4e} | {BARS[name]:.4g} | "
            f"{ok}/{len(solved)} | {statistics.median(w for *_, w in solved):.2f} |"
        )
        ours, paper = stats(shcp_only), PAPER_SHCP[name]
        for key in ("mean", "best", "worst", "std", "median"):
            rows_paper.append(f"| {name} | {key} | {ours[key]:.3e} | {paper[key]:.3e} |")
    out += [
        f'`solve_ik(method="shcp+ipopt")` (1000 iterations), seeds 0..{args.seeds - 1}:',
        "",
        "| case | best fitness | worst fitness | bar | seeds meeting the bar, collision-free | median wall time (s) |",
        "|---|---|---|---|---|---|",
        *rows_fast,
        "",
        f"`shcp` alone, 1000 iterations, {args.seeds} seeds, beside the paper's SHCP (Table 4):",
        "",
        "| case | statistic | this project | paper |",
        "|---|---|---|---|",
        *rows_paper,
    ]
    text = "\n".join(out)
    print(text)
    if args.out:
        from smsrs_plan.writing import write_atomic

        write_atomic(args.out, text + "\n")


if __name__ == "__main__":
    main()
