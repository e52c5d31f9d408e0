"""Smooth joint paths along which the free-floating base ends at a given attitude
(``--base-attitude keep|target``): :func:`smooth_attitude_path`.

The base's end attitude depends on the geometric joint path alone (zero momentum), so the path
is the decision: a smooth path from the start to the goal configuration (both fixed) along which
the base turns by a given rotation (the identity for keep), near the free path (the straight
segment, or the certified OMPL detour), certified collision-free and inside the joint limits
over the whole path; the path is then timed along itself
(:mod:`smsrs_plan.planning.timing.along_path`), so the motion does not stop and the attitude is
the path's.

One attempt: the :class:`~.problem.AttitudeProblem` on the base spline, solved by the
:class:`~.solver.SQP` (a homotopy of the turn asked); the defect correction against a finer
Magnus integration; the certification by :func:`certify_spline` (where it finds a dip, more
samples and a polish); the end attitude integrated again by another method. When the attempt
from the base path fails, it is tried again from paths that loop in two joints (on small
chains the base path may not turn the base about every axis to first order). docs/design.md (§6,
``--base-attitude``) explains the choices and the measurements behind them. Angles in radians,
lengths in metres, rotations as 3x3 matrices (Σ_b components to Σ_I); ``s`` has no unit.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ...blas import one_blas_thread
from ...model.chain import Chain
from ...model.result import Result
from ...model.rotations import matrix_to_rotvec, rotvec_to_matrix
from ..motion_check import check_timed
from .magnus import MagnusGrid, end_rotation
from .physics import base_poses, rotation_angle_deg
from .problem import AttitudeProblem, Iterate, min_clearance
from .solver import SQP, AttitudeSolver, Status
from .spline import SplinePath, fitted_spline, straight_spline

__all__ = ["AttitudePathResult", "certify_spline", "smooth_attitude_path"]

log = logging.getLogger("smsrs_plan.attitude")


class AttitudePathResult(Result):
    """Result of :func:`smooth_attitude_path`.

    - ``success``; ``path``: the :class:`~.spline.SplinePath` (None without success);
      ``candidate``: the last path tried; ``message``
    - ``attitude_error_deg``: the end attitude's distance from the goal on the solver's fine
      Magnus grid; ``attitude_error_independent_deg``: integrated again along the path
      (:func:`~smsrs_plan.planning.attitude.physics.base_poses`, 513 samples, 4 substeps)
    - ``check``: the motion check of the path (``s`` as its time); ``within_limits``
      (the path stays in the box of its control points, all inside the joint limits)
    - ``duration_factor``: the time surrogate (≈ time at top speed along the path / that of
      the straight segment); ``iterations``, ``evaluations``, ``status``, ``history`` (the
      solver's :class:`~.solver.StepRecord` list), ``attempts``, ``timing_s`` (``total``)
    """


def independent_end(chain, path) -> np.ndarray:
    """The end attitude (relative to the start) along ``path`` by the project's own integrator
    (:func:`~smsrs_plan.planning.attitude.physics.base_poses`: midpoint exponential steps on the
    cubic Hermite curves through 513 samples and their derivatives, 4 steps each)."""
    s = np.linspace(0.0, 1.0, 513)
    return base_poses(chain, path(s), qd_rad_s=path(s, 1), t_s=s, substeps=4).R[-1]


def certify_spline(chain: Chain, path, *, clearance_margin_m: float, dt: float = 1 / 128):
    """:func:`~smsrs_plan.planning.motion_check.check_timed` of the path with ``s`` as its
    time: positions and derivatives at requested ``s``, ``|q''| ≤ path.derivative_bound(2)``."""

    def state_at(s):
        return path(s), path(s, 1)

    return check_timed(
        chain,
        state_at,
        1.0,
        dt_s=dt,
        clearance_margin_m=clearance_margin_m,
        acceleration_max_rad_s2=path.derivative_bound(2),
    )


@dataclass
class _Settings:
    """One attempt's settings (see :func:`_attempt`)."""

    tol_deg: float = 1e-3
    independent_tol_deg: float = 0.01
    n_control: int = 10
    n_steps: int = 64
    n_clear: int = 96
    n_time: int = 64
    p_norm: int = 8
    compiled: bool | str = "cached"
    clearance_buffer_m: float = 0.002
    clearance_band_m: float = 0.03
    max_rows: int = 200
    turn_deg: float = 10.0
    jerk_term: bool = True
    max_iterations: int = 300
    solver: Callable[..., AttitudeSolver] = SQP


@dataclass
class _Attempt:
    """Where an attempt stands: the problem and its solver, the last iterate and status, its
    path, the end attitude on the fine grid and its error (deg), the last certification."""

    pb: AttitudeProblem
    sqp: AttitudeSolver
    fine: MagnusGrid
    goal: np.ndarray  # the attitude change asked (the problem's G moves in defect correction)
    it: Iterate
    status: Status
    path: SplinePath | None = None
    R_fine: np.ndarray | None = None
    err_deg: float = math.nan
    check: Result | None = None

    def measure(self) -> None:
        """The path of the iterate, its end attitude on the fine grid and that one's error."""
        self.path = SplinePath(self.pb.full(self.it.x), self.pb.degree)
        self.R_fine = end_rotation(self.pb.model, self.fine, self.path.control_points_rad, False)[0]
        self.err_deg = rotation_angle_deg(self.goal.T @ self.R_fine)

    def polish(self, tol_rad: float, deadline: float) -> None:
        self.it, self.status = self.sqp.run(
            self.it.x, tol_rad=tol_rad, optimise=False, max_iterations=40, deadline=deadline
        )
        self.measure()


def base_spline(chain, q0, q1, waypoints_rad, n_control: int) -> SplinePath:
    """The straight segment, or the fit to a detour's waypoints (``4·segments + 6`` points)."""
    if waypoints_rad is None or len(waypoints_rad) <= 2:
        return straight_spline(q0, q1, n_control)
    W = np.asarray(waypoints_rad, float)
    return fitted_spline(W, chain.velocity_max_rad_s, max(n_control, 4 * (len(W) - 1) + 6))


def _defect_correction(a: _Attempt, cfg: _Settings, tol_rad: float, deadline: float) -> None:
    """The solver's integration (Magnus, n_steps) against the fine one: aim the solver at the
    goal rotated by their difference and polish, up to 5 times."""
    pb = a.pb
    for _ in range(5):
        if a.status != "converged" or a.err_deg <= cfg.tol_deg / 2:
            break
        R_coarse, _ = end_rotation(pb.model, pb.grid, pb.full(a.it.x), False)
        E = matrix_to_rotvec(R_coarse.T @ a.R_fine)
        if np.linalg.norm(E) > math.radians(0.05) and pb.grid.n_steps < 4 * cfg.n_steps:
            # the path turns too much per step for the solver's integration: refine it (the
            # fine grid too) rather than correct a large, fast-changing defect
            pb.grid.set_steps(2 * pb.grid.n_steps)
            a.fine.set_steps(4 * pb.grid.n_steps)
            pb.G = a.goal
        else:
            pb.G = pb.G @ rotvec_to_matrix(-E)
        a.polish(tol_rad, deadline)
        log.debug(
            f"defect correction: {math.degrees(np.linalg.norm(E)):.3g} deg -> {a.err_deg:.3g}"
        )


def _correct_and_certify(a: _Attempt, cfg: _Settings, margin: float, tol_rad: float,
                         deadline: float) -> None:  # fmt: skip
    """Defect correction, then certification; where the path is not certified between the
    samples, check the clearance where it dipped too, ask a little more of every sample, and
    polish (up to 6 rounds)."""
    for _ in range(6):
        _defect_correction(a, cfg, tol_rad, deadline)
        if a.status != "converged" or a.err_deg > cfg.tol_deg:
            break
        a.check = certify_spline(a.pb.chain, a.path, clearance_margin_m=margin)
        log.debug(f"check: {a.check.message}")
        if a.check.success:
            break
        rows = a.pb.clearance
        rows.add_samples(a.check.s_at_min + np.linspace(-1.0, 1.0, 9) / (2 * cfg.n_clear))
        rows.h += cfg.clearance_buffer_m / 2
        a.polish(tol_rad, deadline)


def _attempt(
    chain: Chain,
    q_start_rad: np.ndarray,
    q_goal_rad: np.ndarray,
    *,
    deadline: float,
    attitude_change: np.ndarray,
    waypoints_rad: np.ndarray | None = None,
    clearance_margin_m: float = 0.005,
    **settings,
) -> AttitudePathResult:
    """One homotopy of :func:`smooth_attitude_path` (its first asked turn ``turn_deg``).

    Settings (:class:`_Settings`): ``tol_deg`` (the end attitude the solver's fine integration
    must meet; the independent one, :func:`independent_end`, within ``independent_tol_deg``);
    ``n_control`` control points of a straight base path (a detour's fit has
    ``4·segments + 6``); ``n_steps`` Magnus steps (refined up to 4x when the fine integration
    disagrees); ``n_clear`` clearance samples, which must keep margin + ``clearance_buffer_m``,
    those within ``clearance_band_m`` of it as rows (at most ``max_rows``); ``n_time`` samples
    and the ``p_norm`` of the time surrogate, with the jerk term or not (``jerk_term``);
    ``max_iterations`` of the first run; ``solver``: what solves the problem (built as
    ``solver(problem, turn_rad=...)``, default :class:`~.solver.SQP`); ``deadline``
    (perf_counter time) after which it stops.
    Every step is logged at DEBUG level (logger ``smsrs_plan.attitude``)."""
    t0 = time.perf_counter()
    cfg = _Settings(**settings)
    q0, q1 = np.asarray(q_start_rad, float), np.asarray(q_goal_rad, float)
    G = np.asarray(attitude_change, float)
    margin = float(clearance_margin_m)
    base = base_spline(chain, q0, q1, waypoints_rad, cfg.n_control)
    res = _solve(chain, base, G, cfg, margin, deadline, None)
    if not res.success and res.status != "time":
        # the homotopy from the base path did not get there (on small chains the base path may
        # not turn the base about every axis to first order: a joint moving alone, a symmetric
        # configuration): start from paths that loop in two joints instead, on a base path
        # with more control points (room for the loops)
        wide = base_spline(chain, q0, q1, waypoints_rad, max(cfg.n_control, _LOOP_CONTROL))
        tries = _loop_starts(_problem(chain, wide, G, cfg, margin), _LOOP_TRIES)
        tried = 0
        for x0 in tries:
            if time.perf_counter() > deadline:
                break
            tried += 1
            looped = _solve(chain, wide, G, cfg, margin, deadline, x0)
            if looped.success:
                res = looped
                break
        if not res.success and tried:
            res["message"] += f"; the same from {tried} looped start{'s' * (tried > 1)}"
    res["timing_s"] = {"total": time.perf_counter() - t0}
    return res


_LOOP_TRIES = 6  # loop starts tried when the base path's homotopy fails
_LOOP_CONTROL = 20  # control points of their base path
_LOOP_JOINTS = 6  # the joints they loop in: the 6 whose change turns the base most


def _problem(chain, base, G, cfg: _Settings, margin: float) -> AttitudeProblem:
    return AttitudeProblem(
        chain, base, G, compiled=cfg.compiled, n_steps=cfg.n_steps, n_clear=cfg.n_clear,
        n_time=cfg.n_time, p_norm=cfg.p_norm, margin_m=margin, buffer_m=cfg.clearance_buffer_m,
        band_m=cfg.clearance_band_m, max_rows=cfg.max_rows, jerk_term=cfg.jerk_term,
    )  # fmt: skip


def _rank(J: np.ndarray) -> int:
    """The axes a change of the path turns the base about, to first order: the singular values
    of the attitude Jacobian above max(1e-4, 1e-6·largest) (rad of turn per rad of control
    point)."""
    sv = np.linalg.svd(J, compute_uv=False)
    return int((sv > max(1e-4, 1e-6 * sv[0])).sum())


def _loop_starts(pb: AttitudeProblem, count: int) -> list[np.ndarray]:
    """Starts that bend the base path into a loop in two joints j, k: ``+A_j sin(π s)`` on j
    and ``+A_k sin(2π s)`` on k at the control points' abscissae (``A`` = a quarter of the
    joint's range, at most 0.5 rad; clipped to the limits), among the ``_LOOP_JOINTS`` joints
    whose change turns the base most at the base path; the ``count`` whose attitude Jacobian
    is best conditioned (largest smallest singular value) first."""
    g = np.array([pb.grid.knots[i + 1 : i + pb.degree + 1].mean() for i in pb.var])
    chain = pb.chain
    amp = np.minimum(0.5, 0.25 * (chain.q_max_rad - chain.q_min_rad))
    J = pb.evaluate(pb.x_base).J.reshape(3, pb.m, pb.n)
    joints = np.argsort(-np.linalg.norm(J, axis=(0, 1)), kind="stable")[:_LOOP_JOINTS]
    scored = []
    for j in joints:
        for k in joints:
            if j == k:
                continue
            X = pb.x_base.reshape(pb.m, pb.n).copy()
            X[:, j] += amp[j] * np.sin(np.pi * g)
            X[:, k] += amp[k] * np.sin(2 * np.pi * g)
            x = np.clip(X.ravel(), pb.lo, pb.hi)
            sv = np.linalg.svd(pb.evaluate(x).J, compute_uv=False)
            scored.append((-sv[-1], j, k, x))
    scored.sort(key=lambda t: t[:3])
    return [x for *_, x in scored[:count]]


def _solve(chain, base, G, cfg: _Settings, margin: float, deadline: float, x0):
    """The problem on ``base`` solved from ``x0`` (None: the base path), corrected, certified."""
    t0 = time.perf_counter()
    pb = _problem(chain, base, G, cfg, margin)
    sqp = cfg.solver(pb, turn_rad=math.radians(cfg.turn_deg))
    tol_rad = math.radians(cfg.tol_deg) / 10
    x = pb.x_base.copy() if x0 is None else np.asarray(x0, float)
    it, status = sqp.run(x, tol_rad=tol_rad, optimise=True, max_iterations=cfg.max_iterations,
                         deadline=deadline)  # fmt: skip
    a = _Attempt(pb, sqp, MagnusGrid(len(pb.P0), pb.degree, 4 * cfg.n_steps), G, it, status)
    a.measure()
    _correct_and_certify(a, cfg, margin, tol_rad, deadline)
    return _result(a, cfg, time.perf_counter() - t0)


def _result(a: _Attempt, cfg: _Settings, seconds: float) -> AttitudePathResult:
    chain, path, check = a.pb.chain, a.path, a.check
    assert path is not None
    err_independent = math.nan
    if check is not None and check.success:  # integrated again by another method
        err_independent = rotation_angle_deg(a.goal.T @ independent_end(chain, path))
    lo, hi = path.range_rad()
    within = bool(np.all(lo >= chain.q_min_rad) and np.all(hi <= chain.q_max_rad))
    ok = bool(
        check is not None
        and check.success
        and a.status == "converged"
        and a.err_deg <= cfg.tol_deg
        and err_independent <= cfg.independent_tol_deg
        and within
    )
    if ok and check is not None:
        message = (
            f"smooth path ends {a.err_deg:.2g} deg from the goal attitude, certified "
            f"collision-free ({check.message}), inside the joint limits"
        )
    else:
        message = _failure(a)
    return AttitudePathResult(
        success=ok,
        path=path if ok else None,
        candidate=path,
        message=message,
        attitude_error_deg=float(a.err_deg),
        attitude_error_independent_deg=float(err_independent),
        check=check,
        within_limits=within,
        duration_factor=float(a.it.T),
        iterations=a.sqp.iterations,
        evaluations=a.sqp.evaluations,
        status=a.status,
        history=a.sqp.history,
        timing_s={"total": seconds},
    )


_STATUS_TEXT = {"stalled": "the iteration stalled", "iterations": "the iterations ran out"}


def _failure(a: _Attempt) -> str:
    """One line: why no path was found, in facts of the last path tried."""
    pb, it, check = a.pb, a.it, a.check
    res = f"{a.err_deg:.3g} deg short of the goal attitude"
    if a.status == "converged" and check is not None and not check.success:
        return f"the path meets the attitude but is not certified collision-free ({check.message})"
    if pb.n == 1:  # one joint: every path from start to goal turns the base alike
        why = "with one joint, the base's turn does not depend on the path"
        return f"no smooth path found: {res} ({why})"
    if a.status == "time":
        return f"no smooth path found: {res} (the time limit ran out)"
    x = it.x
    rank = _rank(it.J)
    at_limit = np.unique(
        np.flatnonzero(((x <= pb.lo + 1e-9) | (x >= pb.hi - 1e-9)).reshape(pb.m, pb.n).any(0))
    )
    names = [pb.chain.joint_names[j] for j in at_limit]
    facts = [_STATUS_TEXT.get(a.status, f"the iteration {a.status}")]
    if rank < 3:
        facts.append(f"where a change of the path turns the base about {rank} axis/axes only")
    if names:
        facts.append(f"with joints {', '.join(names)} at their limits")
    if min_clearance(it.c) < pb.clearance.h:
        facts.append("with modules at their clearance bound")
    return f"no smooth path found: {res} ({' '.join(facts)})"


def smooth_attitude_path(
    chain: Chain,
    q_start_rad: np.ndarray,
    q_goal_rad: np.ndarray,
    *,
    attitude_change: np.ndarray,
    waypoints_rad: np.ndarray | None = None,
    clearance_margin_m: float = 0.005,
    turns_deg: tuple[float, ...] = (10.0,),
    time_limit_s: float = 60.0,
    compiled: bool | str = "cached",
    **options,
) -> AttitudePathResult:
    """A smooth joint path from ``q_start_rad`` to ``q_goal_rad`` (rad; both kept: the goal still
    solves the task) along which the free-floating base turns by ``attitude_change`` (3x3: the
    end attitude in the start attitude's frame, ``R_startᵀ R_end``; the identity keeps the
    attitude, whatever the start attitude), near the free path (``waypoints_rad``: the straight
    segment when None or two rows, else the certified detour's waypoints), certified
    collision-free with ``clearance_margin_m`` (m) with s as its time, inside the joint limits
    everywhere (its control points are), its end attitude within 0.001° (and within 0.01°
    integrated again by :func:`~smsrs_plan.planning.attitude.physics.base_poses`). The method is
    in docs/design.md (§6, ``--base-attitude``) and :mod:`.solver`.

    ``turns_deg``: the first turn the homotopy asks of each attempt; with several, each runs
    and the answer with the shortest time surrogate wins (the local optimum depends on the
    homotopy; ``benchmarks/free_floating.py --turns 10,20`` measures what a second one gives for
    its planning time). ``time_limit_s`` bounds the whole.
    ``compiled``: the model as compiled C (True: compile when not cached), only when cached
    (``"cached"``, default; else the CasADi VM) or the VM (False). ``options``: the solver's
    settings (:func:`_attempt`). Returns an :class:`AttitudePathResult`.
    """
    t0 = time.perf_counter()
    deadline = t0 + float(time_limit_s)
    results: list[AttitudePathResult] = []
    with one_blas_thread(load=("scipy.linalg",)):  # bit for bit (and threads only contend)
        _attempts(results, turns_deg, deadline, chain, q_start_rad, q_goal_rad,
                  attitude_change=attitude_change, waypoints_rad=waypoints_rad,
                  clearance_margin_m=clearance_margin_m, compiled=compiled, **options)  # fmt: skip
    good = [r for r in results if r.success]
    best = min(good, key=lambda r: r.duration_factor) if good else results[0]
    best["attempts"] = [
        {"turn_deg": float(t), "success": r.success, "duration_factor": r.duration_factor}
        for t, r in zip(turns_deg, results)
    ]
    best["timing_s"] = {"total": time.perf_counter() - t0}
    return best


def _attempts(results, turns_deg, deadline, chain, q_start_rad, q_goal_rad, **kwargs) -> None:
    for turn in turns_deg:
        results.append(
            _attempt(
                chain, q_start_rad, q_goal_rad, deadline=deadline, turn_deg=float(turn), **kwargs
            )  # fmt: skip
        )
        if time.perf_counter() > deadline:
            break
