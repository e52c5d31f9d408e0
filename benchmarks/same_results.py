"""Do two versions of the project give the same numbers? Record them, then compare two records.

    python benchmarks/same_results.py record out/before.json     # on the old code
    python benchmarks/same_results.py record out/after.json      # on the new code
    python benchmarks/same_results.py compare out/before.json out/after.json

``record`` runs, each as a whole ``smsrs-plan`` process (the command line is the interface both
versions share): ``ik case1..3 --json`` for seeds 0-9 with the methods ``fast`` and
``shcp+ipopt``; ``plan --from current --to case1..3 --json``; plans between seeded random
colliding state pairs (detours; ``--pairs``, default 4), the first also with ``--path pathopt``,
``--path detour+shorten`` and ``--trajectory rest-to-rest``; ``plan --from current --to case3
--base-attitude keep`` (unless ``--no-keep``); ``bench --runs 2 --iterations 50`` over every
algorithm on case1..3. Wall times, versions and paths are left out of the record.
``compare`` prints, per quantity, whether it is bit-identical and else the largest difference
(wall times inside messages, "in 0.222 s", are masked).
Options: ``--seeds N`` (default 10), ``--quick`` (seeds 0-1, bench on case1 only).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CLI = [sys.executable, "-m", "smsrs_plan.cli"]
_VOLATILE = {
    "timing_s",
    "versions",
    "time_s",
    "source",
    "wall_time_s",
    "global_time_s",
    "polish_time_s",
    "seconds",
    "files",
    "elapsed_s",
}


def _strip(value):
    """The record without wall times, versions and file paths."""
    if isinstance(value, dict):
        return {k: _strip(v) for k, v in value.items() if k not in _VOLATILE}
    if isinstance(value, list):
        return [_strip(v) for v in value]
    return value


def _run(args: list[str], refused_ok: bool = False) -> tuple[int, str]:
    """Exit code and stdout of one command; with ``refused_ok`` exits 2 and 3 (bad input, no
    plan) are results too, and stdout is then the JSON of the refusal's message."""
    proc = subprocess.run(CLI + args, capture_output=True, text=True, cwd=ROOT)
    if refused_ok and proc.returncode in (2, 3):
        lines = [
            ln
            for ln in proc.stderr.splitlines()
            if ln.startswith("smsrs-plan: ") and not ln.startswith("smsrs-plan: warning")
        ]
        return proc.returncode, json.dumps({"refused": lines[-1] if lines else proc.stderr})
    if proc.returncode not in (0, 1):
        raise SystemExit(f"{' '.join(args)} failed ({proc.returncode}): {proc.stderr.strip()}")
    return proc.returncode, proc.stdout


MARGINS_M = ("0.005", "0.02", "0.05")
MODES = ("free", "keep", "target")
_ROW = (
    "alpha_deg = 90.0\na_m = 0.0\nd_m = {d}\ntheta_offset_deg = 90.0\nq_min_deg = -90.0\n"
    "q_max_deg = 90.0\nvelocity_max_deg_s = 10.0\nacceleration_max_deg_s2 = 5.0\n"
    "jerk_max_deg_s3 = 10.0\n"
)


def small_chain(folder: Path, modules: int) -> Path:
    """A chain of two (base, a1: three joints; side b only the virtual joint's fixed row) or
    three modules (and b1 behind three more joints), as the tests' small chains are."""
    mod = '[[modules]]\nname = "{n}"\nside = "{s}"\nlink = {k}\nradius_m = 0.3464101615137755\n\n'
    text = f'name = "small{modules}"\n\n' + mod.format(n="base", s="base", k=0)
    text += mod.format(n="a1", s="a", k=3)
    if modules == 3:
        text += mod.format(n="b1", s="b", k=4)
    for d in (0.0, 0.0, 0.8):
        text += "[[side_a]]\n" + _ROW.format(d=d) + "\n"
    text += "[[side_b]]\nfixed = true\nalpha_deg = 180.0\na_m = 0.0\nd_m = 0.0\ntheta_deg = 0.0\n\n"
    if modules == 3:
        for d in (0.0, 0.0, 0.8):
            text += "[[side_b]]\n" + _ROW.format(d=d) + "\n"
    path = folder / f"small{modules}.toml"
    path.write_text(text)
    return path


def _plan_row(out: dict, label: str, args: list[str], folder: Path) -> None:
    code, text = _run(
        ["plan", *args, "--json", "--no-animation", "--out", str(folder / label.replace(" ", "_"))],
        refused_ok=True,
    )
    out["plan"][label] = {"exit": code, **_strip(json.loads(text))}
    print(f"plan {label}: exit {code}", file=sys.stderr)


def record_matrix(out: dict, folder: Path) -> None:
    """Every attitude mode at every margin on the paper's cases, and the small chains."""
    for case in ("case1", "case2", "case3"):
        for margin in MARGINS_M:
            for mode in MODES:
                _plan_row(
                    out,
                    f"{case} {mode} margin {margin}",
                    ["--from", "current", "--to", case, "--base-attitude", mode]
                    + ["--clearance-margin-m", margin],
                    folder,
                )
    goals = {2: [math.degrees(0.3), 0.0, 0.0], 3: [30.0, -20.0, 10.0, 0.0, 25.0, 0.0]}
    for modules, goal in goals.items():
        chain = small_chain(folder, modules)
        start = folder / f"start{modules}.toml"
        start.write_text(f'chain = "{chain}"\nq_deg = {[0.0] * len(goal)}\n')
        end = folder / f"goal{modules}.toml"
        end.write_text(f'chain = "{chain}"\nq_deg = {goal}\n')
        for mode in ("free", "keep"):
            _plan_row(
                out,
                f"small{modules} {mode}",
                ["--from", str(start), "--to", str(end), "--base-attitude", mode],
                folder,
            )


def colliding_pairs(n_pairs: int, seed: int = 0, min_gap_m: float = 0.05):
    """Seeded random pairs of collision-free states (joint angles, deg) whose straight segment
    collides (1001 samples): only model-level functions, so that every version draws the same."""
    import numpy as np

    from smsrs_plan.model.chain import load_chain
    from smsrs_plan.model.kinematics import pair_clearances_m

    chain = load_chain("smsrs9")
    rng = np.random.default_rng([seed, 17])
    lo, hi = chain.q_min_rad, chain.q_max_rad

    def state():
        while True:
            q = lo + (hi - lo) * rng.random(lo.size)
            if pair_clearances_m(chain, q).min() >= min_gap_m:
                return q

    pairs = []
    s = np.linspace(0.0, 1.0, 1001)[:, None]
    while len(pairs) < n_pairs:
        q0, q1 = state(), state()
        if pair_clearances_m(chain, q0 + s * (q1 - q0)).min() < 0:
            pairs.append((np.degrees(q0).tolist(), np.degrees(q1).tolist()))
    return pairs


def _state_file(folder: Path, name: str, q_deg: list[float]) -> str:
    path = folder / f"{name}.toml"
    path.write_text('chain = "smsrs9"\nq_deg = [' + ", ".join(repr(v) for v in q_deg) + "]\n")
    return str(path)


def record(
    path: Path, seeds: int, quick: bool, n_pairs: int = 4, keep: bool = True, only: str = ""
) -> None:
    out: dict = {"ik": {}, "plan": {}, "bench": []}
    t0 = time.perf_counter()
    for case in ("case1", "case2", "case3") if only in ("", "ik") else ():
        for method in ("fast", "shcp+ipopt"):
            for seed in range(seeds):
                code, text = _run(["ik", case, "--method", method, "--seed", str(seed), "--json"])
                out["ik"][f"{case}/{method}/{seed}"] = {"exit": code, **_strip(json.loads(text))}
                print(f"ik {case} {method} seed {seed}: exit {code}", file=sys.stderr)
    with tempfile.TemporaryDirectory() as tmp:
        for case in ("case1", "case2", "case3") if only in ("", "plan") else ():
            code, text = _run(
                [
                    "plan",
                    "--from",
                    "current",
                    "--to",
                    case,
                    "--json",
                    "--no-animation",
                    "--out",
                    str(Path(tmp) / case),
                ]
            )
            out["plan"][case] = {"exit": code, **_strip(json.loads(text))}
            print(f"plan current -> {case}: exit {code}", file=sys.stderr)
        pairs = colliding_pairs(n_pairs) if only in ("", "plan") else []
        out["pairs_deg"] = pairs
        variants = [
            [],
            ["--path", "pathopt"],
            ["--path", "detour+shorten"],
            ["--trajectory", "rest-to-rest"],
        ]
        for k, (q0, q1) in enumerate(pairs):
            start = _state_file(Path(tmp), f"start{k}", q0)
            goal = _state_file(Path(tmp), f"goal{k}", q1)
            for extra in variants if k == 0 else variants[:1]:
                label = f"pair{k}" + "".join(f" {e}" for e in extra)
                code, text = _run(
                    [
                        "plan",
                        "--from",
                        start,
                        "--to",
                        goal,
                        "--json",
                        "--no-animation",
                        *extra,
                        "--out",
                        str(Path(tmp) / label.replace(" ", "_")),
                    ]
                )
                out["plan"][label] = {"exit": code, **_strip(json.loads(text))}
                print(f"plan {label}: exit {code}", file=sys.stderr)
        if keep and only in ("", "plan"):
            code, text = _run(
                [
                    "plan",
                    "--from",
                    "current",
                    "--to",
                    "case3",
                    "--base-attitude",
                    "keep",
                    "--json",
                    "--no-animation",
                    "--out",
                    str(Path(tmp) / "keep"),
                ]
            )
            out["plan"]["case3 keep"] = {"exit": code, **_strip(json.loads(text))}
            print(f"plan current -> case3 keep: exit {code}", file=sys.stderr)
        if only in ("", "matrix"):
            record_matrix(out, Path(tmp))
        cases = "case1" if quick else "case1,case2,case3"
        bench = Path(tmp) / "bench"
        if only not in ("", "bench"):
            out.pop("bench")
            out["record_time_s"] = time.perf_counter() - t0
            path.write_text(json.dumps(out, indent=1) + "\n")
            print(f"recorded {len(out['ik'])} IK runs, {len(out['plan'])} plans -> {path}")
            return
        _run(
            [
                "bench",
                "--cases",
                cases,
                "--runs",
                "2",
                "--iterations",
                "50",
                "--jobs",
                "2",
                "--no-plots",
                "--out",
                str(bench),
            ]
        )
        with open(bench / "runs.csv", newline="") as fh:
            out["bench"] = [_strip(row) for row in csv.DictReader(fh)]
    out["record_time_s"] = time.perf_counter() - t0
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(
        f"recorded {len(out['ik'])} IK runs, {len(out['plan'])} plans, {len(out['bench'])} bench "
        f"runs in {out['record_time_s']:.0f} s -> {path}"
    )


_WALL_TIME = re.compile(r"\bin \d+(?:\.\d+)? s\b")  # "found by OMPL RRTConnect in 0.222 s"


def _leaves(value, prefix=""):
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _leaves(v, f"{prefix}.{k}" if prefix else k)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _leaves(v, f"{prefix}[{i}]")
    elif isinstance(value, str):
        yield prefix, _WALL_TIME.sub("in (wall time) s", value)
    else:
        yield prefix, value


def _number(v):
    if isinstance(v, bool):
        return None
    if isinstance(v, (int, float)):
        return float(v)
    if isinstance(v, str):
        try:
            parts = [float(p) for p in v.split()]
        except ValueError:
            return None
        return parts if len(parts) > 1 else (parts[0] if parts else None)
    return None


def compare(a_path: Path, b_path: Path) -> int:
    a, b = json.loads(a_path.read_text()), json.loads(b_path.read_text())
    a.pop("record_time_s", None)
    b.pop("record_time_s", None)
    la, lb = dict(_leaves(a)), dict(_leaves(b))
    only_a = sorted(set(la) - set(lb))
    only_b = sorted(set(lb) - set(la))
    differ = []
    for key in sorted(set(la) & set(lb)):
        va, vb = la[key], lb[key]
        if va == vb:
            continue
        na, nb = _number(va), _number(vb)
        if isinstance(na, list) and isinstance(nb, list) and len(na) == len(nb):
            diff = max(abs(x - y) for x, y in zip(na, nb))
        elif isinstance(na, float) and isinstance(nb, float):
            diff = abs(na - nb)
        else:
            diff = math.nan
        differ.append((key, va, vb, diff))
    exits = [(k, va, vb) for k, va, vb, _ in differ if k.endswith(".exit")]
    if exits:  # an option that planned and now does not (or the reverse) comes first
        print(f"EXIT CODES CHANGED: {len(exits)}")
        for key, va, vb in exits:
            print(f"    {key}: {va} -> {vb}")
    groups: dict[str, list] = {}
    for key, *rest in differ:
        groups.setdefault(key.split(".")[0].split("[")[0], []).append((key, *rest))
    print(f"{len(la)} recorded values in {a_path.name}, {len(lb)} in {b_path.name}")
    print(
        f"identical: {len(set(la) & set(lb)) - len(differ)}; differ: {len(differ)}; "
        f"only in {a_path.name}: {len(only_a)}; only in {b_path.name}: {len(only_b)}"
    )
    for group, items in groups.items():
        numeric = [d for *_, d in items if not math.isnan(d)]
        print(
            f"  {group}: {len(items)} differ, largest numeric difference "
            f"{max(numeric) if numeric else float('nan'):.3g}"
        )
        for key, va, vb, d in sorted(items, key=lambda t: -(0 if math.isnan(t[3]) else t[3]))[:5]:
            print(f"    {key}: {str(va)[:60]} -> {str(vb)[:60]} (diff {d:.3g})")
    for label, keys in ((a_path.name, only_a), (b_path.name, only_b)):
        if keys:
            print(f"  only in {label}: " + ", ".join(keys[:8]) + (" ..." if len(keys) > 8 else ""))
    return 0 if not differ and not only_a else 1


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="what", required=True)
    r = sub.add_parser("record")
    r.add_argument("out", type=Path)
    r.add_argument("--seeds", type=int, default=10)
    r.add_argument("--quick", action="store_true")
    r.add_argument("--pairs", type=int, default=4, help="random colliding pairs planned")
    r.add_argument("--no-keep", action="store_true", help="skip the --base-attitude keep plan")
    r.add_argument(
        "--only", choices=("ik", "plan", "matrix", "bench"), default="", help="one group only"
    )
    c = sub.add_parser("compare")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    args = p.parse_args()
    if args.what == "record":
        record(
            args.out,
            2 if args.quick else args.seeds,
            args.quick,
            args.pairs,
            not args.no_keep,
            args.only,
        )
        return 0
    return compare(args.a, args.b)


if __name__ == "__main__":
    sys.exit(main())
