"""Reconfiguration planning: from a start configuration to the one a task asks for.

:func:`plan` is a short sequence of stages, each with a typed result:

1. **endpoints** (:func:`~smsrs_plan.planning.endpoints.resolve_endpoints`): start and goal read
   and checked once, and the chain they are on;
2. **configurations** (:func:`configurations`): the IK of a start or goal case, and among equally
   accurate solutions of the goal the one nearest the start (:mod:`smsrs_plan.ik.nearest`);
3. **path** (:func:`find_motion_path`): the straight joint-space segment when the motion check
   certifies it (:mod:`~smsrs_plan.planning.motion_check`), else certified waypoints (an OMPL
   detour, :mod:`~smsrs_plan.planning.paths.detour`, or the path optimisation,
   :mod:`~smsrs_plan.planning.paths.pathopt`);
4. **timing** (:func:`time_motion`): a jerk-limited ruckig trajectory, passing the waypoints
   without stopping when that timed motion is certified (:mod:`~smsrs_plan.planning.timing.nonstop`),
   else from rest to rest (:mod:`~smsrs_plan.planning.timing.trajectory`);
5. **free-floating** (:func:`free_floating_motion`): where the base goes in the inertial frame;
   with ``base_attitude`` keep or target, the path and timing that put it at the asked attitude;
6. the :class:`PlanResult`.

Every stage keeps the plan's clearance margin between the modules that the joints move relative
to each other. Angles in radians, the base frame for poses, the inertial frame for the base.

Errors: :class:`~smsrs_plan.model.files.InputError` for unusable input (a start outside the
limits, with overlapping modules or closer than the margin, an unknown file; the CLI exits 2),
:class:`PlanningError` when no plan exists (the goal's IK finds no configuration keeping the
margin, no certified path; exit 3), and its kind :class:`CompromiseError` when ``strict`` asks for
a goal that is met and the IK found only a compromise (exit 1).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..ik.nearest import NearestResult, nearest_solution
from ..ik.solve import IKResult, default_compiled, result_at, solve_fitness
from ..model.cases import Case
from ..model.chain import Chain
from ..model.fitness import Fitness, build_fitness
from ..model.kinematics import kinematics, pair_clearances_m
from ..model.result import Result
from ..progress import progress
from .attitude.hold import hold_attitude_path
from .attitude.physics import (
    ATTITUDE_TOL_DEG,
    WheelRows,
    free_floating_report,
    rotation_angle_deg,
    target_attitude,
)
from .attitude.smooth import smooth_attitude_path
from .attitude.spline import straight_spline
from .endpoints import Endpoint, Endpoints, resolve_endpoints
from .motion_check import MotionCheck, check_segment, sampled_collision
from .options import DEFAULT_CLEARANCE_MARGIN_M, PlanOptions, plan_options
from .paths.detour import find_detour
from .paths.pathopt import find_path, shorten_path
from .result import CompromiseError, PlanningError, PlanResult
from .timing.along_path import plan_along_path
from .timing.nonstop import plan_nonstop_trajectory
from .timing.trajectory import TrajectoryResult, plan_trajectory

__all__ = [
    "PlanningError",
    "CompromiseError",
    "PlanResult",
    "Endpoint",
    "PlanOptions",
    "plan",
    "configurations",
    "find_motion_path",
    "time_motion",
    "free_floating_motion",
    "Configurations",
    "MotionPath",
    "TimedMotion",
    "FreeFloatingMotion",
    "DEFAULT_CLEARANCE_MARGIN_M",
]


# ---- stage 2: configurations ------------------------------------------------------------


@dataclass(frozen=True)
class Configurations:
    """The start and goal configurations (rad) and the IK results behind them."""

    q_start_rad: np.ndarray
    q_goal_rad: np.ndarray
    start_ik: IKResult | None
    ik: IKResult | None
    ik_best: IKResult | None
    nearest: NearestResult | None
    seconds: float


def _solve(fitness: Fitness, options: PlanOptions) -> IKResult:
    res = solve_fitness(
        fitness,
        method=options.method,
        seed=options.seed,
        iterations=options.iterations,
        time_budget_s=options.time_budget_s,
    )
    if not (res.collision_free and res.margin_kept):  # a compromise is still a goal to plan to
        kept = (
            f" keeping the {fitness.clearance_margin_m * 1e3:g} mm clearance margin"
            if fitness.clearance_margin_m > 0
            else ""
        )
        raise PlanningError(
            f"the IK of {fitness.case.name} found no collision-free configuration"
            f"{kept} ({res.message}; fitness {res.fitness:.3e})"
        )
    return res


def _refuse_compromise(res: IKResult, role: str) -> None:
    if not res.reached:
        raise CompromiseError(f"the {role} {res.case} is met only as {res.compromise()}", res)


def configurations(ends: Endpoints, options: PlanOptions) -> Configurations:
    """The configurations of both endpoints: a state's own, a case's by its IK (the goal's
    nearest the start with ``ik_select="nearest"``); ``strict`` refuses a compromise."""
    t0 = time.perf_counter()

    def build(case: Case) -> Fitness:
        return build_fitness(
            case,
            ends.chain,
            compiled=default_compiled(options.method),
            clearance_margin_m=options.clearance_margin_m,
        )

    start_ik = None
    if ends.start.case is not None:
        start_ik = _solve(build(ends.start.case), options)
        if options.strict:
            _refuse_compromise(start_ik, "start")
    q_start = start_ik.q_rad if start_ik is not None else ends.start.q_rad
    if ends.goal.case is None:
        return Configurations(q_start, ends.goal.q_rad, start_ik, None, None, None,
                              time.perf_counter() - t0)  # fmt: skip
    case = ends.goal.case
    fitness = build(case)
    ik = ik_best = _solve(fitness, options)
    near = None
    if options.ik_select == "nearest":
        with progress(f"nearest solution of {case.name} to the start"):
            near = nearest_solution(
                fitness, ik_best.q_rad, q_start, fitness_tol=options.fitness_tol
            )
        seconds = near.timing_s["total"]
        timing = dict(ik_best.timing_s, nearest=seconds, total=ik_best.timing_s["total"] + seconds)
        ik = result_at(
            fitness,
            near.x,
            base=ik_best,
            timing_s=timing,
            ipopt_iterations=ik_best.ipopt_iterations + sum(r["iterations"] for r in near.runs),
        )
    if options.strict:
        _refuse_compromise(ik, "goal")
    return Configurations(q_start, ik.q_rad, start_ik, ik, ik_best, near, time.perf_counter() - t0)


# ---- stage 3: the path ------------------------------------------------------------------


@dataclass(frozen=True)
class MotionPath:
    """The certified piecewise straight path: ``waypoints_rad`` (K, n_joints), its ``check``;
    ``direct`` (the straight segment), ``direct_check``; ``path`` (the DetourResult or
    PathResult when waypoints were needed, else None)."""

    waypoints_rad: np.ndarray
    check: MotionCheck
    direct: bool
    direct_check: MotionCheck
    path: Result | None
    seconds: float


def find_motion_path(
    chain: Chain, q_start: np.ndarray, q_goal: np.ndarray, options: PlanOptions
) -> MotionPath:
    """The straight segment when it is certified, else waypoints by ``options.path_method``;
    PlanningError when none is found."""
    t0 = time.perf_counter()
    margin = options.clearance_margin_m
    direct_check = sampled_collision(chain, q_start, q_goal) or check_segment(
        chain, q_start, q_goal, clearance_margin_m=margin
    )
    if direct_check.success:
        return MotionPath(np.vstack([q_start, q_goal]), direct_check, True, direct_check, None,
                          time.perf_counter() - t0)  # fmt: skip
    path: Result
    if options.path_method.startswith("detour"):
        path = find_detour(
            chain, q_start, q_goal, seed=options.seed, time_limit_s=options.detour_time_s,
            clearance_margin_m=margin,
        )  # fmt: skip
        if path.success and options.path_method == "detour+shorten":
            short = shorten_path(chain, path.waypoints_rad, clearance_margin_m=margin)
            path.update(shortened=short)
            if short.success:
                path.update(
                    waypoints_rad=short.waypoints_rad,
                    check=short.check,
                    message=f"{path.message}; {short.message}",
                )
    else:
        with progress("path optimisation (the straight motion is not certified)"):
            path = find_path(
                chain, q_start, q_goal, seed=options.seed, knot_counts=options.knot_counts,
                clearance_margin_m=margin,
            )  # fmt: skip
    if not path.success:
        raise PlanningError(
            f"the straight motion is not collision-free ({direct_check.message}) and {path.message}"
        )
    return MotionPath(path.waypoints_rad, path.check, False, direct_check, path,
                      time.perf_counter() - t0)  # fmt: skip


# ---- stage 4: the timing ----------------------------------------------------------------


@dataclass(frozen=True)
class TimedMotion:
    """``trajectory`` through the path's waypoints; ``check``: the motion as executed (the
    timed check of a non-stop trajectory, else the path's)."""

    trajectory: TrajectoryResult
    check: MotionCheck
    seconds: float


def time_motion(chain: Chain, path: MotionPath, options: PlanOptions) -> TimedMotion:
    """The trajectory ``options.trajectory`` asks for through ``path``'s waypoints."""
    t0 = time.perf_counter()
    check = path.check
    if options.trajectory == "nonstop":
        traj = plan_nonstop_trajectory(
            path.waypoints_rad, chain, dt_s=options.dt_s,
            clearance_margin_m=options.clearance_margin_m,
        )  # fmt: skip
        if traj.mode == "nonstop":
            check = traj.timed_check
    else:
        traj = plan_trajectory(path.waypoints_rad, chain, dt_s=options.dt_s)
    return TimedMotion(traj, check, time.perf_counter() - t0)


# ---- stage 5: the free-floating base ----------------------------------------------------


@dataclass(frozen=True)
class FreeFloatingMotion:
    """The motion as executed with the base's: ``waypoints_rad``, ``trajectory``, ``check``,
    ``path_check`` (the free path's, or the base-attitude path's), ``report`` (the base's motion
    in Σ_I), ``seconds`` (of the report), ``attitude_seconds`` (of keep/target/hold) and
    ``attitude_cpu_seconds`` (its processor time: what a loaded machine does not stretch)."""

    waypoints_rad: np.ndarray
    trajectory: TrajectoryResult
    check: MotionCheck
    path_check: MotionCheck
    report: Result
    seconds: float
    attitude_seconds: float
    attitude_cpu_seconds: float = 0.0


def _start_pose(start: Endpoint) -> np.ndarray:
    return np.eye(4) if start.base_pose is None else start.base_pose


def free_floating_motion(
    ends: Endpoints,
    conf: Configurations,
    path: MotionPath,
    timed: TimedMotion,
    options: PlanOptions,
) -> FreeFloatingMotion:
    """The base's motion along the timed motion; with ``base_attitude`` keep or target, the
    smooth base-attitude path (:func:`~smsrs_plan.planning.attitude.smooth.smooth_attitude_path`,
    near the free path: the straight segment or the detour), with hold the path that keeps the
    base within ``attitude_band_rad`` all along
    (:func:`~smsrs_plan.planning.attitude.hold.hold_attitude_path`), timed along itself
    (:func:`~smsrs_plan.planning.timing.along_path.plan_along_path`), whose executed end attitude
    must be within :data:`~smsrs_plan.planning.attitude.physics.ATTITUDE_TOL_DEG` of the goal
    (PlanningError otherwise, its one line ending with a hint)."""
    t0 = time.perf_counter()
    chain, mode = ends.chain, options.base_attitude
    T0 = _start_pose(ends.start)
    R0, p0 = T0[:3, :3], T0[:3, 3]
    report = free_floating_report(chain, timed.trajectory, R0=R0, p0_m=p0)
    report.update(R_start=R0, p_start_m=p0, R_goal=None, goal_matches=None,
                  goal_attitude_error_deg=None, goal_tolerance_deg=None, attitude_path=None,
                  free_reference=None)  # fmt: skip
    free = FreeFloatingMotion(path.waypoints_rad, timed.trajectory, timed.check, path.check,
                              report, time.perf_counter() - t0, 0.0)  # fmt: skip
    if mode == "free":
        return free
    t_a, cpu_a = time.perf_counter(), time.process_time()
    if mode in ("keep", "hold"):
        R_goal, matches = R0, "the base's attitude at the start"
        change = np.eye(3)  # keeping an attitude does not depend on where the base starts
    else:
        R_goal, matches = target_attitude(chain, ends.goal.case, conf.q_goal_rad)
        change = R0.T @ R_goal
    if mode == "hold" and chain.attitude_control is not None:
        ap, hint = _wheel_candidates(chain, conf, path, options)
    else:
        ap, hint = _attitude_path(chain, conf, path, options, change)
    waypoints = path.waypoints_rad
    free_ref = {
        "duration_s": float(timed.trajectory.duration_s),
        "path_joint_motion_deg": float(np.degrees(np.abs(np.diff(waypoints, axis=0)).sum())),
        "base_attitude_change_deg": rotation_angle_deg(R0.T @ report.R_final),
        "goal_attitude_error_deg": rotation_angle_deg(R_goal.T @ report.R_final),
        "largest_excursion_deg": float(report.poses.attitude_change_deg.max()),
    }
    traj, report = _timed_along(chain, ap, options, R0, p0, R_goal, mode, hint)
    report.update(R_start=R0, p_start_m=p0, R_goal=R_goal, goal_matches=matches,
                  attitude_path=ap, free_reference=free_ref)  # fmt: skip
    ends_only = np.vstack([conf.q_start_rad, conf.q_goal_rad])  # a smooth path has no corners
    return FreeFloatingMotion(ends_only, traj, traj.timed_check, ap.check, report, free.seconds,
                              time.perf_counter() - t_a, time.process_time() - cpu_a)  # fmt: skip


def _attitude_path(chain: Chain, conf: Configurations, path: MotionPath, options: PlanOptions,
                   change: np.ndarray) -> tuple[Result, str]:  # fmt: skip
    """The smooth path of ``options.base_attitude`` (keep, target: the end attitude; hold: the
    band all along) near the free path, and the hint a refusal ends with; PlanningError when
    there is none."""
    mode, margin = options.base_attitude, options.clearance_margin_m
    ap: Result
    with progress(f"base-attitude path ({mode})"):
        if mode == "hold":
            hint = (
                "; a wider --attitude-band-deg, --base-attitude keep (the base ends where it "
                "started) or reaction wheels in the chain file (attitude_control) plan it"
            )
            ap = hold_attitude_path(
                chain, conf.q_start_rad, conf.q_goal_rad, band_rad=options.attitude_band_rad,
                waypoints_rad=path.waypoints_rad, clearance_margin_m=margin,
            )  # fmt: skip
        else:
            hint = "; --base-attitude free plans without it"
            ap = smooth_attitude_path(
                chain, conf.q_start_rad, conf.q_goal_rad, attitude_change=change,
                waypoints_rad=path.waypoints_rad, clearance_margin_m=margin,
            )  # fmt: skip
    if not ap.success:
        raise PlanningError(f"--base-attitude {mode}: {ap.message}{hint}")
    return ap, hint


WHEEL_BANDS = 2  # hold paths tried with reaction wheels: the band asked, then a fifth of it


def _wheel_candidates(chain: Chain, conf: Configurations, path: MotionPath,
                      options: PlanOptions) -> tuple[Result, str]:  # fmt: skip
    """hold with reaction wheels: they hold the base exactly, so the path need only be as
    reactionless as their capacity asks. The candidates, each timed along itself within the
    wheels' momentum and torque (:class:`~smsrs_plan.planning.attitude.physics.WheelRows`): the
    straight segment when it is certified, and the paths that hold the band by themselves, and
    a fifth of it (their residual momentum and its rate are small, the smaller the band); the
    shortest motion wins. Returns the winner (with its
    ``trajectory``) and the refusal hint."""
    hint = "; --base-attitude keep plans without holding the attitude on the way"
    control, margin = chain.attitude_control, options.clearance_margin_m
    candidates = []
    if path.direct:
        line = straight_spline(conf.q_start_rad, conf.q_goal_rad, 10)
        candidates.append(Result(
            success=True, path=line, check=path.check, band=None, attitude_error_deg=0.0,
            iterations=0, timing_s={"total": 0.0}, kind="straight",
            message="the straight segment, the wheels holding the base",
        ))  # fmt: skip
    band, start = options.attitude_band_rad, None
    for _ in range(WHEEL_BANDS):  # the band, then a fifth of it: more reactionless, less torque
        with progress(
            f"base-attitude path (hold, reactionless within {math.degrees(band):.2g} deg)"
        ):
            hp = hold_attitude_path(
                chain, conf.q_start_rad, conf.q_goal_rad, band_rad=band, start=start,
                waypoints_rad=path.waypoints_rad, clearance_margin_m=margin,
            )  # fmt: skip
        if not hp.success:
            break
        hp.update(kind="reactionless", band_rad=band)
        candidates.append(hp)
        band, start = band / 5, hp.path.control_points_rad
    if not candidates:
        raise PlanningError(f"--base-attitude hold: {hp.message}{hint}")
    with progress("timing within the reaction wheels' capacity"):
        for c in candidates:
            c["trajectory"] = plan_along_path(
                c.path, chain, dt_s=options.dt_s, clearance_margin_m=margin,
                extra=WheelRows(chain, control, c.path),
            )  # fmt: skip
    return min(candidates, key=lambda c: c.trajectory.duration_s), hint


def _timed_along(chain: Chain, ap: Result, options: PlanOptions, R0, p0, R_goal, mode: str,
                 hint: str) -> tuple[TrajectoryResult, Result]:  # fmt: skip
    """The smooth path timed along itself (``q(t) = path(s(t))`` exactly, so the attitude is
    the path's; with reaction wheels the candidate's own timing), certified, and the base's
    motion along it (held by the wheels when the chain has them); PlanningError when the timed
    motion is not certified, ends beyond the tolerance or asks more than the wheels give."""
    margin = options.clearance_margin_m
    wheels = mode == "hold" and chain.attitude_control is not None
    traj = ap.trajectory if wheels else plan_along_path(ap.path, chain, dt_s=options.dt_s,
                                                        clearance_margin_m=margin)  # fmt: skip
    if not traj.timed_check.success:
        raise PlanningError(
            f"--base-attitude {mode}: the timed motion along the smooth path is not certified "
            f"collision-free ({traj.timed_check.message}){hint}"
        )
    report = free_floating_report(chain, traj, R0=R0, p0_m=p0, held=wheels)
    if wheels:
        _within_wheels(chain.attitude_control, report, hint)
    err = rotation_angle_deg(R_goal.T @ report.R_final)
    if err > ATTITUDE_TOL_DEG:
        raise PlanningError(
            f"--base-attitude {mode}: the executed trajectory ends {err:.3g} deg from the goal "
            f"attitude (tolerance {ATTITUDE_TOL_DEG:g} deg; the smooth path ends "
            f"{ap.attitude_error_deg:.2g} deg from it){hint}"
        )
    report.update(goal_attitude_error_deg=err, goal_tolerance_deg=ATTITUDE_TOL_DEG)
    return traj, report


def _within_wheels(control, report: Result, hint: str) -> None:
    """The executed samples' wheel momentum and torque against the capacity (the timing keeps
    it on a fine grid of the path; this checks the samples), with their largest shares."""
    h_share = float(control.momentum_share(report.wheel_momentum_N_m_s).max())
    tau_share = float(control.torque_share(report.wheel_torque_N_m).max())
    report.update(wheel_momentum_share=h_share, wheel_torque_share=tau_share)
    if max(h_share, tau_share) > 1.0 + 1e-3:
        raise PlanningError(
            f"--base-attitude hold: the reaction wheels would need {h_share:.3g} of their "
            f"momentum and {tau_share:.3g} of their torque at the samples{hint}"
        )


# ---- the plan ---------------------------------------------------------------------------


def plan(
    start: Any,
    goal: Any,
    *,
    chain: Chain | str | os.PathLike | None = None,
    options: PlanOptions | None = None,
    **choices: Any,
) -> PlanResult:
    """Plan the motion from ``start`` to ``goal`` (the stages of the module docstring).

    ``start``: a bundled name or file — a state (``q_deg``), a case (its IK is solved first) or
    the ``plan.json`` of an earlier plan (its end configuration) —, a :class:`PlanResult` (its
    end configuration), a :class:`~smsrs_plan.model.cases.Case`, or the joint angles (rad,
    joint-vector order). ``goal``: the same but a plan. ``chain``: default the one the files
    name (they must agree), else smsrs9. ``options``: a
    :class:`~smsrs_plan.planning.options.PlanOptions`, and ``choices`` any of its fields by
    keyword (``plan("current", "case1", seed=3, base_attitude="keep")``); each is checked
    there, and its docstring says what it does.
    """
    opts = plan_options(options, **choices)
    t0 = time.perf_counter()
    ends = resolve_endpoints(
        start, goal, chain=chain, clearance_margin_m=opts.clearance_margin_m,
        base_attitude=opts.base_attitude,
    )  # fmt: skip
    conf = configurations(ends, opts)
    path = find_motion_path(ends.chain, conf.q_start_rad, conf.q_goal_rad, opts)
    timed = time_motion(ends.chain, path, opts)
    motion = free_floating_motion(ends, conf, path, timed, opts)
    return _plan_result(ends, conf, path, timed, motion, opts, time.perf_counter() - t0)


def _plan_result(
    ends: Endpoints,
    conf: Configurations,
    path: MotionPath,
    timed: TimedMotion,
    motion: FreeFloatingMotion,
    options: PlanOptions,
    total_s: float,
) -> PlanResult:
    C = pair_clearances_m(ends.chain, motion.trajectory.q_rad)
    reached = conf.ik is None or bool(conf.ik.reached)
    success = reached and bool(motion.check.success)
    how = "certified collision-free" if motion.check.success else "NOT certified"
    message = (
        f"{ends.start.name} -> {ends.goal.name}: {motion.trajectory.duration_s:.2f} s, {how}"
        + ("" if reached else "; the goal is a best compromise")
    )
    return PlanResult(
        success=success,
        message=message,
        start=ends.start,
        goal=ends.goal,
        q_start_rad=conf.q_start_rad,
        q_goal_rad=conf.q_goal_rad,
        options=options,
        ik=conf.ik,
        ik_best=conf.ik_best,
        nearest=conf.nearest,
        start_ik=conf.start_ik,
        direct=path.direct,
        direct_check=path.direct_check,
        path=path.path,
        waypoints_rad=motion.waypoints_rad,
        trajectory=motion.trajectory,
        check=motion.check,
        path_check=motion.path_check,
        sample_clearance_m=C.min(axis=1),
        sample_clearance_varying_m=C[:, kinematics(ends.chain).counted_pairs].min(axis=1),
        joint_motion_rad=conf.q_goal_rad - conf.q_start_rad,
        chain=ends.chain,
        free_floating=motion.report,
        timing_s={
            "ik": conf.seconds,
            "path": path.seconds,
            "trajectory": timed.seconds + motion.seconds,
            "attitude": motion.attitude_seconds,
            "attitude_cpu": motion.attitude_cpu_seconds,
            "total": total_s,
        },
    )
