"""Collision-free waypoints when the straight segment collides: a CasADi path optimisation.

Knots ``Q_1 .. Q_K`` between ``Q_0 = q_start`` and ``Q_{K+1} = q_goal`` (joint angles, rad) solve,
with IPOPT (``casadi.nlpsol``), on the knot NLP of :mod:`~smsrs_plan.planning.paths.knots`,

    min Σ_k ‖Q_{k+1} − Q_k‖²                     (the shortest path, knots evenly spread)
    s.t. joint limits at every knot,
         W_k ≥ |Q_{k+1} − Q_k|                   (per joint, linear),
         c_ij(Q_k) + c_ij(Q_{k+1}) − L_ij · W_k ≥ 2·clearance_m   for every segment and pair,

with ``c_ij`` the pair clearance (m) and ``L`` the Lipschitz matrix: along each segment the
certified bound of :func:`~smsrs_plan.planning.motion_check.clearance_bound` keeps
``clearance_m``, so each segment is collision-free by construction. The answer is then checked
again by the motion checker, and knots the checker shows unnecessary are dropped (a sub-path
i → j is replaced by the straight segment when that is certified), so the path has as few
waypoints as possible.
"""

from __future__ import annotations

import functools
import time

import casadi as ca
import numpy as np

from ...ik.nlp import solve_nlp
from ...model.chain import Chain
from ...model.result import Result
from ..motion_check import check_path, check_segment
from .knots import KnotNLP, knot_nlp

__all__ = [
    "PathResult",
    "find_path",
    "shorten_path",
    "initial_guesses",
    "PATH_IPOPT_OPTIONS",
    "KNOT_COUNTS",
    "SHORTEN_KNOTS",
]

PATH_IPOPT_OPTIONS = {
    "tol": 1e-8,
    "constr_viol_tol": 1e-9,
    "max_iter": 1000,
    "print_level": 0,
    "sb": "yes",
    "mu_strategy": "adaptive",
}
KNOT_COUNTS = (3, 7, 15, 31)  # tried in turn until a certified path is found
SHORTEN_KNOTS = 7  # interior knots of shorten_path


class PathResult(Result):
    """``success``; ``waypoints_rad`` (K, n_joints) from start to goal, certified collision-free
    straight segments between them (None without success); ``check`` (the motion check of the
    whole path, None when no optimisation was certified); ``knots`` (interior knots of the
    optimisation that succeeded); ``attempts`` (per attempt: knots, initial guess, IPOPT
    status, certified); ``timing_s`` (``total``); ``message``."""


@functools.lru_cache(maxsize=32)
def _path_problem(
    chain: Chain, n_knots: int, clearance_m: float, options: tuple, expand: bool = False
) -> tuple[ca.Function, KnotNLP]:
    knots = knot_nlp(chain, n_knots, clearance_m)
    nlp = {
        "x": knots.x,
        "p": knots.p,
        "f": knots.length,
        "g": ca.vertcat(knots.g_abs, knots.g_clear),
    }
    solver = ca.nlpsol(
        "path", "ipopt", nlp, {"ipopt": dict(options), "print_time": False, "expand": bool(expand)}
    )
    return solver, knots


def _solve_knots(
    solver: ca.Function, knots: KnotNLP, chain: Chain, q0: np.ndarray, q1: np.ndarray, guess
) -> tuple[np.ndarray, str]:
    """The path (start, knots within the limits, goal) IPOPT reaches from the knots ``guess``,
    and IPOPT's status."""
    sol = solve_nlp(
        solver,
        x0=knots.initial_x(q0, guess, q1),
        p=np.r_[q0, q1],
        lbx=knots.lbx,
        ubx=knots.ubx,
        lbg=np.r_[knots.lbg_abs, knots.lbg_clear],
        ubg=np.inf,
    )
    found = np.clip(knots.knots_of(sol.x), chain.q_min_rad, chain.q_max_rad)
    return np.vstack([q0, found, q1]), sol.status


def initial_guesses(
    chain: Chain,
    q0: np.ndarray,
    q1: np.ndarray,
    n_knots: int,
    rng: np.random.Generator,
    n_random: int,
    bump_scale: float = 1.0,
) -> list[tuple[str, np.ndarray]]:
    """Knot guesses (n_knots, n_joints), rad: the straight line from ``q0`` to ``q1``, then
    ``n_random`` lines bent towards random configurations by a sine bump of height
    ``bump_scale`` (zero at both ends), clipped to the limits."""
    s = np.linspace(0, 1, n_knots + 2)[1:-1, None]
    straight = q0 + s * (q1 - q0)
    guesses = [("straight", straight)]
    lo, hi = chain.q_min_rad, chain.q_max_rad
    for r in range(n_random):
        # the straight line bent through a random configuration (a smooth bump, zero at both ends)
        via = lo + (hi - lo) * rng.random(lo.size)
        bump = bump_scale * np.sin(np.pi * s)  # × 1.0 is exact: the default path is unchanged
        guesses.append((f"bent {r + 1}", np.clip(straight + bump * (via - (q0 + q1) / 2), lo, hi)))
    return guesses


def _shortcut(chain: Chain, W: np.ndarray, margin_m: float = 0.0) -> np.ndarray:
    """Greedy: from each kept waypoint, jump to the farthest one the straight segment certifies."""
    keep = [0]
    while keep[-1] < len(W) - 1:
        i = keep[-1]
        for j in range(len(W) - 1, i, -1):
            if j == i + 1 or check_segment(chain, W[i], W[j], clearance_margin_m=margin_m).success:
                keep.append(j)
                break
    return W[keep]


def find_path(
    chain: Chain,
    q_start_rad: np.ndarray,
    q_goal_rad: np.ndarray,
    *,
    clearance_m: float = 1e-3,
    knot_counts: tuple[int, ...] | None = None,
    n_random: int = 2,
    seed: int = 0,
    ipopt_options: dict | None = None,
    clearance_margin_m: float = 0.0,
) -> PathResult:
    """Certified collision-free waypoints from ``q_start_rad`` to ``q_goal_rad`` (rad), or no success.

    ``clearance_margin_m``: the gap (m) every moving pair must keep along the path, certified by
    the motion check; ``clearance_m``: the clearance beyond that margin each optimised
    sub-segment keeps by construction (metres), slack for the solver's tolerance.
    For each knot count in turn (default :data:`KNOT_COUNTS`), IPOPT starts from the straight line
    and from ``n_random`` bent lines (random vias drawn from ``seed``); the first answer the
    motion checker certifies wins.
    """
    t0 = time.perf_counter()
    knot_counts = KNOT_COUNTS if knot_counts is None else tuple(knot_counts)
    q0, q1 = np.asarray(q_start_rad, float), np.asarray(q_goal_rad, float)
    options = tuple(sorted({**PATH_IPOPT_OPTIONS, **(ipopt_options or {})}.items()))
    rng = np.random.default_rng([seed, 3])
    attempts = []
    for n_knots in knot_counts:
        solver, knots = _path_problem(
            chain, n_knots, float(clearance_m + clearance_margin_m), options
        )
        for name, guess in initial_guesses(chain, q0, q1, n_knots, rng, n_random):
            W, status = _solve_knots(solver, knots, chain, q0, q1, guess)
            check = check_path(chain, W, clearance_margin_m=clearance_margin_m)
            attempts.append(
                {
                    "knots": n_knots,
                    "initial_guess": name,
                    "status": status,
                    "certified": check.success,
                }
            )
            if check.success:
                W = _shortcut(chain, W, clearance_margin_m)
                return PathResult(
                    success=True,
                    waypoints_rad=W,
                    check=check_path(chain, W, clearance_margin_m=clearance_margin_m),
                    knots=n_knots,
                    attempts=attempts,
                    timing_s={"total": time.perf_counter() - t0},
                    message=f"collision-free path through {len(W) - 2} waypoint(s) "
                    f"found ({n_knots} knots optimised)",
                )
    return PathResult(
        success=False,
        waypoints_rad=None,
        check=None,
        knots=0,
        attempts=attempts,
        timing_s={"total": time.perf_counter() - t0},
        message=f"no collision-free path found ({len(attempts)} path optimisations, "
        f"knot counts tried: {list(knot_counts)})",
    )


def _resample(W: np.ndarray, n_knots: int) -> np.ndarray:
    """``n_knots`` interior points evenly spread by length along the polyline through ``W``."""
    cum = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(W, axis=0), axis=1))]
    s = np.linspace(0.0, cum[-1], n_knots + 2)[1:-1]
    return np.array([np.interp(s, cum, W[:, j]) for j in range(W.shape[1])]).T


def shorten_path(
    chain: Chain,
    waypoints_rad: np.ndarray,
    *,
    clearance_m: float = 1e-3,
    n_knots: int | None = None,
    max_iter: int = 100,
    clearance_margin_m: float = 0.0,
) -> PathResult:
    """The path optimisation of :func:`find_path`, started from a collision-free path.

    ``waypoints_rad`` (K, n_joints), e.g. an OMPL detour, is resampled to ``n_knots`` (default
    :data:`SHORTEN_KNOTS`) interior knots by length; IPOPT (the problem expanded to SX, exact
    Hessian, at most ``max_iter`` iterations) shortens it, the knots the checker shows
    unnecessary are dropped, and the answer counts only when the motion checker certifies it.
    ``success`` false means: keep the path you had.
    """
    t0 = time.perf_counter()
    W0 = np.asarray(waypoints_rad, float)
    q0, q1 = W0[0], W0[-1]
    n_knots = SHORTEN_KNOTS if n_knots is None else int(n_knots)
    options = tuple(sorted({**PATH_IPOPT_OPTIONS, "max_iter": int(max_iter)}.items()))
    margin = float(clearance_margin_m)
    solver, knots = _path_problem(chain, n_knots, float(clearance_m) + margin, options, True)
    W, status = _solve_knots(solver, knots, chain, q0, q1, _resample(W0, n_knots))
    check = check_path(chain, W, clearance_margin_m=margin)
    attempts = [
        {
            "knots": n_knots,
            "initial_guess": "given path",
            "status": status,
            "certified": check.success,
        }
    ]
    if not check.success:
        return PathResult(
            success=False,
            waypoints_rad=None,
            check=check,
            knots=n_knots,
            attempts=attempts,
            timing_s={"total": time.perf_counter() - t0},
            message=f"the shortened path is not certified ({status})",
        )
    W = _shortcut(chain, W, margin)
    return PathResult(
        success=True,
        waypoints_rad=W,
        check=check_path(chain, W, clearance_margin_m=margin),
        knots=n_knots,
        attempts=attempts,
        timing_s={"total": time.perf_counter() - t0},
        message=f"path shortened by IPOPT ({status}): {len(W) - 2} waypoint(s)",
    )
