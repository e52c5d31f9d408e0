"""Evaluations per second of the batched paper fitness: CasADi VM vs compiled C, 1 vs 2 threads.

    .venv/bin/python benchmarks/throughput.py [--case case2] [--sizes 40 20000] [--seconds 1]

Each row repeats ``Fitness.batch`` on a fixed seeded population for about ``--seconds`` and
prints evaluations per second (wall time). The first compiled build is timed too (a cache hit
when the library is already in the cache folder).
"""

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import describe_machine  # noqa: E402

from smsrs_plan import load_case  # noqa: E402
from smsrs_plan.model import compiled  # noqa: E402
from smsrs_plan.model.fitness import build_fitness  # noqa: E402


def rate(fitness, Q: np.ndarray, seconds: float) -> float:
    fitness.batch(Q)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        fitness.batch(Q)
        n += Q.shape[0]
    return n / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", default="case2")
    parser.add_argument("--sizes", type=int, nargs="+", default=[40, 20000])
    parser.add_argument("--seconds", type=float, default=1.0)
    args = parser.parse_args()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        case = load_case(args.case)
    print(f"machine: {describe_machine()}")
    print(f"cache: {compiled.cache_dir()}")
    t0 = time.perf_counter()
    before = compiled.compilations()
    fast = build_fitness(case)
    fast.batch(np.zeros((1, fast.n_joints)))
    how = "compiled" if compiled.compilations() > before else "loaded from cache"
    print(f"case {args.case}: compiled fitness ready in {time.perf_counter() - t0:.2f} s ({how})")
    rng = np.random.default_rng(0)
    print(f"{'path':<10}{'threads':>8}{'batch':>8}{'evals/s':>14}")
    for n in args.sizes:
        Q = fast.lower_rad + (fast.upper_rad - fast.lower_rad) * rng.random((n, fast.n_joints))
        for is_compiled in (False, True):
            for threads in (1, 2):
                fit = build_fitness(case, compiled=is_compiled)
                fit.threads = threads
                r = rate(fit, Q, args.seconds)
                print(f"{'compiled' if is_compiled else 'vm':<10}{threads:>8}{n:>8}{r:>14,.0f}")
    print(f"machine after: {describe_machine()}")


if __name__ == "__main__":
    main()
