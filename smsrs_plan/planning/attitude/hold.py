"""A smooth joint path along which the base's attitude stays within a band of its start attitude
at every point and ends on it (``--base-attitude hold``): :func:`hold_attitude_path`.

The base turns at ``ω_b = A_ω(q) q̇`` (zero momentum), so a path along which ``A_ω(q) q' ≈ 0``
(the reaction null space: 21 of smsrs9's 24 directions at every configuration) barely turns it,
and a path that reaches the goal through it needs loops (their Lie brackets give the directions
the null space lacks). The path family is keep's (:mod:`.spline`); the problem
(:class:`~.problem.HoldProblem`) bounds the attitude after every Magnus step; the solvers
(:mod:`.hold_solver`): Levenberg-Marquardt on the base's rates, then an ℓ∞-penalty SQP on the
time surrogate with the band. Then the end attitude is polished against a finer integration
(defect correction) and the answer certified: collision-free with the margin
(:func:`~.smooth.certify_spline`), within the band at every s (:func:`certify_band`, a bound
between checked points as the clearance's), inside the joint limits (its control points are);
the end attitude integrated again by another method. Where a check fails: more clearance
samples or a finer grid for the band, and the SQP goes on (a few rounds).

docs/design.md (§6, ``--base-attitude hold``) explains the choices and the measurements. Angles
in radians, lengths in metres; ``s`` has no unit.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np

from ...blas import one_blas_thread
from ...model.chain import Chain
from ...model.dynamics import momentum_maps, momentum_rate_bounds, rate_bound_geometry
from ...model.result import Result
from ...model.rotations import matrix_to_rotvec, rotvec_to_matrix
from ..motion_check import bisect_bound
from .hold_solver import BandSQP, QPs, reactionless
from .magnus import MagnusGrid, end_rotation
from .physics import rotation_angle_deg
from .problem import HoldProblem
from .smooth import base_spline, certify_spline, independent_end
from .spline import DEGREE

__all__ = ["HoldPathResult", "certify_band", "control_points", "hold_attitude_path"]

log = logging.getLogger("smsrs_plan.attitude")

BAND_RESOLUTION_RAD = 1e-9  # an interval whose excursion cannot grow by more is settled
FREE_VARIABLES = 192  # the hold QP's size on smsrs9: 8 inner control points x 24 joints
_GAUSS = math.sqrt(3) / 6  # a Magnus step's Gauss points: its middle ∓ h·√3/6
_MAGNUS_C = math.sqrt(3) / 12  # θ = (u₁ + u₂)/2 + (√3/12) u₁ × u₂


# ---- the band, certified between samples ------------------------------------------------------


def _magnus_from(chain: Chain, path, s0: np.ndarray, R0: np.ndarray, s1: np.ndarray):
    """Attitudes at ``s1`` (K,) from ``R0`` (K, 3, 3) at ``s0``: one fourth-order Magnus step
    each, the numeric momentum map at its two Gauss points."""
    h = s1 - s0
    mid = (s0 + s1) / 2
    S = np.r_[mid - _GAUSS * h, mid + _GAUSS * h]
    A = momentum_maps(chain, path(S)).A_omega
    u = np.einsum("kij,kj->ki", A, path(S, 1) * np.r_[h, h][:, None])
    u1, u2 = u[: len(s0)], u[len(s0) :]
    return R0 @ rotvec_to_matrix((u1 + u2) / 2 + _MAGNUS_C * np.cross(u1, u2))


def _attitudes(chain: Chain, path, s: np.ndarray) -> np.ndarray:
    """Attitudes (relative to ``s[0]``) at the increasing ``s``, one Magnus step between two."""
    K = len(s) - 1
    steps = _magnus_from(chain, path, s[:-1], np.broadcast_to(np.eye(3), (K, 3, 3)), s[1:])
    R = np.empty((len(s), 3, 3))
    R[0] = np.eye(3)
    for k in range(K):
        R[k + 1] = R[k] @ steps[k]
    return R


def _angles(R: np.ndarray) -> np.ndarray:
    return np.linalg.norm(matrix_to_rotvec(R), axis=-1)


def certify_band(chain: Chain, path, band_rad: float, *, steps: int = 512,
                 target_rad: float = math.radians(0.05), max_checks: int = 200_000) -> Result:  # fmt: skip
    """Whether the base stays within ``band_rad`` of its start attitude along the whole of
    ``path`` (s ∈ [0, 1]), certified as the clearance is (:mod:`~smsrs_plan.planning.motion_check`).

    The attitude φ after Magnus steps on a grid of ``steps`` intervals, its integration error
    estimated by the same on every second point (the largest difference, added to every φ);
    between two checked points a, b (w apart) ``φ ≤ (φ_a + φ_b + w·Ω)/2``, Ω ≥ |ω| on the
    interval: ``|ω| ≤ |h|/λ_min(I_sys)`` (``h = H q'``: zero momentum), ``|h|`` below
    ``(|h_a| + |h_b| + w·ḣ)/2`` and λ_min above ``(λ_a + λ_b − w·İ)/2`` (and above the modules'
    own inertias), ``ḣ``, ``İ`` the bounds of
    :func:`~smsrs_plan.model.dynamics.momentum_rate_bounds` with ``|q'|`` bounded as in
    ``check_timed`` and ``|q''| ≤ path.derivative_bound(2)``. Intervals whose bound is not below
    the band by ``min(target_rad, half the room at their ends)`` are halved (one within the band
    whose bound cannot change by more than :data:`BAND_RESOLUTION_RAD` is settled).

    Returns ``success``, ``status`` (``certified``, ``exceeded``: a checked point is beyond
    the band, ``unsettled``), ``bound_rad`` (the certified largest excursion), ``sampled_max_rad``
    (the largest checked), ``integration_error_rad``, ``n_checks``."""
    geom = rate_bound_geometry(chain)
    A2 = path.derivative_bound(2)
    s = np.linspace(0.0, 1.0, steps + 1)
    R = _attitudes(chain, path, s)
    coarse = _attitudes(chain, path, s[::2])
    err = float(np.max(_angles(np.einsum("kji,kjl->kil", coarse, R[::2]))))

    def state_at(t):
        j = np.clip(np.searchsorted(s, t, side="right") - 1, 0, steps)
        Rt = R[j].copy()
        inner = t > s[j]
        if inner.any():
            Rt[inner] = _magnus_from(chain, path, s[j[inner]], R[j[inner]], t[inner])
        Q, Qd = path(t), path(t, 1)
        mm = momentum_maps(chain, Q)
        h = np.linalg.norm(np.einsum("kij,kj->ki", mm.H, Qd), axis=1)
        lam = np.linalg.eigvalsh(mm.inertia_kg_m2)[:, 0]
        return (band_rad - err - _angles(Rt))[:, None], np.column_stack([h, lam, Qd])

    def drop(ta, tb, va, vb):
        w = tb - ta
        V = (va[:, 2:] + vb[:, 2:] + A2[None, :] * w[:, None]) / 2
        h_rate, I_rate = momentum_rate_bounds(geom, V, A2)
        lam = np.maximum(geom.inertia_floor_kg_m2, (va[:, 1] + vb[:, 1] - I_rate * w) / 2)
        return (w * (va[:, 0] + vb[:, 0] + h_rate * w) / (2 * lam))[:, None]

    run = bisect_bound(
        state_at, s, drop, slack=lambda ends: np.maximum(1e-9, np.minimum(target_rad, ends / 2)),
        resolution=BAND_RESOLUTION_RAD, max_checks=max_checks,
    )  # fmt: skip
    sampled = band_rad - err - float(np.concatenate([np.ravel(c) for c in run.clearances]).min())
    status = {"collision": "exceeded", "contact": "unsettled", "checks": "unsettled"}.get(
        run.status, run.status
    )
    return Result(
        success=status == "certified", status=status,
        bound_rad=band_rad - run.lower if status == "certified" else math.inf,
        sampled_max_rad=sampled, integration_error_rad=err, n_checks=int(run.n_checks),
    )  # fmt: skip


# ---- the path -------------------------------------------------------------------------------


def control_points(n_joints: int) -> int:
    """The straight base path's control points for a chain of ``n_joints``: 10 up to smsrs9's 24
    joints, then fewer, so that the inner ones times the joints stay near :data:`FREE_VARIABLES`
    (7 on 36 joints, 6 from 48 on: a quintic's least). Each step's QP grows with the cube of its
    variables, and the reaction null space (n_joints - 3 directions) leaves a longer chain room
    enough with fewer points per joint (docs/design.md, hold)."""
    return int(min(10, max(DEGREE + 1, 2 + round(FREE_VARIABLES / n_joints))))


class HoldPathResult(Result):
    """Result of :func:`hold_attitude_path`.

    - ``success``; ``path`` (the :class:`~.spline.SplinePath`, None without success),
      ``candidate`` (the last path tried); ``message``
    - ``band``: :func:`certify_band`'s result; ``check``: the clearance's
      (:func:`~.smooth.certify_spline`); ``within_limits``
    - ``attitude_error_deg``: the end attitude's distance from the start on the fine Magnus grid;
      ``attitude_error_independent_deg``: integrated again by another method
    - ``largest_excursion_deg``: the smallest largest excursion the solver reached (its grid)
    - ``duration_factor``: the time surrogate; ``iterations``, ``evaluations``, ``qp_calls``,
      ``status``, ``timing_s``
    """


def hold_attitude_path(
    chain: Chain,
    q_start_rad: np.ndarray,
    q_goal_rad: np.ndarray,
    *,
    band_rad: float = math.radians(1.0),
    waypoints_rad: np.ndarray | None = None,
    clearance_margin_m: float = 0.005,
    tol_deg: float = 1e-3,
    n_control: int | None = None,
    n_steps: int = 64,
    n_clear: int = 192,
    time_limit_s: float = 60.0,
    compiled: bool | str = "cached",
    start: np.ndarray | None = None,
) -> HoldPathResult:
    """A smooth joint path from ``q_start_rad`` to ``q_goal_rad`` (rad, both kept) near the free
    path (``waypoints_rad``: the straight segment when None or two rows, else the certified
    detour's waypoints) along which the base's attitude stays within ``band_rad`` of its start
    attitude at every s (certified) and ends within ``tol_deg`` of it, certified collision-free
    with ``clearance_margin_m`` (m) with s as its time, inside the joint limits (module
    docstring). ``n_control`` control points of a straight base path (None:
    :func:`control_points` of the chain's joints; a detour's fit has at least
    ``4·segments + 6``), ``n_steps`` Magnus steps, ``n_clear`` clearance samples; ``time_limit_s``
    bounds the whole; ``compiled`` as :func:`~.smooth.smooth_attitude_path`'s; ``start``: the
    control points (the base spline's count) to start from, e.g. the answer of a wider band.
    Returns a :class:`HoldPathResult`."""
    t0 = time.perf_counter()
    deadline = t0 + float(time_limit_s)
    q0, q1 = np.asarray(q_start_rad, float), np.asarray(q_goal_rad, float)
    if n_control is None:
        n_control = control_points(chain.n_joints)
    with one_blas_thread(load=("scipy.linalg",)):  # bit for bit (and threads only contend)
        pb = HoldProblem(
            chain, base_spline(chain, q0, q1, waypoints_rad, n_control), band_rad=band_rad,
            compiled=compiled, n_steps=n_steps, n_clear=n_clear, margin_m=clearance_margin_m,
            buffer_m=0.002, band_m=0.03, max_rows=300,
        )  # fmt: skip
        qps = QPs()
        x0 = pb.x_base.copy() if start is None else np.asarray(start, float)[pb.var].ravel()
        it = reactionless(pb, qps, x0, target_rad=band_rad, deadline=deadline)
        sqp = BandSQP(pb, qps)
        it, status = sqp.run(pb.evaluate(it.x), iterations=60, optimise=25, deadline=deadline)
        result = _finish(pb, sqp, it, status, tol_deg, deadline)
    result.update(qp_calls=qps.calls, timing_s={"total": time.perf_counter() - t0,
                                                "qp": qps.seconds})  # fmt: skip
    return result


def _correct_end(pb: HoldProblem, sqp: BandSQP, it, fine: MagnusGrid, tol_deg: float,
                 deadline: float):  # fmt: skip
    """Polish the end and correct the defect of the solver's integration against ``fine`` (at
    most three rounds): returns the iterate and its end error on the fine grid (deg)."""
    err = math.inf
    for _ in range(3):
        it = sqp.polish(it, tol_rad=math.radians(tol_deg) / 20, deadline=deadline)
        P = pb.full(it.x)
        R_fine = end_rotation(pb.model, fine, P, False)[0]
        err = rotation_angle_deg(R_fine)
        if err <= tol_deg / 2:
            break
        R_coarse = end_rotation(pb.model, pb.grid, P, False)[0]
        pb.end_goal = R_fine.T @ R_coarse  # R_fine = R_coarse·Δ: aim the coarse at Δ⁻¹
        it = pb.evaluate(it.x)
    return it, err


def _finish(pb: HoldProblem, sqp: BandSQP, it, status: str, tol_deg: float,
            deadline: float) -> HoldPathResult:  # fmt: skip
    """Polish, certify (more samples where a check fails, at most four rounds), the result."""
    fine = MagnusGrid(len(pb.P0), pb.degree, 4 * pb.grid.n_steps)
    band = check = None
    err = math.inf
    for _ in range(4):
        if status != "met":
            break
        it, err = _correct_end(pb, sqp, it, fine, tol_deg, deadline)
        path = pb.path(it.x)
        check = certify_spline(pb.chain, path, clearance_margin_m=pb.clearance.margin)
        band = certify_band(pb.chain, path, pb.band)
        log.debug("certify: end %.2g deg, %s; band %s, bound %.3f deg", err, check.message,
                  band.status, math.degrees(band.bound_rad))  # fmt: skip
        if check.success and band.success and err <= tol_deg:
            break
        if not check.success:  # a dip between the clearance samples: more samples there
            pb.clearance.add_samples(check.s_at_min + np.linspace(-1.0, 1.0, 9) / 384)
            pb.clearance.h += 0.001
        if not band.success:  # the band between the solver's steps: a finer grid, less asked
            pb.grid.set_steps(2 * pb.grid.n_steps)
            fine.set_steps(4 * pb.grid.n_steps)
            sqp.Bf *= 0.9
            sqp.cuts.clear()
        it, status = sqp.run(pb.evaluate(it.x), iterations=40, optimise=0, deadline=deadline)
    return _result(pb, sqp, it, status, band, check, err, tol_deg)


def _result(pb: HoldProblem, sqp: BandSQP, it, status, band, check, err, tol_deg):
    chain = pb.chain
    path = pb.path(it.x)
    lo, hi = path.range_rad()
    within = bool(np.all(lo >= chain.q_min_rad) and np.all(hi <= chain.q_max_rad))
    certified = bool(status == "met" and band is not None and band.success and check is not None
                     and check.success and err <= tol_deg and within)  # fmt: skip
    err_independent = rotation_angle_deg(independent_end(chain, path)) if certified else math.nan
    ok = certified and err_independent <= 10 * tol_deg
    best = min(sqp.best_e, it.e)
    if ok:
        message = (
            f"smooth path within {math.degrees(band.bound_rad):.3g} deg of the start attitude "
            f"at every point (certified; {math.degrees(band.sampled_max_rad):.3g} deg at most "
            f"where checked), ending {err:.2g} deg from it, certified collision-free "
            f"({check.message}), inside the joint limits"
        )
    elif status == "met" and check is not None and not check.success:
        message = f"the path holds the band but is not certified collision-free ({check.message})"
    elif status == "met" and band is not None and not band.success:
        message = (
            f"no path certified within the {math.degrees(pb.band):g} deg band between the "
            f"solver's samples ({band.status}; {math.degrees(band.sampled_max_rad):.3g} deg where "
            "checked)"
        )
    else:
        why = {"time": "the time limit ran out", "stalled": "the iteration stalled",
               "iterations": "the iterations ran out"}.get(status, "the end attitude")  # fmt: skip
        message = (
            f"no path holds the base within {math.degrees(pb.band):g} deg: the smallest largest "
            f"excursion reached is {math.degrees(best):.3g} deg ({why})"
        )
    return HoldPathResult(
        success=ok, path=path if ok else None, candidate=path, message=message, band=band,
        check=check, within_limits=within, attitude_error_deg=float(err),
        attitude_error_independent_deg=float(err_independent),
        largest_excursion_deg=math.degrees(best), duration_factor=float(it.T),
        iterations=sqp.iterations, evaluations=pb.evaluations, status=status,
    )  # fmt: skip
