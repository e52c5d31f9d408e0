"""Joint trajectories with ruckig: rest to rest, phase-synchronised, jerk-limited, time-optimal.

Every segment between two waypoints is one ruckig offline calculation (``Ruckig.calculate`` into
a ``Trajectory``) from rest to rest with ``Synchronization.Phase``: all joints follow one
time profile scaled to their own displacement, so the motion in joint space is the straight
segment between the waypoints (which is what :mod:`smsrs_plan.planning.motion_check` certifies).
Through several waypoints the satellite comes to rest at each one: the open-source ruckig
computes state-to-state motions only, and resting there keeps the path exactly piecewise
straight. :func:`segment` is the one place a ruckig trajectory is made (the non-stop
trajectories of :mod:`~smsrs_plan.planning.timing.nonstop` use it too).

Angles in radians, times in seconds; per-joint limits in rad/s, rad/s², rad/s³.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypedDict

import numpy as np
from ruckig import InputParameter, Result, Ruckig, RuckigError, Synchronization, Trajectory

from ... import interrupts
from ...model import bounds
from ...model import result as _result  # not "Result": ruckig has one
from ...model.chain import Chain
from ...model.files import InputError

__all__ = [
    "TrajectoryResult",
    "SegmentError",
    "segment",
    "chain_limits",
    "Limits",
    "jerks_at",
    "sample_times",
    "sample_grid",
    "trajectory_result",
    "MODES",
    "sampled_state",
    "sampled_jerk",
    "plan_trajectory",
]


class TrajectoryResult(_result.Result):
    """A sampled joint trajectory through waypoints, made by :func:`trajectory_result`.

    - ``t_s`` (N,): sample times, seconds: ``k·dt`` for k = 0 .. ⌈duration / dt⌉, a regular
      grid (rounded to 1e-12 s so that 0.3 is 0.3); the last sample is the first at or after the
      end of the motion, where the chain is at rest on the last waypoint
    - ``q_rad``, ``qd_rad_s``, ``qdd_rad_s2``, ``qddd_rad_s3`` (N, n_joints): position, velocity,
      acceleration, jerk (ruckig's profiles are piecewise constant in jerk; at a switch the
      sample takes the phase that starts there)
    - ``duration_s``; ``segment_durations_s`` (one per segment); ``segment_start_s``
    - ``waypoints_rad`` (K, n_joints); ``dt_s``
    - ``independent_min_durations_s`` (per segment, per joint): the time-optimal duration of each
      joint alone, as ruckig reports it (the segment lasts as long as the slowest joint needs)
    - ``mode``: ``rest-to-rest`` (the chain stops at every waypoint: the path is exactly the
      piecewise straight one), ``nonstop`` (:mod:`~smsrs_plan.planning.timing.nonstop`) or
      ``along-path`` (a smooth path timed along itself,
      :mod:`~smsrs_plan.planning.timing.along_path`, which adds its own fields);
      ``waypoint_velocities_rad_s`` (K, n_joints); ``rest_to_rest_duration_s`` (the
      rest-to-rest trajectory through the same waypoints); ``scale``, ``straight_segment``,
      ``candidates`` (the non-stop choice; 0, None, [] otherwise); ``timed_check`` (the
      MotionCheck of a timed motion, non-stop or along a path; None from rest to rest, whose
      motion is the polyline the path's check certified)
    - ``success`` (always: a trajectory that cannot be made raises) and ``message``
    """


MODES = ("rest-to-rest", "nonstop", "along-path")


def sample_grid(
    duration_s: float, dt_s: float, max_samples: int = bounds.MAX_SAMPLES
) -> np.ndarray:
    """The sample times of a motion of ``duration_s`` (:func:`sample_times`); InputError
    (source ``--dt``) before any sample is made when it would need more than ``max_samples``."""
    if duration_s / dt_s + 2 > max_samples:
        raise InputError(
            "--dt",
            None,
            f"the motion lasts {duration_s:.6g} s: sampled every {dt_s:g} s "
            f"that is {duration_s / dt_s + 1:.3g} samples, more than the "
            f"maximum of {max_samples}; use a larger --dt (dt_s)",
        )
    return sample_times(duration_s, dt_s)


def trajectory_result(
    *,
    mode: str,
    t_s: np.ndarray,
    states: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    waypoints_rad: np.ndarray,
    dt_s: float,
    duration_s: float,
    segment_durations_s: list[float],
    segment_start_s: list[float],
    independent_min_durations_s: list,
    rest_to_rest_duration_s: float,
    message: str,
    waypoint_velocities_rad_s: np.ndarray | None = None,
    scale: float = 0.0,
    straight_segment: int | None = None,
    candidates: list | None = None,
    timed_check=None,
    **extra,
) -> TrajectoryResult:
    """The one constructor of a :class:`TrajectoryResult`: the samples ``states`` = (q, q̇, q̈,
    q⃛) at ``t_s`` (the grid of :func:`sample_grid`), at rest at both ends exactly (the first
    sample is the first waypoint with zero velocity and acceleration, the last the last waypoint
    with zero velocity, acceleration and jerk: the arrays are set in place), and the fields of
    the class docstring (``waypoint_velocities_rad_s`` default zeros); ``extra``: a mode's own."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, not {mode!r}")
    W = np.atleast_2d(np.asarray(waypoints_rad, float))
    Q, V, A, J = states
    Q[0], V[0], A[0] = W[0], 0.0, 0.0
    Q[-1], V[-1], A[-1], J[-1] = W[-1], 0.0, 0.0, 0.0
    return TrajectoryResult(
        t_s=t_s,
        q_rad=Q,
        qd_rad_s=V,
        qdd_rad_s2=A,
        qddd_rad_s3=J,
        duration_s=duration_s,
        segment_durations_s=segment_durations_s,
        segment_start_s=segment_start_s,
        waypoints_rad=W,
        dt_s=float(dt_s),
        independent_min_durations_s=independent_min_durations_s,
        mode=mode,
        waypoint_velocities_rad_s=(
            np.zeros_like(W) if waypoint_velocities_rad_s is None else waypoint_velocities_rad_s
        ),
        rest_to_rest_duration_s=rest_to_rest_duration_s,
        scale=scale,
        straight_segment=straight_segment,
        candidates=[] if candidates is None else candidates,
        timed_check=timed_check,
        **extra,
        success=True,
        message=message,
    )


class SegmentError(RuntimeError):
    """ruckig found no trajectory for a segment."""


_SYNCHRONIZATION = {"phase": Synchronization.Phase, "time": Synchronization.Time}


def segment(
    q0_rad: np.ndarray,
    q1_rad: np.ndarray,
    *,
    velocity_max_rad_s: np.ndarray,
    acceleration_max_rad_s2: np.ndarray,
    jerk_max_rad_s3: np.ndarray,
    v0_rad_s: np.ndarray | None = None,
    v1_rad_s: np.ndarray | None = None,
    synchronization: str = "phase",
    a0_rad_s2: np.ndarray | None = None,
    a1_rad_s2: np.ndarray | None = None,
    velocity_min_rad_s: np.ndarray | None = None,
) -> Trajectory:
    """The one ruckig segment of the project: from ``q0_rad`` with velocity ``v0_rad_s`` (None:
    at rest) to ``q1_rad`` with ``v1_rad_s``, zero acceleration at both ends, within the
    per-joint limits, ``synchronization`` ``phase`` (all joints on one time profile scaled to
    their displacement: from rest to rest, or with end velocities parallel to the segment, the
    motion stays on the straight segment) or ``time`` (all joints end together). From rest to
    rest with phase synchronisation the motion is the straight segment whatever the limits:
    where ruckig cannot put joints of different limits on one profile (it then falls back to
    time synchronisation, and the motion leaves the segment), the limits are made proportional
    to each joint's travel, the slowest joint's own, which puts them on one.
    ``a0_rad_s2``, ``a1_rad_s2``: other accelerations at the ends; ``velocity_min_rad_s``: a
    lower velocity limit other than ``−velocity_max_rad_s`` (the path parameter of
    :mod:`~smsrs_plan.planning.timing.along_path` never goes back: 0).

    Raises :class:`SegmentError` when ruckig finds no trajectory (e.g. a velocity a rounding
    error put past its limit).
    """
    q0 = np.asarray(q0_rad, float)
    rest_to_rest = all(v is None for v in (v0_rad_s, v1_rad_s, a0_rad_s2, a1_rad_s2))
    if synchronization == "phase" and rest_to_rest and velocity_min_rad_s is None:
        traj = _calculate(q0, q1_rad, velocity_max_rad_s, acceleration_max_rad_s2, jerk_max_rad_s3)
        dq = np.abs(np.asarray(q1_rad, float) - q0)
        if _on_one_profile(traj, dq):
            return traj
        # ruckig fell back to time synchronisation (joints whose limits differ do not fit one
        # profile): limits proportional to each joint's travel put every joint on the slowest
        # joint's profile, scaled, so the motion is the straight segment, time-optimal along it
        moving = dq > 0
        scale = [
            float(np.min(np.asarray(lim, float)[moving] / dq[moving]))
            for lim in (velocity_max_rad_s, acceleration_max_rad_s2, jerk_max_rad_s3)
        ]
        return _calculate(q0, q1_rad, *(np.maximum(dq * k, 1e-300) for k in scale))
    return _calculate(
        q0, q1_rad, velocity_max_rad_s, acceleration_max_rad_s2, jerk_max_rad_s3,
        v0_rad_s=v0_rad_s, v1_rad_s=v1_rad_s, a0_rad_s2=a0_rad_s2, a1_rad_s2=a1_rad_s2,
        velocity_min_rad_s=velocity_min_rad_s, synchronization=synchronization,
    )  # fmt: skip


def _on_one_profile(traj: Trajectory, dq: np.ndarray) -> bool:
    """Whether every moving joint of a rest-to-rest trajectory follows the same phase durations
    (phase synchronisation held: the motion is the straight segment)."""
    moving = np.flatnonzero(dq > 0)
    if moving.size < 2:
        return True
    t = np.array([traj.profiles[0][k].t for k in moving])
    return bool(np.ptp(t, axis=0).max() <= 1e-9 * max(traj.duration, 1e-9))


def _calculate(
    q0: np.ndarray,
    q1_rad: np.ndarray,
    velocity_max_rad_s: np.ndarray,
    acceleration_max_rad_s2: np.ndarray,
    jerk_max_rad_s3: np.ndarray,
    *,
    v0_rad_s: np.ndarray | None = None,
    v1_rad_s: np.ndarray | None = None,
    a0_rad_s2: np.ndarray | None = None,
    a1_rad_s2: np.ndarray | None = None,
    velocity_min_rad_s: np.ndarray | None = None,
    synchronization: str = "phase",
) -> Trajectory:
    n = q0.size
    zeros = [0.0] * n
    inp = InputParameter(n)
    inp.current_position = q0.tolist()
    inp.current_velocity = zeros if v0_rad_s is None else np.asarray(v0_rad_s, float).tolist()
    inp.current_acceleration = zeros if a0_rad_s2 is None else np.asarray(a0_rad_s2, float).tolist()
    inp.target_position = np.asarray(q1_rad, float).tolist()
    inp.target_velocity = zeros if v1_rad_s is None else np.asarray(v1_rad_s, float).tolist()
    inp.target_acceleration = zeros if a1_rad_s2 is None else np.asarray(a1_rad_s2, float).tolist()
    inp.max_velocity = np.asarray(velocity_max_rad_s, float).tolist()
    if velocity_min_rad_s is not None:
        inp.min_velocity = np.asarray(velocity_min_rad_s, float).tolist()
    inp.max_acceleration = np.asarray(acceleration_max_rad_s2, float).tolist()
    inp.max_jerk = np.asarray(jerk_max_rad_s3, float).tolist()
    inp.synchronization = _SYNCHRONIZATION[synchronization]
    traj = Trajectory(n)
    try:
        result = Ruckig(n).calculate(inp, traj)
    except (RuckigError, RuntimeError) as err:
        interrupts.check()  # callers fall back on a SegmentError: an interrupt must not be one
        raise SegmentError(f"ruckig could not compute the segment: {err}") from None
    if result not in (Result.Working, Result.Finished):
        raise SegmentError(f"ruckig could not compute the segment: {result}")
    if not np.isfinite(traj.duration):
        raise SegmentError(f"ruckig gave a segment of duration {traj.duration}")
    return traj


class Limits(TypedDict):
    """Per-joint limits, :func:`segment`'s keywords (rad/s, rad/s², rad/s³)."""

    velocity_max_rad_s: np.ndarray
    acceleration_max_rad_s2: np.ndarray
    jerk_max_rad_s3: np.ndarray


def chain_limits(chain: Chain) -> Limits:
    """The chain's per-joint limits as :func:`segment`'s keywords."""
    return {
        "velocity_max_rad_s": chain.velocity_max_rad_s,
        "acceleration_max_rad_s2": chain.acceleration_max_rad_s2,
        "jerk_max_rad_s3": chain.jerk_max_rad_s3,
    }


def jerks_at(traj: Trajectory, t_s: np.ndarray) -> np.ndarray:
    """The jerk (len(t_s), n_joints) of a ruckig trajectory at the times ``t_s`` (s) from its
    start: per joint the constant jerk of the profile phase that holds there (its brake phases
    first; at a switch the phase that starts there), 0 outside the motion."""
    t_s = np.atleast_1d(np.asarray(t_s, float))
    out = np.zeros((t_s.size, traj.degrees_of_freedom))
    inside = (t_s >= 0.0) & (t_s < traj.duration)
    if not inside.any():
        return out
    t_in = t_s[inside]
    for k, profile in enumerate(traj.profiles[0]):  # one section: no intermediate waypoints
        t = t_in
        col = np.zeros(t.size)
        brake = profile.brake
        in_brake = np.zeros(t.size, bool)
        if brake.duration > 0:
            in_brake = t < brake.duration
            ends = np.cumsum(brake.t)
            idx = np.minimum(np.searchsorted(ends, t[in_brake], side="right"), len(ends) - 1)
            col[in_brake] = np.asarray(brake.j)[idx]
            t = t - brake.duration
        ends = np.cumsum(profile.t)
        phase = np.searchsorted(ends, t[~in_brake], side="right")
        j = np.r_[np.asarray(profile.j, float), 0.0]  # past the last phase: 0
        col[~in_brake] = j[np.minimum(phase, len(j) - 1)]
        out[inside, k] = col
    return out


def sampled_jerk(trajs: list[Trajectory], starts_s: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """The jerk (len(t_s), n_joints) of segments played one after the other (segment k from
    ``starts_s[k]``) at the times ``t_s``; 0 after the end of the last."""
    t_s = np.asarray(t_s, float)
    J = np.zeros((t_s.size, trajs[0].degrees_of_freedom)) if trajs else np.zeros((t_s.size, 0))
    if not trajs:
        return J
    seg = np.clip(np.searchsorted(starts_s, t_s, side="right") - 1, 0, len(trajs) - 1)
    for k, tr in enumerate(trajs):
        here = seg == k
        if here.any():
            J[here] = jerks_at(tr, t_s[here] - starts_s[k])
    return J


def sample_times(duration_s: float, dt_s: float) -> np.ndarray:
    """The sample grid of a trajectory: ``k·dt_s`` for k = 0 .. ⌈duration / dt⌉ (rounded to
    1e-12 s), the last sample the first at or after the end of the motion."""
    return np.round(np.arange(int(np.ceil(duration_s / dt_s - 1e-9)) + 1) * dt_s, 12)


def sampled_state(
    trajs: list[Trajectory], starts_s: np.ndarray, durations_s: np.ndarray
) -> Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """``t_s`` array → (Q, V, A), each (len(t), n), of segments played one after the other
    (segment k from ``starts_s[k]`` for ``durations_s[k]``; a time past a segment's end gives
    its end state)."""

    def at(t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t_s = np.atleast_1d(np.asarray(t_s, float))
        n = trajs[0].degrees_of_freedom
        Q, V, A = (np.empty((t_s.size, n)) for _ in range(3))
        k_all = np.clip(np.searchsorted(starts_s, t_s, side="right") - 1, 0, len(trajs) - 1)
        for i, (ti, k) in enumerate(zip(t_s, k_all)):
            p, v, a = trajs[k].at_time(min(max(ti - starts_s[k], 0.0), durations_s[k]))
            Q[i], V[i], A[i] = p, v, a
        return Q, V, A

    return at


def plan_trajectory(
    waypoints_rad: np.ndarray,
    chain: Chain,
    *,
    dt_s: float = 0.1,
    max_samples: int = bounds.MAX_SAMPLES,
) -> TrajectoryResult:
    """Rest-to-rest ruckig segments through ``waypoints_rad`` (K, n_joints), sampled every ``dt_s``.

    The limits are the chain's per-joint velocity, acceleration and jerk limits. The samples lie
    on a regular grid of period ``dt_s``; the first sample is the first waypoint and the last
    sample the last waypoint, at rest, exactly (ruckig reaches them to rounding; the end points
    are set to the waypoints' values). When the duration is not a whole number of periods the
    last sample lies up to one period after the end of the motion, still at rest there.

    A trajectory that would need more than ``max_samples`` samples at ``dt_s`` raises InputError
    (source ``--dt``) before any sample is made.
    """
    if not dt_s > 0:
        raise ValueError(f"dt_s must be positive, not {dt_s}")
    W = np.atleast_2d(np.asarray(waypoints_rad, float))
    limits = chain_limits(chain)
    trajs = [segment(W[k], W[k + 1], **limits) for k in range(len(W) - 1)]
    durations = np.array([tr.duration for tr in trajs])
    starts = np.r_[0.0, np.cumsum(durations)[:-1]] if trajs else np.zeros(0)
    total = float(durations.sum())
    t = sample_grid(total, dt_s, max_samples)
    n = W.shape[1]
    Q, V, A, J = (np.zeros((t.size, n)) for _ in range(4))
    Q[:] = W[-1] if trajs else W[0]  # before any motion, or at rest after the end
    if trajs:
        moving = t < total
        Q[moving], V[moving], A[moving] = sampled_state(trajs, starts, durations)(t[moving])
        J[moving] = sampled_jerk(trajs, starts, t[moving])
    return trajectory_result(
        mode="rest-to-rest",
        t_s=t,
        states=(Q, V, A, J),
        waypoints_rad=W,
        dt_s=dt_s,
        duration_s=total,
        segment_durations_s=durations.tolist(),
        segment_start_s=starts.tolist(),
        independent_min_durations_s=[list(tr.independent_min_durations) for tr in trajs],
        rest_to_rest_duration_s=total,
        message=f"{total:.2f} s, rest to rest through {max(len(W) - 2, 0)} waypoint(s)",
    )
