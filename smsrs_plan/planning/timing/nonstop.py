"""Trajectories that do not stop at waypoints: ruckig segments with chosen waypoint velocities.

Through waypoints ``W_0 .. W_K`` (joint angles, rad) the satellite starts and ends at rest and
passes each interior waypoint with a velocity chosen per joint from the rest-to-rest motion of
:mod:`smsrs_plan.planning.timing.trajectory`: with ``v̄_k = (W_{k+1} − W_k) / T_k`` the mean velocity of
rest-to-rest segment k (T_k its time-optimal duration), joint j passes waypoint k at
``scale · sign · min(|v̄_{k−1,j}|, |v̄_{k,j}|)`` when it moves the same way on both sides and at
rest when it turns back (clipped to the joint's velocity limit). Each segment is then one ruckig
state-to-state calculation (rest or that velocity, zero acceleration at the waypoints, time
synchronisation), so velocity, acceleration and jerk stay within the chain's limits.

A second family keeps one segment straight: segment s is timed with phase synchronisation and
the waypoints at its ends are passed with velocity ``scale · v̄_s`` (parallel to it; scaled down
as a whole where a joint would pass its limit), so along s the motion stays on the certified
polyline and only the other segments bend (:data:`STRAIGHT_SCALES`). Near a start or goal that
is close to contact, the bend of a time-synchronised first or last segment is what collides.

The joints no longer keep one time profile per segment, so the motion leaves the straight
segments between waypoints. That is why a candidate counts only when the *timed* motion itself is
certified collision-free by :func:`~smsrs_plan.planning.motion_check.check_timed` and stays inside
the joint limits (ruckig's position extrema of every segment). Every scale of :data:`SCALES` is
timed (one ruckig calculation per segment, microseconds), and the candidates are checked
shortest first: the first certified one (the shortest certified candidate) wins, so the costly
timed check usually runs once; if none is certified, the rest-to-rest trajectory
(the certified polyline itself) is returned. The open-source ruckig has no intermediate waypoints
(that is Ruckig Pro or its cloud API), hence the chosen velocities.

Angles in radians, times in seconds; per-joint limits in rad/s, rad/s², rad/s³.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from ruckig import Trajectory

from ...model import bounds
from ...model.chain import Chain
from ..motion_check import MotionCheck, check_timed
from .trajectory import (
    SegmentError,
    TrajectoryResult,
    chain_limits,
    plan_trajectory,
    sample_grid,
    sampled_jerk,
    sampled_state,
    segment,
    trajectory_result,
)

__all__ = [
    "SCALES",
    "STRAIGHT_SCALES",
    "waypoint_velocities",
    "straight_segment_velocities",
    "nonstop_segments",
    "plan_nonstop_trajectory",
]

SCALES = (
    4.0,
    3.0,
    2.0,
    1.5,
    1.0,
    0.5,
    0.25,
)  # waypoint-velocity scales tried; the shortest certified wins
STRAIGHT_SCALES = (
    2.0,
    1.0,
    0.5,
    0.25,
)  # the same, with one segment kept straight (module docstring)


def waypoint_velocities(
    waypoints_rad: np.ndarray,
    segment_durations_s: np.ndarray,
    velocity_max_rad_s: np.ndarray,
    scale: float = 1.0,
) -> np.ndarray:
    """(K+1, n) velocities (rad/s) at the waypoints: rest at both ends, see the module docstring."""
    W = np.atleast_2d(np.asarray(waypoints_rad, float))
    V = np.zeros_like(W)
    if len(W) < 3:
        return V
    mean = np.diff(W, axis=0) / np.asarray(segment_durations_s, float)[:, None]
    before, after = mean[:-1], mean[1:]
    same_way = np.sign(before) * np.sign(after) > 0
    speed = np.minimum(np.minimum(np.abs(before), np.abs(after)) * scale, velocity_max_rad_s)
    V[1:-1] = np.where(same_way, np.sign(after) * speed, 0.0)
    return V


def straight_segment_velocities(
    waypoints_rad: np.ndarray,
    segment_durations_s: np.ndarray,
    velocity_max_rad_s: np.ndarray,
    segment: int,
    scale: float = 1.0,
) -> np.ndarray:
    """(K+1, n) waypoint velocities (rad/s) that keep segment ``segment`` straight: at its two
    ends (interior waypoints only) ``scale · v̄_segment``, parallel to it, shrunk as a whole to
    99.9 % of the tightest velocity limit; the other interior waypoints as
    :func:`waypoint_velocities`."""
    W = np.atleast_2d(np.asarray(waypoints_rad, float))
    V = waypoint_velocities(W, segment_durations_s, velocity_max_rad_s, scale)
    along = (W[segment + 1] - W[segment]) / float(segment_durations_s[segment]) * scale
    along = along / max(1.0, float(np.max(np.abs(along) / (0.999 * velocity_max_rad_s))))
    for k in (segment, segment + 1):
        if 0 < k < len(W) - 1:
            V[k] = along
    return V


def nonstop_segments(
    waypoints_rad: np.ndarray,
    velocities_rad_s: np.ndarray,
    chain: Chain,
    *,
    phase_segments: tuple[int, ...] = (),
) -> list[Trajectory] | None:
    """One ruckig trajectory per segment from (W_k, V_k, 0) to (W_{k+1}, V_{k+1}, 0), or None
    when ruckig finds none. Time synchronisation, phase synchronisation for the segments in
    ``phase_segments`` (with end velocities parallel to the segment the motion stays on it)."""
    W = np.atleast_2d(np.asarray(waypoints_rad, float))
    limits = chain_limits(chain)
    try:
        return [
            segment(
                W[k],
                W[k + 1],
                v0_rad_s=velocities_rad_s[k],
                v1_rad_s=velocities_rad_s[k + 1],
                synchronization="phase" if k in phase_segments else "time",
                **limits,
            )  # fmt: skip
            for k in range(len(W) - 1)
        ]
    except SegmentError:  # e.g. a velocity a rounding error put past its limit
        return None


def _within_position_limits(trajs: list[Trajectory], chain: Chain, tol_rad: float = 1e-9) -> bool:
    for tr in trajs:
        for k, ext in enumerate(tr.position_extrema):
            if ext.min < chain.q_min_rad[k] - tol_rad or ext.max > chain.q_max_rad[k] + tol_rad:
                return False
    return True


def _timed_check(
    chain: Chain,
    trajs: list[Trajectory],
    starts_s: np.ndarray,
    durations_s: np.ndarray,
    total_s: float,
    dt_s: float,
    clearance_margin_m: float,
) -> MotionCheck:
    """The certificate of the segments played one after the other (:func:`check_timed`)."""
    at = sampled_state(trajs, starts_s, durations_s)
    return check_timed(
        chain, lambda t: at(t)[:2], total_s, dt_s=dt_s, clearance_margin_m=clearance_margin_m
    )


# a candidate ruckig could time: (duration s, its plan.json entry, V, trajs, segment durations)
_Timed = tuple[float, dict[str, Any], np.ndarray, list[Trajectory], np.ndarray]


def _timed_candidates(
    W: np.ndarray,
    rest: TrajectoryResult,
    chain: Chain,
    scales: tuple[float, ...],
    straight_scales: tuple[float, ...],
) -> tuple[list[_Timed], list[dict[str, Any]]]:
    """Every candidate of the two families (module docstring) timed by ruckig through the
    waypoints ``W``: those ruckig could time, and plan.json's record of each candidate."""
    durations_rest = np.asarray(rest.segment_durations_s)
    vmax = chain.velocity_max_rad_s
    tries: list[tuple[float, int | None, np.ndarray]] = [
        (scale, None, waypoint_velocities(W, durations_rest, vmax, scale)) for scale in scales
    ]
    tries += [
        (scale, k, straight_segment_velocities(W, durations_rest, vmax, k, scale))
        for k in range(len(W) - 1)
        for scale in straight_scales
    ]
    timed: list[_Timed] = []
    candidates: list[dict[str, Any]] = []  # plan.json's records, one per candidate
    for scale, straight, V in tries:
        trajs = nonstop_segments(
            W, V, chain, phase_segments=() if straight is None else (straight,)
        )
        entry: dict[str, Any] = {
            "scale": scale,
            "straight_segment": straight,
            "duration_s": None,
            "certified": False,
            "why": "ruckig found no segment",
        }
        candidates.append(entry)
        if trajs is None:
            continue
        durations = np.array([tr.duration for tr in trajs])
        total = float(durations.sum())
        entry.update(duration_s=total, why="not checked: a shorter candidate is certified")
        timed.append((total, entry, V, trajs, durations))
    return timed, candidates


def _first_certified(timed: list[_Timed], chain: Chain, dt_s: float, clearance_margin_m: float):
    """The shortest candidate whose timed motion is certified and stays inside the joint
    limits, ``(total, entry, V, trajs, durations, starts, check)``, or None; each checked
    candidate's entry says why it was not taken."""
    # shortest first (stable: equal durations keep the order of the tries); the first certified wins
    for total, entry, V, trajs, durations in sorted(timed, key=lambda c: c[0]):
        if not _within_position_limits(trajs, chain):
            entry["why"] = "leaves the joint limits"
            continue
        starts = np.r_[0.0, np.cumsum(durations)[:-1]]
        check = _timed_check(chain, trajs, starts, durations, total, dt_s, clearance_margin_m)
        entry["certified"] = check.success
        entry["why"] = check.message
        if check.success:
            return total, entry, V, trajs, durations, starts, check
    return None


def plan_nonstop_trajectory(
    waypoints_rad: np.ndarray,
    chain: Chain,
    *,
    dt_s: float = 0.1,
    scales: tuple[float, ...] = SCALES,
    straight_scales: tuple[float, ...] = STRAIGHT_SCALES,
    clearance_margin_m: float = 0.0,
    max_samples: int = bounds.MAX_SAMPLES,
) -> TrajectoryResult:
    """The shortest certified non-stop trajectory through ``waypoints_rad`` (see module docstring).

    Returns a :class:`~smsrs_plan.planning.timing.trajectory.TrajectoryResult` with, besides its usual
    fields, ``mode`` (``nonstop``, or ``rest-to-rest`` when no candidate was certified or there
    are no interior waypoints), ``waypoint_velocities_rad_s`` (K+1, n), ``scale`` and
    ``straight_segment`` (the winner's; None: no segment kept straight),
    ``rest_to_rest_duration_s`` (the rest-to-rest trajectory through the same waypoints),
    ``timed_check`` (the :class:`~smsrs_plan.planning.motion_check.MotionCheck` of the timed
    motion; for rest-to-rest the motion is the polyline, certified by the caller) and
    ``candidates`` (per candidate: scale, straight segment, duration, certified, why not).
    ``scales`` / ``straight_scales``: the two families' scales (module docstring).
    """
    rest = plan_trajectory(waypoints_rad, chain, dt_s=dt_s, max_samples=max_samples)
    W = rest.waypoints_rad
    if len(W) < 3:
        return rest
    timed, candidates = _timed_candidates(W, rest, chain, scales, straight_scales)
    best = _first_certified(timed, chain, dt_s, clearance_margin_m)
    if best is None:
        rest.update(candidates=candidates)
        return rest
    total, winner, V, trajs, durations, starts, check = best
    at = sampled_state(trajs, starts, durations)
    # the sample grid of plan_trajectory: period dt_s, the last sample at rest at or after the end
    t = sample_grid(total, dt_s, max_samples)
    Q, Vs, A = at(np.minimum(t, total))
    J = np.zeros_like(Q)
    J[t < total] = sampled_jerk(trajs, starts, t[t < total])
    return trajectory_result(
        mode="nonstop",
        t_s=t,
        states=(Q, Vs, A, J),
        waypoints_rad=W,
        dt_s=dt_s,
        duration_s=total,
        segment_durations_s=durations.tolist(),
        segment_start_s=starts.tolist(),
        independent_min_durations_s=[list(tr.independent_min_durations) for tr in trajs],
        rest_to_rest_duration_s=rest.duration_s,
        message=f"{total:.2f} s, non-stop through {len(W) - 2} waypoint(s) (rest to rest: "
        f"{rest.duration_s:.2f} s)",
        waypoint_velocities_rad_s=V,
        scale=float(winner["scale"]),
        straight_segment=winner["straight_segment"],
        candidates=candidates,
        timed_check=check,
    )
