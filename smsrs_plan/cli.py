"""The ``smsrs-plan`` command line.

Bad input (a file, a field, a value) prints one line ``smsrs-plan: error: ...`` and exits 2.
``plan`` exits 3 when no plan exists (no collision-free IK solution or path); nothing is written.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import warnings
from pathlib import Path

from .model.files import InputError

__all__ = ["main"]


def _ik(args: argparse.Namespace) -> int:
    from .ik.solve import describe, solve_ik
    from .model.cases import load_case
    from .model.chain import load_chain

    chain = load_chain(args.chain) if args.chain else None
    case = load_case(args.case, chain)
    res = solve_ik(case, chain, method=args.method, seed=args.seed, iterations=args.iterations,
                   reached_tol=args.reached_tol, time_budget_s=args.time_budget)
    if args.json:
        print(json.dumps(res.to_json_dict(), indent=2))
    else:
        print(describe(res))
    return 0 if res.success else 1


def _bench(args: argparse.Namespace) -> int:
    from .bench.runs import parse_algorithms, progress_to_stderr, run_bench, write_outputs
    from .model.cases import load_case

    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise InputError(args.out, None, "--out must be a folder, and this is a file")
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    if not cases:
        raise InputError("--cases", None, "no case given")
    for case in cases:
        load_case(case)  # bad names fail here, before any run
    algorithms = parse_algorithms(args.algorithms)
    rows, histories = run_bench(cases, algorithms, runs=args.runs, iterations=args.iterations,
                                evaluations=args.evaluations, jobs=args.jobs,
                                first_seed=args.first_seed, progress=progress_to_stderr)
    written = write_outputs(args.out, rows, histories)
    if args.plots:
        from .bench.figures import plot_bench
        written += plot_bench(args.out)
    for path in written:
        print(path)
    return 0


def _plan(args: argparse.Namespace) -> int:
    from .planning.outputs import PLAN_FILES, plan_document, trajectory_csv, write_plan_files
    from .planning.pipeline import PlanningError, describe_plan, plan

    out = Path(args.out) if args.out else Path("out") / f"{_stem(args.from_)}-to-{_stem(args.to)}"
    if out.exists() and not out.is_dir():
        raise InputError(out, None, "--out exists and is not a folder")
    try:
        res = plan(args.from_, args.to, chain=args.chain, ik_select=args.ik_select, seed=args.seed,
                   method=args.method, iterations=args.iterations, dt_s=args.dt)
    except PlanningError as err:
        print(f"smsrs-plan: no plan: {err}", file=sys.stderr)
        return 3
    from .planning.figures import configuration_figure, png_bytes, trajectory_figure  # matplotlib only here

    doc = plan_document(res)
    files = {"trajectory.csv": trajectory_csv(res),
             "configuration.png": png_bytes(configuration_figure(res)),
             "trajectory.png": png_bytes(trajectory_figure(res)),
             "plan.json": json.dumps(doc, indent=2) + "\n"}
    write_plan_files(out, files)
    where = f"files in {out}/: {', '.join(PLAN_FILES)}"
    if args.json:
        print(json.dumps(doc, indent=2))
        print(where, file=sys.stderr)
    else:
        print(describe_plan(res))
        print(where)
    return 0


def _stem(ref: str) -> str:
    name = Path(ref).name
    return name.rsplit(".", 1)[0] if name.endswith((".toml", ".json")) else name


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, not {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number, not {text}")
    return value


def _whole_number(minimum: int, rule: str):
    """An argparse type: a whole number ≥ ``minimum``; ``rule`` says so in the error."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a whole number, not {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{rule}, not {value}")
        return value
    return parse


_positive_int = _whole_number(1, "must be at least 1")
_seed = _whole_number(0, "must not be negative")


def _add_ik_options(parser: argparse.ArgumentParser, *, chain_default: str) -> None:
    """The options every command that solves an IK shares."""
    from .search.registry import IK_METHODS as METHODS

    parser.add_argument("--chain", help=f"chain file or bundled name (default: {chain_default})")
    parser.add_argument("--method", default="fast", choices=METHODS, metavar="METHOD",
                        help="IK method: fast (default; multistart screening + IPOPT), "
                             "shcp+ipopt (the paper's SHCP, then IPOPT), or one of "
                             + ", ".join(m for m in METHODS if m not in ("fast", "shcp+ipopt")))
    parser.add_argument("--seed", type=_seed, default=0, help="random seed (default 0)")
    parser.add_argument("--iterations", type=_positive_int, default=1000,
                        help="iterations of the global search (default 1000, as in the paper)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="smsrs-plan",
        description="Inverse kinematics and reconfiguration planning for space modular "
                    "self-reconfigurable satellites.")
    sub = parser.add_subparsers(dest="command", required=True)
    ik = sub.add_parser("ik", help="solve the inverse kinematics of a case",
                        description="Solve the inverse kinematics of a case (bundled name such as "
                                    "case1, or a path to a case file).")
    ik.add_argument("case", help="bundled case name (case1, case2, case3, contact) or a case file")
    _add_ik_options(ik, chain_default="the one the case names")
    ik.add_argument("--reached-tol", type=_positive_float, default=1e-10,
                    help="fitness up to which the target counts as reached (default 1e-10)")
    ik.add_argument("--time-budget", type=_positive_float, default=None, metavar="SECONDS",
                    help="fast method: start no new search after this wall time")
    ik.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    ik.set_defaults(run=_ik)

    pl = sub.add_parser("plan", help="plan the motion from a configuration to the one a task asks for",
                        description="Plan a collision-free, jerk-limited joint trajectory from a start "
                                    "configuration to the configuration a task asks for, and write "
                                    "trajectory.csv, plan.json, configuration.png and trajectory.png.")
    pl.add_argument("--from", dest="from_", required=True, metavar="START",
                    help="start: 'current' (cases/current.toml), a state file (q_deg), or a case "
                         "(its IK is solved first)")
    pl.add_argument("--to", required=True, metavar="GOAL",
                    help="goal: a case (bundled name or file; its IK is solved) or a state file")
    pl.add_argument("--out", help="output folder (default out/<from>-to-<to>/)")
    pl.add_argument("--dt", type=_positive_float, default=0.1,
                    help="trajectory sample period in seconds (default 0.1)")
    pl.add_argument("--ik-select", choices=("nearest", "best"), default="nearest",
                    help="nearest (default): among equally accurate IK solutions the one nearest "
                         "the start; best: the IK's own solution")
    _add_ik_options(pl, chain_default="the one the files name")
    pl.add_argument("--json", action="store_true", help="print plan.json's content on stdout too")
    pl.set_defaults(run=_plan)

    bench = sub.add_parser("bench", help="compare the IK algorithms over many seeded runs",
                           description="The paper's comparison: every algorithm on every case, "
                                       "--runs seeded runs each; writes runs.csv, tables.md, "
                                       "history_<case>.npz and plots into --out.")
    bench.add_argument("--cases", default="case1,case2,case3",
                       help="comma-separated cases (default case1,case2,case3)")
    bench.add_argument("--algorithms", default="all",
                       help="comma-separated methods or groups: paper (SHCP and the 15 compared "
                            "algorithms), gradient (ipopt and every <algorithm>+ipopt), all "
                            "(default)")
    bench.add_argument("--runs", type=_positive_int, default=10,
                       help="seeded runs per case and algorithm (default 10)")
    bench.add_argument("--first-seed", type=_seed, default=0, help="seed of the first run")
    bench.add_argument("--iterations", type=_positive_int, default=1000,
                       help="iterations per run (default 1000, as in the paper)")
    bench.add_argument("--evaluations", type=_positive_int, default=None,
                       help="instead: the same number of fitness evaluations for every run")
    bench.add_argument("--jobs", type=_positive_int, default=os.cpu_count() or 1,
                       help="worker processes (default: the machine's CPU count)")
    bench.add_argument("--out", default="out/bench", help="output folder (default out/bench)")
    bench.add_argument("--no-plots", dest="plots", action="store_false",
                       help="skip the PNG figures")
    bench.set_defaults(run=_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            code = args.run(args)
        except InputError as err:
            _flush_warnings(caught)
            print(f"smsrs-plan: error: {err}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("smsrs-plan: interrupted", file=sys.stderr)
            return 130
    _flush_warnings(caught)
    return code


def _flush_warnings(caught: list) -> None:
    for w in caught:
        if issubclass(w.category, UserWarning):
            print(f"smsrs-plan: warning: {w.message}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
