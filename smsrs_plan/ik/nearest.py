"""Among equally accurate IK solutions, the one nearest a start configuration (IPOPT, second stage).

The satellite is redundant (24 joints for at most 18 task numbers): a task is met equally well on
a whole set of configurations. Given the first stage's solution ``q_best`` (paper fitness f*),
this stage solves, with ``casadi.nlpsol``/IPOPT,

    min ‖q − q_start‖²  (rad²)
    s.t. the task error stays at the first stage's optimum, joint limits, collision constraints.

"Stays at the optimum" is written so the problem is well posed whether or not the task is met
exactly. Per task pair, every error the kind scores that is zero at ``q_best`` (≤ ``zero_tol``)
becomes equalities with full-rank Jacobians: the relative position ``(p − p̂)/‖p̂‖ = 0`` (3) and
the relative attitude ``vee(R̂ᵀR − RᵀR̂)/2 = 0`` (3; the sine of the rotation error times its
axis). The errors left (a task with a residual, such as case2) keep their part of the paper's
f_pose (Eqs. 5-9, smooth where the norms are positive) at most its value at ``q_best`` plus
half of ``fitness_tol``. The collision constraints are the polish's (:mod:`smsrs_plan.polish`),
with a wider gap: each pair keeps ``clearance_m`` (or its gap at ``q_best`` if that is smaller),
so moving towards the start does not trade clearance for distance down to contact; no pair
comes closer than the fitness's clearance margin (``build_fitness(clearance_margin_m=...)``).

The result is never worse by the paper fitness than ``q_best`` beyond ``fitness_tol``: a
candidate that is, or that overlaps or leaves the limits, is dropped, and without a candidate
``q_best`` itself is returned.
"""

from __future__ import annotations

import functools
import time

import casadi as ca
import numpy as np

from ..model.fitness import Fitness, SymbolicModel
from ..model.result import Result
from .nlp import (
    CLEARANCE_MARGIN_M,
    collision_constraints,
    normalised_errors,
    scored_terms,
    solve_nlp,
)

__all__ = ["NearestResult", "nearest_solution", "NEAREST_IPOPT_OPTIONS"]

NEAREST_IPOPT_OPTIONS = {
    "tol": 1e-12,
    "constr_viol_tol": 1e-13,
    "acceptable_tol": 1e-9,
    "acceptable_constr_viol_tol": 1e-12,
    "max_iter": 500,
    "print_level": 0,
    "sb": "yes",
    "mu_strategy": "adaptive",
}


class NearestResult(Result):
    """``x`` (joint angles, rad), ``fun`` (paper fitness at x), ``best_fun`` (at q_best),
    ``distance_rad`` = ‖x − q_start‖ and ``best_distance_rad`` = ‖q_best − q_start‖ (rad),
    ``improved`` (x is not q_best), ``equalities`` (how many task equalities were imposed),
    ``runs`` (per IPOPT round: status, iterations, fitness, distance, accepted), ``timing_s``
    (``total``), ``success`` (always: at worst the first stage's solution is kept) and
    ``message``."""


def _vee_skew(M):
    """(M − Mᵀ)/2 as a 3-vector: for M = R̂ᵀR, the sine of the rotation angle times its axis."""
    return ca.vertcat(M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]) / 2


@functools.lru_cache(maxsize=64)
def _problem(
    model: SymbolicModel, exact_p: tuple[bool, ...], exact_R: tuple[bool, ...], options: tuple
) -> tuple[ca.Function, np.ndarray, np.ndarray, ca.Function, ca.Function]:
    """The NLP for one pattern of exactly met errors; parameters: target, q_start, f_rest bound."""
    use_p, use_R = scored_terms(model.kind)
    q = model.q
    q_start = ca.SX.sym("q_start", q.numel())
    f_rest_max = ca.SX.sym("f_rest_max")
    eqs, f_rest, has_rest = [], 0, False
    for k in range(len(model.pair_modules)):
        f_p = f_R = 0
        if use_p:
            if exact_p[k]:
                eqs.append(model.p_error[k] / model.position_scale[k])
            else:
                f_p, has_rest = (
                    ca.sqrt(model.sq_position[k] / model.position_scale[k] ** 2 + 1e-30),
                    True,
                )
        if use_R:
            if exact_R[k]:
                eqs.append(_vee_skew(model.R_desired[k].T @ model.R_relative[k]))
            else:
                f_R, has_rest = (
                    ca.sqrt(model.sq_attitude[k] / model.attitude_scale[k] ** 2 + 1e-30),
                    True,
                )
        if (use_p and not exact_p[k]) or (use_R and not exact_R[k]):
            f_rest += model.pair_fitness(f_p, f_R)
    g_eq = ca.vertcat(*eqs) if eqs else ca.SX(0, 1)
    g_rest = ca.vertcat(f_rest - f_rest_max) if has_rest else ca.SX(0, 1)
    g_col, lb_col = collision_constraints(model)
    nlp = {
        "x": q,
        "p": ca.vertcat(model.target, q_start, f_rest_max),
        "f": ca.sumsqr(q - q_start),
        "g": ca.vertcat(g_eq, g_rest, g_col),
    }
    solver = ca.nlpsol("nearest", "ipopt", nlp, {"ipopt": dict(options), "print_time": False})
    n_eq, n_rest = g_eq.numel(), g_rest.numel()
    lbg = np.r_[np.zeros(n_eq), np.full(n_rest, -np.inf), lb_col]
    ubg = np.r_[np.zeros(n_eq), np.zeros(n_rest), np.full(lb_col.size, np.inf)]
    f_rest_fn = ca.Function("f_rest", [q, model.target], [f_rest if has_rest else ca.SX(0)])
    d2_fn = ca.Function("d2", [q], [g_col])
    return solver, lbg, ubg, f_rest_fn, d2_fn


def nearest_solution(
    fitness: Fitness,
    q_best_rad: np.ndarray,
    q_start_rad: np.ndarray,
    *,
    fitness_tol: float = 1e-9,
    zero_tol: float = 1e-7,
    clearance_m: float = 0.01,
    step_rad: float = 0.25,
    max_rounds: int = 40,
    ipopt_options: dict | None = None,
) -> NearestResult:
    """The configuration nearest ``q_start_rad`` that meets the task as well as ``q_best_rad``.

    ``fitness_tol``: how much worse (paper fitness, Eq. 19) than at ``q_best_rad`` the answer may
    be. ``zero_tol``: a normalised error (Eqs. 5, 6) at most this at ``q_best_rad`` counts as met
    exactly and is imposed as equalities. ``clearance_m``: the gap (metres) every module pair keeps,
    or its gap at ``q_best_rad`` where that is smaller.

    The kinematics are far from linear over a large move, and one IPOPT run from ``q_best_rad``
    takes a first Newton step towards ``q_start`` that leaves the solution set by a wide margin
    (why: docs/design.md §5b). So the NLP is solved in rounds, each from the
    last accepted point with the joints boxed to ``± step_rad`` around it (and within their
    limits): every round starts feasible and moves along the solution set, until a round gains
    less than 1e-9 rad or ``max_rounds`` are done. Angles in radians.
    """
    t0 = time.perf_counter()
    q_best = np.asarray(q_best_rad, float)
    q_start = np.asarray(q_start_rad, float)
    model = fitness.model
    options = tuple(sorted({**NEAREST_IPOPT_OPTIONS, **(ipopt_options or {})}.items()))
    e_p, e_R = (np.array(e).ravel() for e in normalised_errors(model)(q_best, fitness.target))
    exact_p, exact_R = (
        tuple(bool(v) for v in e_p <= zero_tol),
        tuple(bool(v) for v in e_R <= zero_tol),
    )
    solver, lbg, ubg, f_rest_fn, d2_fn = _problem(model, exact_p, exact_R, options)
    n_col = d2_fn.size1_out(0)
    if n_col:
        min_d = model.min_distance[model.kin.moving]  # r_y + r_r of the kept pairs
        floor = model.clearance_margin_m + CLEARANCE_MARGIN_M  # never closer than the margin
        gap_best = np.sqrt(np.array(d2_fn(q_best)).ravel()) - min_d
        keep = np.maximum(floor, np.minimum(max(clearance_m, floor), gap_best))
        lbg = np.r_[lbg[:-n_col], (min_d + keep) ** 2]
    f_best = fitness(q_best)
    bound = float(f_rest_fn(q_best, fitness.target)) + 0.5 * fitness_tol
    params = np.r_[fitness.target, q_start, bound]
    q_cur, f_cur, d_cur, runs = _rounds(
        fitness, solver, params, (lbg, ubg), q_best, q_start, f_best,
        fitness_tol=fitness_tol, step_rad=step_rad, max_rounds=max_rounds,
    )  # fmt: skip
    improved = q_cur is not q_best
    message = (
        "nearest equally accurate solution found"
        if improved
        else "no nearer solution within the fitness tolerance: the first stage's solution is kept"
    )
    return NearestResult(
        x=q_cur,
        fun=f_cur,
        best_fun=f_best,
        distance_rad=d_cur,
        best_distance_rad=float(np.linalg.norm(q_best - q_start)),
        improved=improved,
        equalities=int(np.sum((lbg == 0) & (ubg == 0))),
        runs=runs,
        timing_s={"total": time.perf_counter() - t0},
        success=True,
        message=message,
    )


def _rounds(
    fitness: Fitness,
    solver,
    params: np.ndarray,
    g_bounds: tuple[np.ndarray, np.ndarray],
    q_best: np.ndarray,
    q_start: np.ndarray,
    f_best: float,
    *,
    fitness_tol: float,
    step_rad: float,
    max_rounds: int,
) -> tuple[np.ndarray, float, float, list[dict]]:
    """The rounds of :func:`nearest_solution` from ``q_best``: the last accepted point, its
    fitness and distance from ``q_start`` (rad), and per round what IPOPT did."""
    lbg, ubg = g_bounds
    q_cur, f_cur = q_best, f_best
    d_cur = float(np.linalg.norm(q_best - q_start))
    runs = []
    for _ in range(max_rounds):
        lbx = np.maximum(fitness.lower_rad, q_cur - step_rad)
        ubx = np.minimum(fitness.upper_rad, q_cur + step_rad)
        sol = solve_nlp(solver, x0=q_cur, p=params, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        q = np.clip(sol.x, fitness.lower_rad, fitness.upper_rad)
        f = fitness(q)
        d = float(np.linalg.norm(q - q_start))
        ok = bool(f <= f_best + fitness_tol and np.all(fitness.clearances_m(q) > 0) and d < d_cur)
        runs.append(
            {
                "status": sol.status,
                "iterations": sol.iterations,
                "fitness": f,
                "distance_rad": d,
                "accepted": ok,
            }
        )
        if not ok:
            break
        gain = d_cur - d
        q_cur, f_cur, d_cur = q, f, d
        if gain < 1e-9:
            break
    return q_cur, f_cur, d_cur, runs
