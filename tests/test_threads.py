"""The Python API from several threads of one process (issue 25 item 4; design.md §7): the
answers of a thread pool are the sequential ones, bit for bit, and the process does not crash.

Before: solve_ik on case1/case2 in four threads crashed the process in CasADi's Function.call
(two IPOPT solves at once: MUMPS is not thread-safe), six times in six; the keep path in a
worker thread ran scipy's Cholesky on two BLAS threads (threadpoolctl ignored the worker's
limit) and differed from the main thread's by 5e-14; the shared buffers of the batched fitness
and of the Levenberg-Marquardt evaluator were set by two threads at once.
"""

import sys
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_info

from smsrs_plan import load_chain, plan, solve_ik
from smsrs_plan.blas import one_blas_thread

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from detours import colliding_pairs  # noqa: E402


def _blas_threads():
    return sorted({lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"})


def test_one_blas_thread_from_any_thread_counted():
    """Entered by the main thread, then by a worker that leaves first: one thread throughout,
    the former count after the last leaves; a worker alone limits too (threadpoolctl lets only
    one thread set OpenBLAS's count)."""
    import scipy.linalg  # noqa: F401 (its OpenBLAS too)

    before = _blas_threads()
    inside = []

    def worker():
        with one_blas_thread():
            inside.append(_blas_threads())
        inside.append(_blas_threads())

    with one_blas_thread():
        t = threading.Thread(target=worker)
        t.start()
        t.join()
        inside.append(_blas_threads())
    assert inside == [[1], [1], [1]]
    assert _blas_threads() == before
    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert inside[-2:] == [[1], before]


def _job(spec):
    kind, args = spec
    if kind == "ik":
        res = solve_ik(args[0], seed=args[1])
        return [res.q_rad, [res.fitness, res.ipopt_iterations]]
    res = plan(*args[0], seed=0, base_attitude=args[1], clearance_margin_m=args[2])
    return [res.q_goal_rad, res.waypoints_rad, res.trajectory.q_rad, res.free_floating.R_final,
            [res.check.n_checks, res.check.clearance_lower_bound_m]]  # fmt: skip


def test_a_thread_pool_answers_as_one_thread_does():
    (q0, q1, _), (q2, q3, _) = colliding_pairs(load_chain("smsrs9"), 2, 0, 0.01)
    jobs = [
        ("ik", ("case1", 0)),
        ("ik", ("case2", 0)),
        ("plan", (("current", "case1"), "free", 0.005)),
        ("ik", ("case1", 1)),
        ("plan", ((q0, q1), "free", 0.005)),  # OMPL detours (its seed is the process's)
        ("plan", ((q2, q3), "free", 0.005)),
        ("plan", (("current", "case3"), "keep", 0.02)),
        ("ik", ("case2", 1)),
    ]
    alone = [_job(j) for j in jobs]
    with ThreadPoolExecutor(4) as pool:
        pooled = list(pool.map(_job, jobs[::-1]))[::-1]  # in another order too
    for job, a, b in zip(jobs, alone, pooled, strict=True):
        for x, y in zip(a, b, strict=True):
            assert np.array_equal(np.asarray(x), np.asarray(y)), job


def _in_threads(fn, items, n=4, rounds=3):
    """``fn`` on every item, ``rounds`` times over, from ``n`` threads started together."""
    barrier = threading.Barrier(n)

    def run(k):
        barrier.wait()
        return [fn(items[(k + r) % len(items)]) for r in range(rounds * len(items))]

    with ThreadPoolExecutor(n) as pool:
        return [(k, out) for k, out in enumerate(pool.map(run, range(n)))]


def test_the_batched_fitness_and_levenberg_marquardt_from_threads(cases):
    """One model's batch buffer and Levenberg-Marquardt evaluator, shared by tasks of one structure
    (two targets here), called from four threads at once: every answer the sequential one."""
    from dataclasses import replace

    from smsrs_plan.ik.levenberg import levenberg_marquardt
    from smsrs_plan.model.fitness import build_fitness

    fit = build_fitness(cases["case1"], compiled=True)
    target = fit.target.reshape(-1, 12).copy()
    target[:, 9:] += 0.05  # the task pairs' positions 5 cm off: another task of one structure
    other = replace(fit, target=target.ravel(), evaluations=0)
    rng = np.random.default_rng(4)
    lo, hi = fit.lower_rad, fit.upper_rad
    Q = [lo + (hi - lo) * rng.random((n, lo.size)) for n in (64, 300, 1000)]
    items = [(f, q) for f in (fit, other) for q in Q]

    def batch(item):
        return item[0].batch(item[1])

    def lm(item):
        return levenberg_marquardt(item[0], item[1][0], max_iter=30)[0]

    for fn in (batch, lm):
        alone = [fn(item) for item in items]
        for k, out in _in_threads(fn, items):
            for r, value in enumerate(out):
                assert np.array_equal(value, alone[(k + r) % len(items)]), (fn.__name__, k, r)
