"""The margin matrix: `plan` at clearance margins of 5-50 mm, every attitude mode, and detours.

Rows, planned one after the other in one process (`smsrs_plan.plan`, seed 0, defaults otherwise):

- the paper's cases: `current -> case1..3` at every --margins-mm, base attitude free, keep,
  target and hold (the IK goal of a case whose task brings two modules together keeps the margin by
  1 µm: the motion ends at a grazing contact the certified check must settle);
- detour pairs: the seeded random colliding pairs of `benchmarks/detours.py` (states keeping
  --pair-gap-mm, their straight segment colliding) at every --pair-margins-mm, free, keep and hold;
- tight detour pairs: the pairs of states keeping at least 5 mm, each at the margin
  "its closer end's clearance − 1 µm" (an end as close to the margin as an IK goal), free.

Per row: the exit code the command line would give (0 planned, 3 no plan), the route (straight
or detour), the trajectory mode, the certified lower bound of the moving pairs' clearance over
the executed motion (`res.check.clearance_lower_bound_m`), the smallest clearance found at the
checked points (`min_clearance_m`) and at the trajectory samples (`sample_clearance_varying_m`),
the duration and the wall time. A row fails when it does not plan or its bound is below the
margin; the script exits 1 when one does. tests/planning/test_margins.py runs a few rows.

    .venv/bin/python benchmarks/margins.py [--margins-mm 5 10 20 30 40 50] [--pairs 4]
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from detours import colliding_pairs  # noqa: E402
from machine import describe_machine  # noqa: E402

from smsrs_plan import load_chain, plan  # noqa: E402
from smsrs_plan.model.files import InputError  # noqa: E402
from smsrs_plan.model.kinematics import kinematics, pair_clearances_m  # noqa: E402
from smsrs_plan.planning.result import PlanningError  # noqa: E402

CASES = ("case1", "case2", "case3")
MODES = ("free", "keep", "target", "hold")
PAIR_MODES = ("free", "keep", "hold")
TIGHT_GAP_M = 1e-6  # a tight pair's closer end keeps the margin by this (as an IK goal does)


def plan_row(start, goal, margin_m: float, mode: str) -> dict:
    """One plan and what the table shows of it; ``ok`` when it planned and its certified bound
    keeps the margin."""
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the paper's printed rotations are projected
            res = plan(start, goal, clearance_margin_m=margin_m, base_attitude=mode, seed=0)
    except (PlanningError, InputError) as err:
        code = 2 if isinstance(err, InputError) else 3
        return {"exit": code, "ok": False, "message": str(err), "wall_s": time.perf_counter() - t0}
    chk = res.check
    return {
        "exit": 0 if res.success else 1,
        "ok": bool(chk.success and chk.clearance_lower_bound_m >= margin_m),
        "route": "straight" if res.direct else "detour",
        "trajectory": res.trajectory.mode,
        "bound_m": chk.clearance_lower_bound_m,
        "found_m": chk.min_clearance_m,
        "pair": "-".join(chk.closest_pair),
        "samples_m": float(np.min(res.sample_clearance_varying_m)),
        "duration_s": res.trajectory.duration_s,
        "wall_s": time.perf_counter() - t0,
        "message": chk.message,
    }


def tight_pairs(n_pairs: int, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """(start, goal, margin) of the detour pairs of states keeping 5 mm whose closer end's
    moving-pair clearance minus 1 µm is a margin of 5-50 mm."""
    chain = load_chain("smsrs9")
    moving = kinematics(chain).moving
    out = []
    for q0, q1, _ in colliding_pairs(chain, 4 * n_pairs, seed, 5e-3):
        gap = min(pair_clearances_m(chain, q)[moving].min() for q in (q0, q1))
        if 5e-3 <= gap - TIGHT_GAP_M <= 5e-2:
            out.append((q0, q1, float(gap - TIGHT_GAP_M)))
        if len(out) == n_pairs:
            break
    return out


def _print(label: str, margin_m: float, mode: str, row: dict) -> None:
    if row["exit"] not in (0, 1):
        print(f"{label:<10}{margin_m * 1e3:>10.4f}  {mode:<7}{row['exit']:>5}  {row['message']}")
        return
    print(
        f"{label:<10}{margin_m * 1e3:>10.4f}  {mode:<7}{row['exit']:>5}  {row['route']:<9}"
        f"{row['trajectory']:<13}{row['bound_m'] * 1e3:>10.4f}{row['found_m'] * 1e3:>10.4f}"
        f"{row['samples_m'] * 1e3:>10.4f}  {row['pair']:<7}{row['duration_s']:>9.2f}"
        f"{row['wall_s']:>8.1f}" + ("" if row["ok"] else "  FAILS")
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--margins-mm", nargs="+", type=float, default=[5, 10, 20, 30, 40, 50])
    parser.add_argument("--cases", nargs="+", default=list(CASES))
    parser.add_argument("--modes", nargs="+", default=list(MODES))
    parser.add_argument("--pairs", type=int, default=4, help="detour pairs (and tight pairs)")
    parser.add_argument("--pair-gap-mm", type=float, default=60.0)
    parser.add_argument("--pair-margins-mm", nargs="+", type=float, default=[5, 20, 50])
    args = parser.parse_args()
    logging.disable(logging.WARNING)
    print(describe_machine())
    print(
        f"{'row':<10}{'margin mm':>10}  {'mode':<7}{'exit':>5}  {'route':<9}{'trajectory':<13}"
        f"{'bound mm':>10}{'found mm':>10}{'samples mm':>10}  {'pair':<7}{'dur. s':>9}"
        f"{'wall s':>8}"
    )
    failed = 0
    for case in args.cases:
        for margin in args.margins_mm:
            for mode in args.modes:
                row = plan_row("current", case, margin * 1e-3, mode)
                _print(case, margin * 1e-3, mode, row)
                failed += not row["ok"]
    chain = load_chain("smsrs9")
    pairs = colliding_pairs(chain, args.pairs, 0, args.pair_gap_mm * 1e-3)
    for k, (q0, q1, _) in enumerate(pairs):
        for margin in args.pair_margins_mm:
            for mode in PAIR_MODES:
                row = plan_row(q0, q1, margin * 1e-3, mode)
                _print(f"pair{k}", margin * 1e-3, mode, row)
                failed += not row["ok"]
    for k, (q0, q1, margin_m) in enumerate(tight_pairs(args.pairs)):
        row = plan_row(q0, q1, margin_m, "free")
        _print(f"tight{k}", margin_m, "free", row)
        failed += not row["ok"]
    print(f"{failed} rows fail")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
