"""Detours: `plan` on seeded random colliding pairs, and OMPL's own planners side by side.

Generator (seeded): joint vectors drawn uniformly inside the joint limits; a state is kept when
every module pair keeps at least --min-gap-mm; a pair of such states is kept when the certified
motion check finds a real collision on the straight segment between them. Each pair then runs,
interleaved in this order in one process:

- plan: `smsrs_plan.plan(start, goal)` with the defaults (OMPL RRTConnect + the certified motion
  check, non-stop trajectory), wall time of the whole call; each plan also reports the
  rest-to-rest trajectory through the same waypoints (what `plan --trajectory rest-to-rest`
  executes), the duration the non-stop one is compared with;
- plan --path detour+shorten: the same detour, then shortened by IPOPT (`pathopt.shorten_path`);
- ompl-RRTConnect, ompl-BKPIECE1: OMPL as it comes, the project's compiled clearance as the
  state validity checker (every moving pair above 1 mm), OMPL's discrete motion validator at its
  default resolution, `simplifySolution`, time limit --ompl-time;
- pathopt (the first --pathopt pairs, default all; it takes seconds): the CasADi path
  optimisation, timed rest to rest: the former route, what `plan` did before detours;
- toppra (when installed: `pip install -e ".[peers]"`): the time-optimal parametrisation of a
  cubic spline through the plan's waypoints under the velocity and acceleration limits only
  (toppra has no jerk limits): a lower bound of sorts for the non-stop duration on that path, its
  jerk reported against the limit, its timed motion put through `check_timed`.

Durations are put beside three references: rest-to-rest through the plan's own waypoints, the
former route's (pathopt + rest-to-rest), and the pair's bound: the straight rest-to-rest motion
from start to goal, collision or not, which no trajectory from rest to rest can beat (its
slowest joint's own time-optimal move).

Every answer is re-checked independently: the piecewise straight path with
`motion_check.check_path` (certified or not), the plan's trajectory samples with
`pair_clearances_m`.

    .venv/bin/python benchmarks/detours.py [--pairs 50] [--seed 0] [--pathopt 50]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import describe_machine  # noqa: E402

from smsrs_plan import load_chain, plan  # noqa: E402
from smsrs_plan.model.kinematics import pair_clearances_m  # noqa: E402
from smsrs_plan.planning.motion_check import batch_clearance, check_path, check_segment  # noqa: E402
from smsrs_plan.planning.paths.detour import joint_space  # noqa: E402
from smsrs_plan.planning.paths.pathopt import find_path  # noqa: E402


def colliding_pairs(chain, n_pairs: int, seed: int, min_gap_m: float):
    rng = np.random.default_rng([seed, 11])
    lo, hi = chain.q_min_rad, chain.q_max_rad

    def state():
        while True:
            q = lo + (hi - lo) * rng.random(lo.size)
            if pair_clearances_m(chain, q).min() >= min_gap_m:
                return q

    pairs = []
    while len(pairs) < n_pairs:
        q0, q1 = state(), state()
        chk = check_segment(chain, q0, q1)
        if chk.collision:
            s = np.linspace(0, 1, 1001)[:, None]
            depth = -pair_clearances_m(chain, q0 + s * (q1 - q0)).min()
            pairs.append((q0, q1, depth))
    return pairs


def ompl_plain(chain, q0, q1, planner: str, time_limit_s: float, seed: int, clearance_m=1e-3):
    """OMPL as it comes: a state validity checker only (the project's compiled clearance)."""
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    ou.RNG.setSeed(seed + 1)
    clear = batch_clearance(chain)
    n = chain.n_joints
    space = joint_space(chain)
    count = [0]

    def valid(s) -> bool:
        count[0] += 1
        return bool(clear(np.fromiter((s[k] for k in range(n)), float, n)).min() > clearance_m)

    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(valid)
    st, gl = space.allocState(), space.allocState()
    for k in range(n):
        st[k], gl[k] = float(q0[k]), float(q1[k])
    ss.setStartAndGoalStates(st, gl)
    ss.setPlanner(getattr(og, planner)(ss.getSpaceInformation()))
    t0 = time.perf_counter()
    ss.solve(time_limit_s)
    ok = bool(ss.haveExactSolutionPath())
    W = None
    if ok:
        ss.simplifySolution()
        p = ss.getSolutionPath()
        W = np.array([[p.getState(i)[k] for k in range(n)] for i in range(p.getStateCount())])
    t = time.perf_counter() - t0
    del ss
    return ok, W, t, count[0]


def cli_processes(runs: int) -> None:
    """Whole processes, as a user runs them, on the crossing pair: today's route and the new one,
    interleaved."""
    import subprocess

    data = Path(__file__).resolve().parents[1] / "tests" / "data"
    routes = {
        "--path pathopt --trajectory rest-to-rest (before)": [
            "--path",
            "pathopt",
            "--trajectory",
            "rest-to-rest",
        ],
        "default (detour, nonstop)": [],
        "--path detour+shorten": ["--path", "detour+shorten"],
    }
    times = {k: [] for k in routes}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(runs):
            for k, (name, extra) in enumerate(routes.items()):
                t0 = time.perf_counter()
                done = subprocess.run(
                    [
                        sys.executable,
                        "-m",
                        "smsrs_plan.cli",
                        "plan",
                        "--from",
                        str(data / "crossing_start.toml"),
                        "--to",
                        str(data / "crossing_goal.toml"),
                        "--out",
                        str(Path(tmp) / f"run{r}-route{k}"),
                        "--quiet",
                        *extra,
                    ],
                    capture_output=True,
                    text=True,
                )
                times[name].append(time.perf_counter() - t0)
                if done.returncode != 0:
                    print(f"{name}: exit {done.returncode}: {done.stderr.strip()}")
    print()
    print(
        f"whole `smsrs-plan plan --from tests/data/crossing_start.toml --to "
        f"tests/data/crossing_goal.toml` processes, {runs} each, interleaved:"
    )
    for name, ts in times.items():
        print(
            f"  {name}: median {statistics.median(ts):.2f} s (min {min(ts):.2f}, max {max(ts):.2f})"
        )


def toppra_route(chain, W):
    """toppra along a cubic spline through ``W`` (velocity and acceleration limits; no jerk)."""
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    from smsrs_plan.planning.motion_check import check_timed

    ta.setup_logging("WARNING")
    t0 = time.perf_counter()
    seg = np.linalg.norm(np.diff(W, axis=0), axis=1)
    path = ta.SplineInterpolator(np.r_[0.0, np.cumsum(seg)] / seg.sum(), W)
    v, a = chain.velocity_max_rad_s, chain.acceleration_max_rad_s2
    inst = algo.TOPPRA(
        [
            constraint.JointVelocityConstraint(np.c_[-v, v]),
            constraint.JointAccelerationConstraint(np.c_[-a, a]),
        ],
        path,
        parametrizer="ParametrizeConstAccel",
        gridpoints=np.linspace(0, 1, 401),
    )
    traj = inst.compute_trajectory()
    t_s = time.perf_counter() - t0
    if traj is None:
        return None
    T = float(traj.duration)
    t = np.linspace(0, T, 4001)
    jerk = np.abs(np.diff(traj(t, 2), axis=0) / np.diff(t)[:, None]) / chain.jerk_max_rad_s3
    chk = check_timed(chain, lambda x: (traj(np.atleast_1d(x)), traj(np.atleast_1d(x), 1)), T)
    return {
        "duration_s": T,
        "time_s": t_s,
        "jerk_ratio": float(jerk.max()),
        "certified": bool(chk.success),
    }


def straight_s(chain, q0, q1) -> float:
    """The straight rest-to-rest motion's duration (s), collision or not: the slowest joint's own
    time-optimal move from q0 to q1 at its limits. No motion from rest at q0 to rest at q1 is
    shorter, whatever its path: a bound on every trajectory of the pair."""
    from smsrs_plan.planning.timing.trajectory import plan_trajectory

    return plan_trajectory(np.vstack([q0, q1]), chain).duration_s


def pct(values, q):
    return float(np.percentile(values, q)) if values else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--min-gap-mm", type=float, default=10.0)
    parser.add_argument("--ompl-time", type=float, default=10.0)
    parser.add_argument("--pathopt", type=int, default=50, help="pairs also run through pathopt")
    parser.add_argument(
        "--cli-runs",
        type=int,
        default=3,
        help="whole `smsrs-plan plan` processes per route on tests/data/crossing_*",
    )
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    try:
        import toppra  # noqa: F401

        with_toppra = True
    except ImportError:
        with_toppra = False
    chain = load_chain("smsrs9")
    print(f"machine: {describe_machine()}")
    print(
        f"started {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime(time.time()))}; the machine is shared "
        "with other developers' jobs: times are noisy, compare within this run"
    )
    pairs = colliding_pairs(chain, args.pairs, args.seed, args.min_gap_mm * 1e-3)
    depth = [d for *_, d in pairs]
    print(
        f"{len(pairs)} pairs (seed {args.seed}): straight segment overlaps by {min(depth):.3f} .. "
        f"{max(depth):.3f} m (median {statistics.median(depth):.3f} m)"
    )
    routes = {"plan": {}, "plan --path detour+shorten": {"path_method": "detour+shorten"}}
    rows = {k: [] for k in (*routes, "ompl-RRTConnect", "ompl-BKPIECE1", "pathopt")}
    plan("current", "current")  # warm-up: compiles the clearance once (cached on disk after)
    from smsrs_plan.planning.paths.pathopt import shorten_path

    t0 = time.perf_counter()
    shorten_path(chain, np.vstack([pairs[0][0], pairs[0][1]]))  # warm-up: builds the NLP once
    print(
        f"detour+shorten: building its NLP took {time.perf_counter() - t0:.2f} s (once per process)"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for i, (q0, q1, d) in enumerate(pairs):
            files = []
            for tag, q in (("start", q0), ("goal", q1)):
                f = Path(tmp) / f"pair{i}_{tag}.toml"
                f.write_text(f'chain = "smsrs9"\nq_deg = {np.degrees(q).tolist()}\n')
                files.append(f)
            for route, options in routes.items():
                t0 = time.perf_counter()
                try:
                    res = plan(files[0], files[1], seed=args.seed, **options)
                    ok = True
                except Exception as err:  # PlanningError: no plan
                    res, ok = None, False
                    print(f"pair {i}: {route} failed: {err}")
                t = time.perf_counter() - t0
                row = {"ok": ok, "time_s": t, "path_s": res.timing_s["path"] if ok else t}
                if ok:
                    again = check_path(chain, res.waypoints_rad)
                    samples = pair_clearances_m(chain, res.trajectory.q_rad).min()
                    row.update(
                        certified=bool(res.check.success and again.success and samples > 0),
                        duration_s=res.trajectory.duration_s,
                        rest_s=res.trajectory.rest_to_rest_duration_s,
                        mode=res.trajectory.mode,
                        waypoints=len(res.waypoints_rad),
                        bound_s=straight_s(chain, q0, q1),
                        bound_m=res.check.clearance_lower_bound_m,
                        checks=res.path.n_configurations,
                    )
                rows[route].append(row)
                if route == "plan" and ok and with_toppra:
                    row["toppra"] = toppra_route(chain, res.waypoints_rad)
            for name in ("RRTConnect", "BKPIECE1"):
                okp, W, tp, n_checks = ompl_plain(chain, q0, q1, name, args.ompl_time, args.seed)
                cert = bool(okp and check_path(chain, W).success)
                rows[f"ompl-{name}"].append(
                    {"ok": okp, "time_s": tp, "certified": cert, "checks": n_checks}
                )
            if i < args.pathopt:
                po = find_path(chain, q0, q1, seed=args.seed)
                row_po = {"ok": bool(po.success), "time_s": po.time_s}
                if po.success:
                    from smsrs_plan.planning.timing.trajectory import plan_trajectory

                    row_po.update(
                        certified=bool(check_path(chain, po.waypoints_rad).success),
                        duration_s=plan_trajectory(po.waypoints_rad, chain).duration_s,
                    )
                rows["pathopt"].append(row_po)
            line = f"pair {i:2d}: depth {d:.3f} m"
            for route in routes:
                p = rows[route][-1]
                line += f" | {route} {p['time_s']:.3f} s " + (
                    f"{p['waypoints']} wp, {p['duration_s']:.1f} s vs rest {p['rest_s']:.1f} s, "
                    f"bound {p['bound_m'] * 1e3:.2f} mm"
                    if p["ok"]
                    else "FAILED"
                )
            line += " | " + " ".join(
                f"{k} {'ok' if r[-1]['ok'] else 'no'} {r[-1]['time_s']:.2f} s"
                for k, r in rows.items()
                if k not in routes and len(r) == i + 1
            )
            print(line, flush=True)

    print()
    print(
        "| route | pairs | solved | certified | time median s | p95 s | max s | "
        "configurations checked (median) |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for name, rs in rows.items():
        if not rs:
            continue
        times = [r["time_s"] for r in rs]
        solved = sum(r["ok"] for r in rs)
        cert = sum(bool(r.get("certified")) for r in rs)
        checks = [r["checks"] for r in rs if r.get("checks") is not None]
        print(
            f"| {name} | {len(rs)} | {solved} | {cert} | {statistics.median(times):.3f} | "
            f"{pct(times, 95):.3f} | {max(times):.3f} | "
            f"{statistics.median(checks) if checks else float('nan'):.0f} |"
        )
    for route in routes:
        path_times = [r["path_s"] for r in rows[route]]
        print(
            f"| {route}: path finding alone | {len(path_times)} | | | "
            f"{statistics.median(path_times):.3f} | {pct(path_times, 95):.3f} | "
            f"{max(path_times):.3f} | |"
        )
    print()
    for route in routes:
        ok = [r for r in rows[route] if r["ok"]]
        if not ok:
            continue
        ratio = [r["duration_s"] / r["rest_s"] for r in ok]
        nonstop = sum(r["mode"] == "nonstop" for r in ok)
        print(
            f"{route}: {nonstop}/{len(ok)} trajectories non-stop; duration / rest-to-rest through "
            f"the same waypoints: median {statistics.median(ratio):.3f}, min {min(ratio):.3f}, "
            f"max {max(ratio):.3f}; duration median {statistics.median(r['duration_s'] for r in ok):.2f} s "
            f"(rest-to-rest {statistics.median(r['rest_s'] for r in ok):.2f} s); smallest certified "
            f"clearance bound {min(r['bound_m'] for r in ok) * 1e3:.3f} mm; waypoints median "
            f"{statistics.median(r['waypoints'] for r in ok):.0f}, max {max(r['waypoints'] for r in ok)}"
        )
        bound = [r["duration_s"] / r["bound_s"] for r in ok]
        rest_bound = [r["bound_s"] / r["rest_s"] for r in ok]
        print(
            f"  duration / the pair's bound (straight rest-to-rest motion, the slowest joint's own "
            f"time-optimal move; no trajectory is shorter): median {statistics.median(bound):.3f}, "
            f"max {max(bound):.3f}; within 1 % of it on {sum(b <= 1.01 for b in bound)}/{len(ok)} "
            f"pairs; bound / rest-to-rest through the same waypoints median "
            f"{statistics.median(rest_bound):.3f}: 25 % shorter than that rest-to-rest is possible "
            f"at all on {sum(b <= 0.75 for b in rest_bound)}/{len(ok)} pairs"
        )
        both = [(p, q) for p, q in zip(rows[route], rows["pathopt"]) if p["ok"] and q["ok"]]
        if both:
            ratio_old = [p["duration_s"] / q["duration_s"] for p, q in both]
            print(
                f"  against the former route (pathopt + rest-to-rest, what `plan` did before) on "
                f"the first {len(both)} pairs: duration ratio median "
                f"{statistics.median(ratio_old):.3f} (min {min(ratio_old):.3f}, max "
                f"{max(ratio_old):.3f}; at most 0.75 on {sum(x <= 0.75 for x in ratio_old)}/"
                f"{len(both)}); former duration median "
                f"{statistics.median(q['duration_s'] for _, q in both):.2f} s; planning time "
                f"ratio median {statistics.median(p['time_s'] / q['time_s'] for p, q in both):.3f}"
            )
    tp = [(r["duration_s"], r["toppra"]) for r in rows["plan"] if r.get("toppra")]
    if tp:
        print(
            f"toppra on the plan's waypoints ({len(tp)} pairs; spline, velocity and acceleration "
            f"limits, no jerk limit): duration median {statistics.median(t['duration_s'] for _, t in tp):.2f} s; "
            f"non-stop ruckig / toppra median {statistics.median(d / t['duration_s'] for d, t in tp):.3f} "
            f"(min {min(d / t['duration_s'] for d, t in tp):.3f}, max {max(d / t['duration_s'] for d, t in tp):.3f}); "
            f"toppra's largest jerk / limit median {statistics.median(t['jerk_ratio'] for _, t in tp):.1f}; "
            f"timed motion certified {sum(t['certified'] for _, t in tp)}/{len(tp)}; "
            f"toppra time median {statistics.median(t['time_s'] for _, t in tp):.3f} s"
        )
    if args.cli_runs:
        cli_processes(args.cli_runs)
    omp = rows["ompl-RRTConnect"]
    where = [p["ok"] for p, o in zip(rows["plan"], omp) if o["ok"]]
    print(f"plan success where ompl-RRTConnect found a path: {sum(where)}/{len(where)}")


if __name__ == "__main__":
    main()
