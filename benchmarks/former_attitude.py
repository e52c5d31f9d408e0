"""The former route of ``--base-attitude keep|target``, kept as the reference of
benchmarks/free_floating.py (``plan`` uses
:func:`smsrs_plan.planning.attitude.smooth.smooth_attitude_path`).

:func:`attitude_path`: the joint path (knots between start and goal, straight segments between
them) that ends with the base at a given inertial attitude: CasADi/IPOPT, under the joint limits
and the certified collision constraints of :mod:`smsrs_plan.planning.paths.pathopt`. Rotations
are 3x3 matrices mapping Σ_b components to Σ_I; quaternions are (w, x, y, z). Radians, metres.
"""

from __future__ import annotations

import functools
import math
import time

import casadi as ca
import numpy as np

from smsrs_plan.ik.nlp import solve_nlp
from smsrs_plan.model.chain import Chain
from smsrs_plan.model.dynamics import dynamics
from smsrs_plan.model.result import Result
from smsrs_plan.model.rotations import (
    matrix_to_rotvec,
    quaternion_to_matrix,
    rotvec_to_matrix,
)
from smsrs_plan.planning.attitude.physics import (
    ATTITUDE_TOL_DEG,
    base_poses,
    quaternions_wxyz,
    rotation_angle_deg,
)
from smsrs_plan.planning.motion_check import check_path
from smsrs_plan.planning.paths.knots import knot_nlp
from smsrs_plan.planning.paths.pathopt import initial_guesses

ATTITUDE_KNOT_COUNTS = (3, 6)  # interior knots tried in turn
_RK4_STEPS = 2  # RK4 steps per straight segment inside the optimisation
_FINE_STEP_RAD = math.radians(0.25)  # largest joint step of the accurate integration (check)
_CORRECTIONS = 4  # defect corrections of the optimisation's integration

ATTITUDE_IPOPT_OPTIONS = {
    "tol": 1e-6,
    "constr_viol_tol": 1e-11,
    "acceptable_tol": 1e-4,
    "acceptable_constr_viol_tol": 1e-10,
    "acceptable_iter": 5,
    "max_iter": 300,
    "print_level": 0,
    "sb": "yes",
    "hessian_approximation": "limited-memory",
    "mu_strategy": "adaptive",
}


def _quat_mul_pure(qv, w):
    """``q ⊗ (0, w)`` for a quaternion (w, x, y, z) and a 3-vector (CasADi)."""
    a, b, c, d = qv[0], qv[1], qv[2], qv[3]
    return ca.vertcat(
        -b * w[0] - c * w[1] - d * w[2],
        a * w[0] + c * w[2] - d * w[1],
        a * w[1] + d * w[0] - b * w[2],
        a * w[2] + b * w[1] - c * w[0],
    )


@functools.lru_cache(maxsize=8)
def _segment_function(chain: Chain, steps: int) -> ca.Function:
    """(quat0, qa, qb) → quat1: the base attitude after the straight segment qa → qb (RK4)."""
    omega = dynamics(chain).omega_function
    n = chain.n_joints
    quat = ca.MX.sym("quat", 4)
    qa, qb = ca.MX.sym("qa", n), ca.MX.sym("qb", n)
    dq = qb - qa
    h = 1.0 / steps

    def rate(x, s):
        return 0.5 * _quat_mul_pure(x, omega(qa + s * dq) @ dq)

    x = quat
    for k in range(steps):
        s = k * h
        k1 = rate(x, s)
        k2 = rate(x + h / 2 * k1, s + h / 2)
        k3 = rate(x + h / 2 * k2, s + h / 2)
        k4 = rate(x + h * k3, s + h)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        x = x / ca.norm_2(x)
    return ca.Function("attitude_segment", [quat, qa, qb], [x])


@functools.lru_cache(maxsize=16)
def _attitude_problem(
    chain: Chain, n_knots: int, margin_m: float, steps: int, points: int, options: tuple
):
    n = chain.n_joints
    seg = _segment_function(chain, steps)
    # the knot NLP, its parameters q0, q1, then the start and the goal quaternion; certified
    # clearance: every segment cut into `points` straight pieces, each keeping margin_m
    knots = knot_nlp(chain, n_knots, margin_m, points=points, extra=8)
    p = knots.p
    quat0, quat_goal = p[2 * n : 2 * n + 4], p[2 * n + 4 :]
    x = quat0
    for k in range(n_knots + 1):
        x = seg(x, knots.nodes[:, k], knots.nodes[:, k + 1])
    # the vector part of conj(goal) ⊗ final: zero when the attitudes agree (scalar part > 0)
    g0, v0 = quat_goal[0], quat_goal[1:]
    f0, vf = x[0], x[1:]
    err_vec = g0 * vf - f0 * v0 - ca.cross(v0, vf)
    err_scalar = g0 * f0 + ca.dot(v0, vf)
    nlp = {
        "x": knots.x,
        "p": p,
        "f": knots.length,
        "g": ca.vertcat(err_vec, err_scalar, knots.g_abs, knots.g_clear),
    }
    solver = ca.nlpsol("attitude_path", "ipopt", nlp, {"ipopt": dict(options), "print_time": False})
    final = ca.Function("final_attitude", [knots.x, p], [x])
    n_rows = knots.g_abs.numel() + knots.g_clear.numel()
    lbg = np.r_[np.zeros(3), 0.0, knots.lbg_abs, knots.lbg_clear]
    ubg = np.r_[np.zeros(3), np.inf, np.full(n_rows, np.inf)]
    return solver, final, knots.lbx, knots.ubx, lbg, ubg


class AttitudePathResult(Result):
    """``success``; ``waypoints_rad`` (K, n_joints): start, knots, goal; straight segments between
    them, certified collision-free (``check``); ``attitude_error_deg``: the optimisation's own
    final attitude error (RK4 along the segments); ``knots``; ``attempts`` (per attempt: knots,
    initial guess, IPOPT status, attitude error, certified); ``timing_s`` (``total``); ``message``."""


def _quat(R: np.ndarray) -> np.ndarray:
    return quaternions_wxyz(np.asarray(R, float)[None])[0]


def _slerp_goals(R_from: np.ndarray, R_to: np.ndarray, max_step_deg: float) -> list[np.ndarray]:
    """Attitudes from ``R_from`` (excluded) to ``R_to`` (included) at most ``max_step_deg`` apart."""
    rel = matrix_to_rotvec(R_from.T @ R_to)
    m = max(1, math.ceil(math.degrees(np.linalg.norm(rel)) / max_step_deg))
    return [R_from @ rotvec_to_matrix(rel * (k / m)) for k in range(1, m + 1)]


def attitude_path(
    chain: Chain,
    q_start_rad: np.ndarray,
    q_goal_rad: np.ndarray,
    *,
    R_start: np.ndarray,
    R_goal: np.ndarray,
    margin_m: float = 1e-3,
    knot_counts: tuple[int, ...] | None = None,
    n_random: int = 1,
    seed: int = 0,
    tol_deg: float = ATTITUDE_TOL_DEG,
    steps: int = _RK4_STEPS,
    continuation_deg: float = 30.0,
    clearance_points: int = 16,
    clearance_margin_m: float = 0.0,
    ipopt_options: dict | None = None,
) -> AttitudePathResult:
    """Joint-space knots from ``q_start_rad`` to ``q_goal_rad`` (rad) so that, along the straight
    segments between them, the base turns from ``R_start`` to ``R_goal`` (Σ_b → Σ_I).

    IPOPT minimises ``Σ_k ‖Q_{k+1} − Q_k‖²`` (a short path) subject to: the base attitude at the
    end, integrated along the segments (RK4, ``steps`` per segment, quaternions), equal to
    ``R_goal``; joint limits at the knots; the certified collision constraints of
    :func:`~smsrs_plan.planning.paths.pathopt.find_path` on each segment cut into ``clearance_points``
    straight pieces (every piece keeps ``margin_m`` by the Lipschitz bound of the motion check). The end configuration is
    ``q_goal_rad`` itself, so it still solves the task. The goal is approached by continuation:
    from the attitude the straight line gives, in steps of at most ``continuation_deg``, each
    solve warm-started from the last. The answer must then pass the certified motion check
    (:func:`~smsrs_plan.planning.motion_check.check_path`) of the whole path. Knot counts
    (default :data:`ATTITUDE_KNOT_COUNTS`) are tried in turn, each from the straight line and
    ``n_random`` bent lines (seeded); the first certified answer within ``tol_deg / 10`` wins.
    The optimisation's own integration is coarse (RK4, ``steps`` per segment); its answer is
    integrated again with joint steps of at most 0.25 deg (:func:`base_poses`), and the goal
    the optimisation aims at is corrected by the difference (up to 4 times, warm-started),
    so ``attitude_error_deg`` is the accurately integrated one. ``clearance_margin_m``: the
    margin the final motion check asks of the moving pairs (``margin_m`` should be at least it).
    """
    t0 = time.perf_counter()
    q0, q1 = np.asarray(q_start_rad, float), np.asarray(q_goal_rad, float)
    knot_counts = ATTITUDE_KNOT_COUNTS if knot_counts is None else tuple(knot_counts)
    options = tuple(sorted({**ATTITUDE_IPOPT_OPTIONS, **(ipopt_options or {})}.items()))
    rng = np.random.default_rng([seed, 9])
    quat0 = _quat(R_start)
    attempts = []
    errors_deg: list[float] = []  # each attempt's attitude_error_deg
    n = q0.size
    for n_knots in knot_counts:
        solver, final, lbx, ubx, lbg, ubg = _attitude_problem(
            chain, n_knots, float(margin_m), int(steps), int(clearance_points), options
        )
        for name, guess in initial_guesses(chain, q0, q1, n_knots, rng, n_random, bump_scale=0.5):
            nodes0 = np.vstack([q0, guess, q1])
            x = np.r_[guess.ravel(), (np.abs(np.diff(nodes0, axis=0)) + 1e-3).ravel()]
            p_here = np.r_[q0, q1, quat0, quat0]
            R_here = _rotation_of(np.array(final(x, p_here)).ravel())
            status, iters = "not run", 0
            for R_step in _slerp_goals(R_here, np.asarray(R_goal, float), continuation_deg):
                p = np.r_[q0, q1, quat0, _quat(R_step)]
                sol = solve_nlp(solver, x0=x, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
                status, iters = sol.status, iters + sol.iterations
                x = np.clip(sol.x, lbx, ubx)
                if not sol.success:
                    break
            # defect correction: the optimisation integrates coarsely (RK4, `steps` per
            # segment); integrate its path accurately, and aim the optimisation at the goal
            # rotated by the difference, until the accurate end attitude meets the goal
            R_aim = np.asarray(R_goal, float)
            err = math.inf
            for _ in range(_CORRECTIONS + 1):
                W = np.vstack([q0, x[: n_knots * n].reshape(n_knots, n), q1])
                R_opt = _rotation_of(np.array(final(x, np.r_[q0, q1, quat0, _quat(R_aim)])).ravel())
                R_true = _accurate_end(chain, W, R_start)
                err = rotation_angle_deg(np.asarray(R_goal, float).T @ R_true)
                if err <= tol_deg / 10 or not status.startswith("Solve"):
                    break
                # R_true ≈ R_opt · E with E = R_optᵀ R_true: aim at R_goal · Eᵀ
                R_aim = np.asarray(R_goal, float) @ R_true.T @ R_opt
                p = np.r_[q0, q1, quat0, _quat(R_aim)]
                sol = solve_nlp(solver, x0=x, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
                status, iters = sol.status, iters + sol.iterations
                x = np.clip(sol.x, lbx, ubx)
            W = np.vstack([q0, x[: n_knots * n].reshape(n_knots, n), q1])
            check = (
                check_path(chain, W, clearance_margin_m=clearance_margin_m)
                if err <= tol_deg / 10
                else None
            )
            certified = bool(check is not None and check.success)
            errors_deg.append(err)
            attempts.append(
                {
                    "knots": n_knots,
                    "initial_guess": name,
                    "status": status,
                    "ipopt_iterations": iters,
                    "attitude_error_deg": err,
                    "certified": certified,
                    "check": None if check is None else check.message,
                }
            )
            if certified:
                return AttitudePathResult(
                    success=True,
                    waypoints_rad=W,
                    check=check,
                    attitude_error_deg=err,
                    knots=n_knots,
                    attempts=attempts,
                    timing_s={"total": time.perf_counter() - t0},
                    message=f"path through {n_knots} knot(s) ends with the base within "
                    f"{err:.2g} deg of the goal attitude (optimisation), certified "
                    "collision-free",
                )
    best = min(errors_deg, default=math.nan)
    return AttitudePathResult(
        success=False,
        waypoints_rad=None,
        check=None,
        attitude_error_deg=best,
        knots=0,
        attempts=attempts,
        timing_s={"total": time.perf_counter() - t0},
        message=f"no certified collision-free path ends with the base within {tol_deg / 10:g} deg "
        f"of the goal attitude ({len(attempts)} optimisations, knot counts "
        f"{list(knot_counts)}; smallest attitude error {best:.3g} deg)",
    )


def _accurate_end(chain: Chain, W: np.ndarray, R_start: np.ndarray) -> np.ndarray:
    """End attitude along the straight segments through ``W``, joint steps ≤ _FINE_STEP_RAD."""
    pts = [W[:1]]
    for a, b in zip(W[:-1], W[1:]):
        m = max(1, math.ceil(np.abs(b - a).max() / _FINE_STEP_RAD))
        pts.append(a + np.outer(np.arange(1, m + 1) / m, b - a))
    return base_poses(chain, np.vstack(pts), R0=R_start).R[-1]


def _rotation_of(quat_wxyz: np.ndarray) -> np.ndarray:
    return quaternion_to_matrix(np.asarray(quat_wxyz, float))
