"""Random IK targets: reachable ones made by forward kinematics, unreachable ones beyond reach.

    .venv/bin/python benchmarks/random_targets.py [--n 1000] [--seed 0] [--method fast]
        [--unreachable N] [--json out/random_targets.json]

Reachable: a uniform configuration within the joint limits, kept when collision-free (every
module pair's bounding spheres apart); 2-4 distinct random modules; a random error kind (pose,
position or attitude); their poses at that configuration become the case (``make_case``).
Success: fitness <= 1e-10 and collision-free. Unreachable: the same construction, kind pose or
position, then the outermost task module's target position is moved along a random direction to
1.2-2x the longest distance the chain can put between it and the innermost task module (the
sum of the D-H lengths between them). Each must come back ``reached=False``, never a success.

Prints the success rate, wall time median/p90/p99 and evaluations/IPOPT iterations; the whole
record goes to ``--json`` (written atomically). Every random choice comes from ``--seed``.
"""

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import describe_machine  # noqa: E402

from smsrs_plan import load_chain, make_case, module_poses, solve_ik  # noqa: E402
from smsrs_plan.model.chain import Chain  # noqa: E402
from smsrs_plan.model.kinematics import module_pairs  # noqa: E402
from smsrs_plan.writing import write_atomic  # noqa: E402

SUCCESS_TOL = 1e-10
KINDS = ("pose", "position", "attitude")


def collision_free(chain: Chain, q: np.ndarray) -> bool:
    p = module_poses(chain, q)[:, :3, 3]
    r = np.array([m.radius_m for m in chain.modules])
    return all(np.linalg.norm(p[i] - p[j]) > r[i] + r[j] for i, j in module_pairs(chain))


def random_configuration(chain: Chain, rng: np.random.Generator) -> np.ndarray:
    lo, hi = chain.q_min_rad, chain.q_max_rad
    while True:
        q = lo + (hi - lo) * rng.random(lo.size)
        if collision_free(chain, q):
            return q


def reach_m(chain: Chain, inner: str, outer: str) -> float:
    """Longest distance the chain can put between two modules: sum of |a| + |d| between them."""

    def rows_to(name):
        m = chain.module(name)
        rows = {"a": chain.rows_a, "b": chain.rows_b}.get(m.side, ())
        return m.side, list(rows[: m.link])

    (s1, r1), (s2, r2) = rows_to(inner), rows_to(outer)
    if s1 == s2 or "base" in (s1, s2):
        between = r2[len(r1) :] if len(r2) >= len(r1) else r1[len(r2) :]
    else:
        between = r1 + r2
    return float(sum(abs(r.a_m) + abs(r.d_m) for r in between))


def make_target(chain: Chain, rng: np.random.Generator, index: int, unreachable: bool):
    q = random_configuration(chain, rng)
    T = module_poses(chain, q)
    names = list(chain.module_names)
    k = int(rng.integers(2, 5))
    modules = sorted(rng.choice(len(names), size=k, replace=False).tolist())
    kind = KINDS[int(rng.integers(0, 2 if unreachable else 3))]
    targets = {names[i]: T[i].copy() for i in modules}
    if unreachable:
        # position along the chain: side b outermost first, the base, side a outward
        order = sorted(
            modules,
            key=lambda i: (-1 if chain.modules[i].side == "b" else 1) * chain.modules[i].link,
        )
        # the two task modules furthest apart along the chain
        inner, outer = names[order[0]], names[order[-1]]
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        far = reach_m(chain, inner, outer) * rng.uniform(1.2, 2.0)
        targets[outer][:3, 3] = targets[inner][:3, 3] + far * direction
    case = make_case(
        targets, kind, chain=chain, name=f"{'unreachable' if unreachable else 'random'}-{index}"
    )
    return case, q


def run(chain, n, seed, method, unreachable):
    rng = np.random.default_rng([seed, int(unreachable)])
    rows = []
    for i in range(n):
        case, q_true = make_target(chain, rng, i, unreachable)
        t0, c0 = time.perf_counter(), time.process_time()
        res = solve_ik(case, chain, method=method, seed=seed + i)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        ok = bool(res.fitness <= SUCCESS_TOL and res.collision_free)
        rows.append(
            {
                "case": case.name,
                "kind": case.error,
                "modules": [t.module for t in case.targets],
                "fitness": res.fitness,
                "reached": res.reached,
                "collision_free": res.collision_free,
                "success": ok,
                "wall_s": wall,
                "cpu_s": cpu,
                "evaluations": int(res.evaluations),
                "ipopt_iterations": int(res.ipopt_iterations),
                "residual_pairs": [f"{p['from']}->{p['to']}" for p in res.residual_pairs],
            }
        )
    return rows


def summary(rows, label):
    t = np.array([r["wall_s"] for r in rows])
    c = np.array([r["cpu_s"] for r in rows])
    it = np.array([r["ipopt_iterations"] for r in rows])
    ev = np.array([r["evaluations"] for r in rows])
    ok = sum(r["success"] for r in rows)
    flagged = sum(not r["reached"] for r in rows)
    print(
        f"{label}: {len(rows)} targets, success (fitness <= {SUCCESS_TOL:g}, collision-free) "
        f"{ok}/{len(rows)} = {100 * ok / len(rows):.2f} %, flagged unreachable {flagged}"
    )
    print(
        f"  wall time per target: median {np.median(t) * 1e3:.1f} ms, "
        f"p90 {np.percentile(t, 90) * 1e3:.1f} ms, p99 {np.percentile(t, 99) * 1e3:.1f} ms, "
        f"max {t.max() * 1e3:.1f} ms"
    )
    print(
        f"  CPU time per target (this process; steadier on a shared machine): median "
        f"{np.median(c) * 1e3:.1f} ms, p90 {np.percentile(c, 90) * 1e3:.1f} ms, "
        f"p99 {np.percentile(c, 99) * 1e3:.1f} ms"
    )
    print(
        f"  fitness evaluations median {np.median(ev):.0f}, IPOPT iterations median "
        f"{np.median(it):.0f} (p99 {np.percentile(it, 99):.0f})"
    )
    return {
        "targets": len(rows),
        "success": ok,
        "flagged_unreachable": flagged,
        "wall_s_median": float(np.median(t)),
        "wall_s_p90": float(np.percentile(t, 90)),
        "wall_s_p99": float(np.percentile(t, 99)),
        "cpu_s_median": float(np.median(c)),
        "cpu_s_p99": float(np.percentile(c, 99)),
        "ipopt_iterations_median": float(np.median(it)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1000, help="reachable targets (default 1000)")
    parser.add_argument(
        "--unreachable",
        type=int,
        default=None,
        help="unreachable targets (default: as many as --n)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--method", default="fast")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    chain = load_chain()
    print(f"machine: {describe_machine()}")
    print(f"method {args.method}, seed {args.seed}")
    t0 = time.perf_counter()
    reach = run(chain, args.n, args.seed, args.method, unreachable=False)
    report = {
        "machine": describe_machine(),
        "method": args.method,
        "seed": args.seed,
        "reachable": summary(reach, "reachable"),
    }
    failures = [r for r in reach if not r["success"]]
    for r in failures[:10]:
        print(f"  not solved: {r['case']} {r['kind']} {r['modules']} fitness {r['fitness']:.3e}")
    far = run(
        chain,
        args.n if args.unreachable is None else args.unreachable,
        args.seed,
        args.method,
        unreachable=True,
    )
    report["unreachable"] = summary(far, "unreachable")
    wrong = [r for r in far if r["success"] or r["reached"]]
    print(f"  unreachable reported as reached or success: {len(wrong)}")
    print(f"total {time.perf_counter() - t0:.0f} s; machine after: {describe_machine()}")
    if args.json:
        report["rows"] = {"reachable": reach, "unreachable": far}
        write_atomic(args.json, json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
