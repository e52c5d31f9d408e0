"""SHCP, the paper's segmented hybrid of PSO and CMA-ES (section 4.3, Eqs. 33-34)."""

from __future__ import annotations

import math

import numpy as np

from .base import BatchFun, Recorder, SearchResult, relative_change, stop_message
from .cmaes import cma_iteration, new_cma
from .swarm import ParticleSwarm

__all__ = ["shcp"]


def shcp(
    fun: BatchFun,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    iterations: int = 1000,
    seed: int = 0,
    ftol: float = 0.0,
    n_particles: int = 40,
    w_start: float = 0.9,
    w_end: float = 0.4,
    c1: float = 2.0,
    c2: float = 2.0,
    v_max_frac: float = 0.2,
    warmup: int = 50,
    h_global: int = 30,
    xi_global: float = 0.2,
    h_local: int = 10,
    xi_local: float = 0.01,
    patience: int = 100,
    cma_sigma0_rad: float = 0.2,
    cma_popsize: int | None = None,
    max_evaluations: int | None = None,
) -> SearchResult:
    """SHCP (section 4.3), as docs/design.md reads it.

    Global stage: LIW-PSO; from iteration ``warmup`` on, once
    ``f_h(k) = |(f_best(k) − f_best(k − h_global)) / f_best(k − h_global)| < xi_global / log10(k)``
    (Eqs. 33-34) the local stage starts with CMA-ES, its mean at the swarm's G_best and step
    ``cma_sigma0_rad``. In the local stage ``f_h`` uses ``h_local`` against ``xi_local``; a counter
    adds 1 when ``f_h < xi_local`` and resets otherwise, and when it exceeds ``patience`` the run
    hands over: CMA-ES → PSO (the swarm's G_best seeded at CMA-ES's latest mean), PSO → CMA-ES
    (a new CMA-ES at G_best). ``f_best`` is the best value found so far by either algorithm.
    ``max_evaluations`` ends the run once that many fitness evaluations are spent.
    """
    rng = np.random.default_rng(seed)
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    rec = Recorder(fun, ftol, max_evaluations)
    swarm = ParticleSwarm(
        lower,
        upper,
        rng=rng,
        n_particles=n_particles,
        w_start=w_start,
        w_end=w_end,
        c1=c1,
        c2=c2,
        v_max_frac=v_max_frac,
    )
    algorithm, local_stage, counter, es = "pso", False, 0, None
    for k in range(1, iterations + 1):
        if algorithm == "pso":
            X = swarm.ask(progress=(k - 1) / iterations)
            swarm.tell(rec.evaluate(X))
        else:
            cma_iteration(es, rec)
        rec.end_iteration(algorithm)
        if rec.done:
            break
        best = rec.best_f_it
        if not local_stage:
            if (
                k > warmup
                and k > h_global
                and relative_change(best, h_global) < xi_global / math.log10(k)
            ):
                local_stage, counter, algorithm = True, 0, "cma"
                es = new_cma(swarm.best_x, cma_sigma0_rad, lower, upper, rng, cma_popsize)
            continue
        assert es is not None  # the local stage began with a CMA-ES
        stalled = len(best) > h_local and relative_change(best, h_local) < xi_local
        counter = counter + 1 if stalled else 0
        if counter > patience or (algorithm == "cma" and es.stop()):
            counter = 0
            algorithm, es = _hand_over(algorithm, es, swarm, rec, rng, cma_sigma0_rad, cma_popsize)
    return rec.result(stop_message(rec), (swarm.p_best_x, swarm.p_best_f))


def _hand_over(algorithm, es, swarm, rec, rng, cma_sigma0_rad, cma_popsize):
    """The local stage's switch: CMA-ES → PSO (the swarm's G_best seeded at CMA-ES's latest
    mean, within the bounds), PSO → CMA-ES (a new CMA-ES at G_best). Returns the algorithm
    now running and the CMA-ES."""
    lower, upper = swarm.lower, swarm.upper
    if algorithm == "cma":
        mean = np.clip(np.asarray(es.mean, float), lower, upper)
        swarm.seed_best(mean, float(rec.evaluate(mean[None, :])[0]))
        return "pso", es
    return "cma", new_cma(swarm.best_x, cma_sigma0_rad, lower, upper, rng, cma_popsize)
