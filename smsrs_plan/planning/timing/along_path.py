"""A smooth joint path timed along itself: ``q(t) = path(s(t))``, jerk-limited, without stopping.

The base attitude of the free-floating satellite depends on the geometric joint path only, not
on the timing along it (:mod:`smsrs_plan.planning.attitude.physics`). So a path ``q(s)``,
``s ∈ [0, 1]`` (a :class:`~smsrs_plan.planning.timing.joint_path.JointPath`) that ends at the wanted
attitude keeps it whatever the timing, as long as the motion follows the path exactly. Here the
timing is a profile ``s(t)`` of the path parameter alone, from rest at ``s = 0`` to rest at
``s = 1``, and the joints are ``q(t) = path(s(t))``, exactly. By the chain rule (``'`` is d/ds,
a dot d/dt)::

    q̇ = q' ṡ
    q̈ = q' s̈ + q'' ṡ²
    q⃛ = q' s⃛ + 3 q'' ṡ s̈ + q''' ṡ³

**Limits at every instant, by bounds.** ``s`` is cut into pieces ``[s_i, s_{i+1}]``. On each,
``P1_j, P2_j, P3_j`` bound ``|q'_j|, |q''_j|, |q'''_j|`` over the whole piece, certified
(:func:`path_bounds`): the path is evaluated on a fine grid, and between two grid points a
derivative ``f`` cannot exceed ``(|f_a| + |f_b|)/2 + M' h/2`` nor ``max(|f_a|, |f_b|) + M'' h²/8``
(``h`` the grid step; ``M'``, ``M''`` bound ``|f'|``, ``|f''|`` there, found the same way from the
orders above, down from the path's own ``derivative_bound`` of the highest order used: 4 for a
:class:`~smsrs_plan.planning.timing.joint_path.HarmonicPath`, a path's ``max_derivative_order`` when it
declares one, up to 5, else 3, the protocol's). A path whose ``__call__`` and
``derivative_bound`` give orders above 3 should say so with ``max_derivative_order``: with the
protocol's three orders alone, the bound of ``|q'''|`` on every piece is the path's bound over
all of ``[0, 1]``, and a path that curves more in some places than in others is timed for its
worst everywhere (measured: docs/results/moved_from_comments.md). On
a piece, ``s(t)`` is (part of) a ruckig profile of
one degree of freedom inside a box ``0 ≤ ṡ ≤ V``, ``|s̈| ≤ A``, ``|s⃛| ≤ Jₛ``: ruckig keeps its
limits at every instant, and with ``ṡ ≥ 0`` the piece's time is the time ``s`` takes from
``s_i`` to ``s_{i+1}``, so ``s`` stays in the piece. The box is chosen so that, for every
joint j::

    P1_j V                          ≤ v_j
    P1_j A  + P2_j V²               ≤ a_j
    P1_j Jₛ + 3 P2_j V A + P3_j V³  ≤ j_j

(the chain's ``velocity_max_rad_s``, ``acceleration_max_rad_s2``, ``jerk_max_rad_s3``, each times
:data:`LIMIT_FRACTION` for rounding). Each left-hand side bounds the magnitude of the chain-rule
expression above at every instant of the piece, so every joint keeps every limit at every
instant, not only at the samples. That also gives ``|q̈_j| ≤ a_j``, which
:func:`~smsrs_plan.planning.motion_check.check_timed` needs to certify the timed motion.

**Boxes** (:class:`_Windows`). At a speed level ``mu`` a piece allows the speed ``V`` at which
the terms ``P2 V²`` and ``P3 V³`` take at most the share ``mu`` of the acceleration and jerk
limits (and the velocity limit); ``A`` is then all the acceleration left, with the term
``3 P2 V A`` taking at most a share ``NU`` of the jerk left, and ``Jₛ`` the rest of the jerk. A
window of consecutive pieces takes the smallest of their speeds and the ``A``, ``Jₛ`` every one
of them allows there, so its box is valid on each. On a straight path (``q'' = q''' = 0``) the
box is the joint limits divided by ``|Δq|``: the profile of s is the time-optimal straight
motion (ruckig's phase-synchronised one when the joints share their limits).

**Methods** (:data:`METHODS`).

- ``"pieces"`` (default): ``pieces`` pieces of about equal time at the pointwise speed limit of
  the path (:func:`piece_edges`: where the path curves, the pieces are short). A backward pass
  gives per edge the largest speed ``w̄_i`` from which, passing ``s_i`` with zero acceleration,
  the motion can still stop at ``s = 1`` (cruising on, or braking in a window of pieces inside
  one of its boxes; the braking distance in closed form, :func:`_braking_start_speed`). The
  forward pass is a receding horizon: from the state ``(ṡ, s̈)`` at ``s_i``, for windows of
  1, 2, 3, 4, 8, 16, ... ≤ ``horizon`` pieces and each box of the speed levels :data:`LEVELS`
  that holds that state, one ruckig state-to-state calculation to zero acceleration at the
  window's end, with the largest end speed up to ``w̄`` that ruckig reaches (bisection); of
  these, the profile that reaches ``s_{i+1}`` soonest wins, its part up to ``s_{i+1}`` becomes
  piece i and the state there the next start. When no new window works, the profile of the step
  before goes on (its rest was feasible when it was planned), so the pass always ends at
  ``s = 1``, at rest. ruckig makes every profile; the states at the edges are where ruckig's own
  profiles cross them, so ``s(t)`` is C² with piecewise constant jerk. Its cost is a few
  hundred to a few thousand 1-DOF ruckig calculations (microseconds each).
- ``"global"``: one piece, ``[0, 1]``, one rest-to-rest ruckig profile, the shortest over a grid
  of box shares. Simple, and slow where the path curves only locally (the bounds of the curve
  hold everywhere); the fallback of ``"pieces"``.

The result is a :class:`~smsrs_plan.planning.timing.trajectory.TrajectoryResult` on the sample grid of
:mod:`~smsrs_plan.planning.timing.trajectory` (``t = k·dt``, the last sample the first at or after the
end, at rest on the goal) with ``mode = "along-path"``; see :func:`plan_along_path`. Between
two samples the joints follow the path, not the samples' cubic Hermite curve: the base attitude
integrated along the samples (:func:`~smsrs_plan.planning.attitude.physics.base_poses` with the
rates) differs from the path's by the Hermite curve's error, second order in ``dt``.

Angles in radians, times in seconds; ``s`` has no unit, so ``ṡ`` is in 1/s, ``s̈`` in 1/s², ``s⃛``
in 1/s³.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Protocol

import numpy as np
from ruckig import Trajectory

from ... import interrupts
from ...model import bounds
from ...model.chain import Chain
from ...model.result import Result as _Result
from ..motion_check import MotionCheck, check_timed
from .joint_path import HarmonicPath, JointPath
from .trajectory import (
    SegmentError,
    TrajectoryResult,
    plan_trajectory,
    sample_grid,
    segment,
    trajectory_result,
)

__all__ = [
    "LIMIT_FRACTION",
    "METHODS",
    "PathBounds",
    "path_bounds",
    "piece_edges",
    "SProfile",
    "joint_state",
    "plan_along_path",
]

LIMIT_FRACTION = 1.0 - 1e-9  # the share of each joint limit the bounds may use (rounding)
METHODS = ("pieces", "global")
PIECES = 64  # default number of pieces of s
HORIZON = 64  # default longest window of the receding horizon, in pieces
LEVELS = (0.3, 0.6, 0.9)  # the speed levels of the boxes of method "pieces" (_Windows)
NU = 0.5  # the share of the jerk left that the term 3 q'' ṡ s̈ may take (_Windows)
_HUGE = 1e9  # a box limit where no joint limit binds (a piece where the path stands still)
_GRID = 4096  # fine-grid intervals over [0, 1] for the certified derivative bounds

Cut = tuple[Trajectory, float, float]  # a ruckig trajectory of s and the part of it used (s)


class PathBounds(_Result):
    """Certified bounds of a path's derivatives on pieces of ``s`` (:func:`path_bounds`).

    - ``edges_s`` (m+1,): the pieces ``[edges_s[i], edges_s[i+1]]``
    - ``d1_rad``, ``d2_rad``, ``d3_rad`` (m, n_joints): bounds of ``|q'|``, ``|q''|``, ``|q'''|``
      over each piece (rad per unit of s, to the power of the order)
    - ``q_min_rad``, ``q_max_rad`` (n_joints,): bounds of the path's range over ``[0, 1]``
    - ``top_order``: the derivative order whose bound over ``[0, 1]`` the bounds start from
    """


def _top_order(path: JointPath) -> int:
    """The highest derivative order used: 4 for a HarmonicPath (every order has its closed form;
    the order-4 bound on the fine grid leaves a slack of about 1e-4 of the order-3 values), a
    path's own ``max_derivative_order`` when it declares one (5 at most: a quintic spline's fifth
    derivative is piecewise constant), else 3 (the protocol's)."""
    if isinstance(path, HarmonicPath):
        return 4
    return min(5, max(3, int(getattr(path, "max_derivative_order", 3))))


class _Sampled:
    """A path evaluated once on a fine grid of s (orders 0 .. N − 1, N = :func:`_top_order`),
    with the certified bound of each order on each grid interval (:func:`path_bounds`)."""

    def __init__(self, path: JointPath, s: np.ndarray) -> None:
        self.s = s
        h = np.diff(s)[:, None]
        N = _top_order(path)
        self.values = {o: path(s, o) for o in range(max(N, 4))}  # order 3 for the edges
        n = self.values[0].shape[1]
        M: dict[int, np.ndarray] = {
            N: np.broadcast_to(np.asarray(path.derivative_bound(N), float), (s.size - 1, n))
        }
        for o in range(N - 1, 0, -1):
            f = np.abs(self.values[o])
            bound = (f[:-1] + f[1:]) / 2 + M[o + 1] * h / 2
            if o + 2 in M:
                bound = np.minimum(bound, np.maximum(f[:-1], f[1:]) + M[o + 2] * h**2 / 8)
            M[o] = np.minimum(bound, np.asarray(path.derivative_bound(o), float)) * (1 + 1e-12)
        q = self.values[0]
        mid, dip = (q[:-1] + q[1:]) / 2, M[2] * h**2 / 8
        self.q_hi = np.minimum(mid + M[1] * h / 2, np.maximum(q[:-1], q[1:]) + dip).max(axis=0)
        self.q_lo = np.maximum(mid - M[1] * h / 2, np.minimum(q[:-1], q[1:]) - dip).min(axis=0)
        self.M, self.top_order = M, N

    def edges_for(self, chain: Chain, pieces: int) -> np.ndarray:
        """(pieces+1,) grid points cutting the path into pieces of about equal time at its
        pointwise speed limit (:func:`piece_edges`)."""
        v, a, j = _limits(chain)
        with np.errstate(divide="ignore", invalid="ignore"):
            rate = np.maximum.reduce(
                [
                    (np.abs(self.values[1]) / v).max(axis=1),
                    np.sqrt((np.abs(self.values[2]) / a).max(axis=1)),
                    np.cbrt((np.abs(self.values[3]) / j).max(axis=1)),
                ]
            )
        rate = rate + 0.1 * max(float(rate.mean()), 1e-12)
        cum = np.r_[0.0, np.cumsum((rate[1:] + rate[:-1]) / 2 * np.diff(self.s))]
        k = np.searchsorted(cum, np.linspace(0.0, cum[-1], int(pieces) + 1))
        k = np.unique(np.clip(k, 0, self.s.size - 1))
        k[0], k[-1] = 0, self.s.size - 1
        return self.s[np.unique(k)]

    def bounds(self, edges: np.ndarray) -> PathBounds:
        """The bounds on the pieces between ``edges`` (points of the grid)."""
        start = np.searchsorted(self.s, edges[:-1])
        if not np.array_equal(self.s[start], edges[:-1]):
            raise ValueError("the edges must lie on the grid")
        per_piece = [np.maximum.reduceat(self.M[o], start, axis=0) for o in (1, 2, 3)]
        return PathBounds(
            edges_s=np.asarray(edges, float),
            d1_rad=per_piece[0],
            d2_rad=per_piece[1],
            d3_rad=per_piece[2],
            q_min_rad=self.q_lo,
            q_max_rad=self.q_hi,
            top_order=self.top_order,
        )


def path_bounds(path: JointPath, edges_s: np.ndarray, *, grid: int = _GRID) -> PathBounds:
    """Certified bounds of ``|q'|``, ``|q''|``, ``|q'''|`` on the pieces between ``edges_s``
    (strictly increasing from 0 to 1), and of the path's range.

    The path is evaluated on a fine grid (``grid`` intervals, plus the edges), orders 0 to
    N − 1 (N: :func:`_top_order`); on each grid interval of width h the bound ``M_N`` of order N
    is the path's own ``derivative_bound(N)``, and from the top down, for ``f = q⁽ᵒ⁾`` with
    values ``f_a``, ``f_b`` at the ends, ``M_o`` is the least of ``(|f_a| + |f_b|)/2 + M_{o+1}
    h/2`` (the slope is at most ``M_{o+1}``), ``max(|f_a|, |f_b|) + M_{o+2} h²/8`` (the error
    of the linear interpolation) and ``derivative_bound(o)``, times ``1 + 1e-12`` (the path's
    values and bounds agree to rounding only). A piece's bound is the largest over its
    intervals; the range of ``q`` is bounded the same way."""
    edges = np.asarray(edges_s, float)
    if edges.ndim != 1 or edges.size < 2 or edges[0] != 0.0 or edges[-1] != 1.0:
        raise ValueError("edges_s must rise from 0 to 1")
    if np.any(np.diff(edges) <= 0):
        raise ValueError("edges_s must be strictly increasing")
    return _Sampled(path, np.union1d(np.linspace(0.0, 1.0, int(grid) + 1), edges)).bounds(edges)


def piece_edges(path: JointPath, chain: Chain, pieces: int, *, grid: int = _GRID) -> np.ndarray:
    """(at most pieces+1,) edges in ``s``, points of a grid of ``grid`` intervals, cutting the
    path into pieces of about equal time at its pointwise speed limit: the time per unit of s is
    at least ``max_j |q'_j| / v_j``, ``√(|q''_j| / a_j)`` and ``∛(|q'''_j| / j_j)`` (a tenth of the
    mean is added, so that a piece where the path barely moves still has a length)."""
    return _Sampled(path, np.linspace(0.0, 1.0, int(grid) + 1)).edges_for(chain, pieces)


def _limits(chain: Chain) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return (
        np.asarray(chain.velocity_max_rad_s, float) * LIMIT_FRACTION,
        np.asarray(chain.acceleration_max_rad_s2, float) * LIMIT_FRACTION,
        np.asarray(chain.jerk_max_rad_s3, float) * LIMIT_FRACTION,
    )


def _ratio_min(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """min over the last axis of ``num / den`` (den ≥ 0; den = 0 is no constraint)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), np.inf).min(axis=-1)


def _s_segment(s0, w0, a0, s1, w1, a1, box) -> Trajectory | None:
    """One ruckig calculation of the path parameter (:func:`~smsrs_plan.planning.timing.trajectory.
    segment`, one degree of freedom): from (s0, w0, a0) to (s1, w1, a1) inside ``box`` =
    (V, A, Jₛ): ``0 ≤ ṡ ≤ V``, ``|s̈| ≤ A``, ``|s⃛| ≤ Jₛ``; None when ruckig finds none (or only
    one that starts by braking back into the limits)."""
    V, A, Js = box
    try:
        traj = segment(
            np.array([s0], float),
            np.array([s1], float),
            velocity_max_rad_s=np.array([V], float),
            acceleration_max_rad_s2=np.array([A], float),
            jerk_max_rad_s3=np.array([Js], float),
            v0_rad_s=np.array([w0], float),
            v1_rad_s=np.array([w1], float),
            a0_rad_s2=np.array([a0], float),
            a1_rad_s2=np.array([a1], float),
            velocity_min_rad_s=np.zeros(1),
        )
    except SegmentError:
        return None
    prof = traj.profiles[0][0]
    if prof.brake.duration > 0 or prof.accel.duration > 0:
        return None
    return traj


def _phases(tr: Trajectory):
    """(start times, durations, p, v, a, j) of the phases of a 1-DOF ruckig trajectory."""
    prof = tr.profiles[0][0]
    d = np.asarray(prof.t, float)
    n = d.size
    start = np.zeros(n)
    np.cumsum(d[:-1], out=start[1:])
    return (
        start,
        d,
        np.asarray(prof.p, float)[:n],
        np.asarray(prof.v, float)[:n],
        np.asarray(prof.a, float)[:n],
        np.asarray(prof.j, float),
    )


def _poly(p, v, a, j, tau):
    """The state (s, ṡ, s̈) a time ``tau`` into a phase of constant jerk ``j`` from (p, v, a)."""
    return (
        p + tau * (v + tau * (a / 2 + tau * j / 6)),
        v + tau * (a + tau * j / 2),
        a + tau * j,
    )


def _state_of(tr: Trajectory, t: float) -> tuple[float, float, float]:
    start, d, p, v, a, j = _phases(tr)
    k = int(np.clip(np.searchsorted(start, t, side="right") - 1, 0, d.size - 1))
    s, sd, sdd = _poly(p[k], v[k], a[k], j[k], t - start[k])
    return float(s), float(sd), float(sdd)


class SProfile:
    """``s(t)``: parts of 1-DOF ruckig trajectories played one after the other.

    ``cuts`` lists ``(trajectory, t_from, t_to)``: the part of a ruckig trajectory of s between
    two of its times (a whole one is ``(tr, 0, tr.duration)``), each part starting where the
    one before ends. ``s(t)`` is evaluated from ruckig's own profile phases (constant jerk
    each): a time ``τ`` into phase k, ``s = p_k + v_k τ + a_k τ²/2 + j_k τ³/6``. After the end,
    the final state. ``segment_durations_s``, ``segment_start_s``: of the parts.
    """

    def __init__(self, cuts: list[Cut]) -> None:
        t0s: list[float] = []
        ps: list[float] = []
        vs: list[float] = []
        accs: list[float] = []
        js: list[float] = []
        durations = []
        T = 0.0
        end = (0.0, 0.0, 0.0)
        for tr, t_from, t_to in cuts:
            start, d, p, v, a, j = _phases(tr)
            for k in range(d.size):
                lo, hi = max(t_from, start[k]), min(t_to, start[k] + d[k])
                if hi <= lo:
                    continue
                pk, vk, ak = _poly(p[k], v[k], a[k], j[k], lo - start[k])
                t0s.append(T + lo - t_from)
                ps.append(pk)
                vs.append(vk)
                accs.append(ak)
                js.append(j[k])
            end = _state_of(tr, t_to)
            durations.append(t_to - t_from)
            T += t_to - t_from
        self.duration_s = T
        self.segment_durations_s = np.array(durations)
        self.segment_start_s = np.r_[0.0, np.cumsum(durations)[:-1]] if durations else np.zeros(0)
        self.end_state = end
        self._t, self._p, self._v, self._a, self._j = (
            np.array(x, float) for x in (t0s, ps, vs, accs, js)
        )

    def __call__(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(s, ṡ, s̈, s⃛) at the times ``t_s`` (at a phase switch, the phase that starts there;
        after the end, the final state with zero jerk)."""
        t = np.atleast_1d(np.asarray(t_s, float))
        if self._t.size == 0:
            z = np.zeros(t.size)
            return z + self.end_state[0], z, z.copy(), z.copy()
        k = np.clip(np.searchsorted(self._t, t, side="right") - 1, 0, self._t.size - 1)
        tau = np.maximum(t - self._t[k], 0.0)
        s, sd, sdd = _poly(self._p[k], self._v[k], self._a[k], self._j[k], tau)
        sddd = self._j[k].copy()
        after = t >= self.duration_s
        s[after], sd[after], sdd[after], sddd[after] = *self.end_state, 0.0
        return s, sd, sdd, sddd


def _global_profile(b: PathBounds, lim) -> tuple[list[Cut], list[tuple[float, float, float]]]:
    """One rest-to-rest ruckig profile over ``[0, 1]`` (one piece): of the boxes at speed
    levels ``mu`` from 0.05 to 0.99 and jerk shares ``nu`` from 0.1 to 0.9, the shortest."""
    levels = tuple(float(mu) for mu in np.r_[np.linspace(0.05, 0.95, 19), 0.98, 0.99])
    best: tuple[float, Trajectory | None, tuple[float, float, float]] = (math.inf, None, (0, 0, 0))
    for nu in (0.1, 0.25, 0.5, 0.75, 0.9):
        for box in _Windows(b, lim, levels, nu).boxes(0, 1):  # distinct boxes only
            tr = _s_segment(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, box)
            if tr is not None and tr.duration < best[0]:
                best = (tr.duration, tr, box)
    if best[1] is None:
        raise RuntimeError("ruckig finds no profile of s inside the path's bounds")
    return [(best[1], 0.0, float(best[1].duration))], [best[2]]


def _braking_start_speed(u: float, L: float, A: float, Js: float) -> float:
    """The largest speed w ≥ u from which a jerk-limited motion starting and ending with zero
    acceleration slows to u within the distance L (limits A, Jₛ): the speed change x = w − u
    takes ``2 √(x/Jₛ)`` (x ≤ A²/Jₛ) or ``x/A + A/Jₛ``, at the mean speed ``u + x/2``, so the
    distance is ``(2u + x) √(x/Jₛ)`` or ``(2u + x)(x/A + A/Jₛ)/2``, increasing in x."""
    if L <= 0:
        return u
    # (2u + y²) y = L √Jₛ with y = √x: one real root (Cardano: p = 2u ≥ 0)
    p, q = 2 * u, L * math.sqrt(Js)
    r = math.sqrt(q * q / 4 + p**3 / 27)
    x = float(np.cbrt(q / 2 + r) + np.cbrt(q / 2 - r)) ** 2
    if x > A * A / Js:  # the acceleration limit is reached: x²/A + x(2u/A + A/Jₛ) + 2uA/Jₛ = 2L
        bb, cc = 2 * u / A + A / Js, 2 * u * A / Js - 2 * L
        x = (-bb + math.sqrt(bb * bb - 4 * cc / A)) * A / 2
    return u + max(x, 0.0)


def _window_sizes(largest: int, also: int = 0) -> list[int]:
    """Window sizes (pieces) tried, largest first: 1, 2, 3, 4, then growing by about √2, up to
    ``largest``, and ``also`` (when it is between 1 and ``largest``)."""
    sizes = {1, 2, 3, 4, largest}
    k = 4.0
    while k < largest:
        sizes.add(int(round(k)))
        k *= 2
    if 1 <= also <= largest:
        sizes.add(also)
    return sorted((k for k in sizes if k <= largest), reverse=True)


class _Windows:
    """The boxes of windows of consecutive pieces. At speed level ``mu`` a piece allows the speed
    ``V`` at which the terms ``P2 V²`` and ``P3 V³`` take at most the share ``mu`` of the limits
    (and the velocity limit). The box of pieces ``i .. i+k−1`` at that level takes the smallest
    of their speeds, and ``A``, ``Jₛ`` that every piece of the window allows at it: on piece q,
    ``A_q`` is all the acceleration left but at most a share ``NU`` of the jerk left for the term
    ``3 P2 V A``, and ``Jₛ,q`` the jerk left after that term at ``A_q``. So the window's box is
    valid on each of its pieces (``A ≤ A_q`` leaves at least ``Jₛ,q``)."""

    def __init__(self, b: PathBounds, lim, levels: tuple[float, ...], nu: float) -> None:
        v, a, j = lim
        P1, P2, P3 = b.d1_rad, b.d2_rad, b.d3_rad
        self.m = P1.shape[0]
        self.levels = levels
        self.speeds, self._A, self._J = [], [], []
        for mu in levels:
            V = np.minimum.reduce(
                [
                    _ratio_min(v, P1),
                    np.sqrt(_ratio_min(mu * a, P2)),
                    np.cbrt(_ratio_min(mu * j, P3)),
                ]
            )
            V = np.minimum(V * (1 - 1e-12), _HUGE)
            Vp = V[:, None, None]  # [p, q, joint]: piece q at the speed of piece p
            rest = j - P3[None] * Vp**3
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                A = np.minimum(
                    _ratio_min(a - P2[None] * Vp**2, P1[None]),
                    _ratio_min(nu * rest, 3 * P2[None] * Vp),
                )
                A = np.minimum(A, _HUGE)
                Js = _ratio_min(rest - 3 * P2[None] * Vp * A[:, :, None], P1[None])
            self.speeds.append(V)
            self._A.append(A)
            self._J.append(np.minimum(Js, _HUGE))
        self._cache: dict = {}

    def box(self, i: int, k: int, level: int) -> tuple[float, float, float]:
        """(V, A, Jₛ) of pieces ``i .. i+k−1`` at speed level ``level`` (an index)."""
        key = (i, k, level)
        got = self._cache.get(key)
        if got is None:
            speeds = self.speeds[level][i : i + k]
            p = i + int(np.argmin(speeds))
            got = (
                float(speeds[p - i]),
                float(self._A[level][p, i : i + k].min()),
                float(self._J[level][p, i : i + k].min()),
            )
            self._cache[key] = got
        return got

    def boxes(self, i: int, k: int) -> list[tuple[float, float, float]]:
        """The distinct boxes of window (i, k) over the levels."""
        out: list[tuple[float, float, float]] = []
        for level in range(len(self.levels)):
            box = self.box(i, k, level)
            if box not in out:
                out.append(box)
        return out


def _backward_caps(edges: np.ndarray, win: _Windows, *, horizon: int) -> np.ndarray:
    """(m+1,): per edge the largest speed ``w̄_i`` from which, passing ``s_i`` with zero
    acceleration, the motion can still stop at ``s = 1``. From ``(s_i, w, 0)`` with
    ``w ≤ w̄_i``, some window of k ≤ ``horizon`` pieces, inside one of its boxes, either cruises
    at w (when ``w ≤ w̄_{i+k}``) or brakes to ``(s_{i+k}, w̄_{i+k}, 0)`` (the braking distance
    grows with the speed, :func:`_braking_start_speed`); ``w̄_i`` is the largest such w over the
    windows and boxes. ``w̄_0 = w̄_m = 0``."""
    m = win.m
    wbar = np.zeros(m + 1)
    for i in range(m - 1, 0, -1):
        best = 0.0
        for k in _window_sizes(min(horizon, m - i)):
            end, L = float(wbar[i + k]), float(edges[i + k] - edges[i])
            for Vw, Aw, Jw in win.boxes(i, k):
                if Vw <= end:
                    best = max(best, Vw)
                else:
                    w = _braking_start_speed(end, L, Aw, Jw)
                    best = max(best, min(Vw, w * (1 - 1e-9)))
        wbar[i] = best
    return wbar


def _fastest_end(state, s0: float, s1: float, top: float, box, known) -> tuple | None:
    """The ruckig profile from ``state`` = (ṡ, s̈) at ``s0`` to ``(s1, w_t, 0)`` with the largest
    ``w_t ≤ top`` found: ``top`` itself, else by bisection up from a feasible speed (``known``,
    the current speed, or a fraction of ``top``); (trajectory, w_t), or None when none is."""
    w, a = state
    tr = _s_segment(s0, w, a, s1, top, 0.0, box)
    if tr is not None:
        return tr, top
    tries = [c for c in (known, min(w, top)) if c is not None and c <= top]
    tries += [top * f for f in (0.9, 0.75, 0.5, 0.25, 0.1, 0.0)]
    for w_lo in tries:
        tr_lo = _s_segment(s0, w, a, s1, w_lo, 0.0, box)
        if tr_lo is not None:
            break
    else:
        return None
    hi = top
    while hi - w_lo > 1e-2 * top:
        mid = (w_lo + hi) / 2
        tr = _s_segment(s0, w, a, s1, mid, 0.0, box)
        if tr is not None:
            w_lo, tr_lo = mid, tr
        else:
            hi = mid
    return tr_lo, w_lo


def _in_box(state: tuple[float, float], box) -> tuple[float, float] | None:
    """The state, clipped into the box where it passes it by rounding only; None when it is
    outside, or the speed would pass V (or 0) while the jerk limit brings s̈ back to 0."""
    w, a = state
    V, A, Js = box
    if w > V * (1 + 1e-12) or abs(a) > A * (1 + 1e-12):
        return None
    if a > 0 and w + a * a / (2 * Js) > V * (1 + 1e-12):
        return None
    if a < 0 and w - a * a / (2 * Js) < -1e-12 * V:
        return None
    return min(max(w, 0.0), V), min(max(a, -A), A)


def _pieces_profile(
    edges: np.ndarray, win: _Windows, *, horizon: int
) -> tuple[list[Cut], list[tuple[float, float, float]]]:
    """The receding horizon over the pieces (module docstring): one cut per piece, and the box
    each was planned in (a box of its window, valid on the piece)."""
    m = win.m
    wbar = _backward_caps(edges, win, horizon=horizon)
    state = (0.0, 0.0)
    plan: Trajectory | None = None
    plan_box = (0.0, 0.0, 0.0)
    plan_end, plan_speed, t_from = 0, 0.0, 0.0
    cuts: list[Cut] = []
    used: list[tuple[float, float, float]] = []
    for i in range(m):
        best = None  # (time to reach s_{i+1}, −k, trajectory, end speed, box)
        for k in _window_sizes(min(horizon, m - i), plan_end - i):
            for box in win.boxes(i, k):
                start = _in_box(state, box)
                if start is None:
                    continue
                top = min(float(wbar[i + k]), box[0])
                known = plan_speed if i + k == plan_end else None
                found = _fastest_end(start, edges[i], edges[i + k], top, box, known)
                if found is None:
                    continue
                tr, w_t = found
                hit = (
                    tr.duration if k == 1 else tr.get_first_time_at_position(0, float(edges[i + 1]))
                )
                if hit is not None and (best is None or (hit, -k) < best[:2]):
                    best = (float(hit), -k, tr, w_t, box)
        if best is not None:
            plan, plan_speed, plan_box = best[2], best[3], best[4]
            plan_end, t_from = i - best[1], 0.0
        if plan is None or plan_end <= i:
            raise RuntimeError(f"no profile of s from piece {i} on")
        if plan_end == i + 1:
            t_to = float(plan.duration)
        else:
            hit = plan.get_first_time_at_position(0, float(edges[i + 1]), t_from)
            if hit is None:
                raise RuntimeError(f"the profile of s does not reach the end of piece {i}")
            t_to = float(hit)
        cuts.append((plan, t_from, t_to))
        used.append(plan_box)
        _, w1, a1 = _state_of(plan, t_to)
        state, t_from = (w1, a1), t_to
    return cuts, used


def _binding(
    b: PathBounds, lim, prof: SProfile, boxes: list, names: tuple[str, ...], n_grid: int = 32
) -> list[dict]:
    """Per piece: its range, time, box, and which joint limit the motion comes nearest (the
    largest share of its limit that the bounds allow at the profile's own states)."""
    v, a, j = lim
    out = []
    for i, (t0, T) in enumerate(zip(prof.segment_start_s, prof.segment_durations_s)):
        _, sd, sdd, sddd = prof(t0 + np.linspace(0.0, T, n_grid + 1) * (1 - 1e-12))
        sd, sdd, sddd = np.abs(sd)[:, None], np.abs(sdd)[:, None], np.abs(sddd)[:, None]
        P1, P2, P3 = b.d1_rad[i], b.d2_rad[i], b.d3_rad[i]
        share = {
            "velocity": (P1 * sd / v).max(axis=0),
            "acceleration": ((P1 * sdd + P2 * sd**2) / a).max(axis=0),
            "jerk": ((P1 * sddd + 3 * P2 * sd * sdd + P3 * sd**3) / j).max(axis=0),
        }
        kind = max(share, key=lambda key: share[key].max())
        V, A, Js = boxes[i]
        out.append(
            {
                "s_from": float(b.edges_s[i]),
                "s_to": float(b.edges_s[i + 1]),
                "start_s": float(t0),
                "duration_s": float(T),
                "speed_cap_1_s": V,
                "acceleration_cap_1_s2": A,
                "jerk_cap_1_s3": Js,
                "binding": kind,
                "binding_joint": names[int(np.argmax(share[kind]))],
                "share": {key: float(val.max()) for key, val in share.items()},
            }
        )
    return out


def plan_along_path(
    path: JointPath,
    chain: Chain,
    *,
    dt_s: float = 0.1,
    clearance_margin_m: float = 0.0,
    method: str = "pieces",
    pieces: int = PIECES,
    horizon: int = HORIZON,
    levels: tuple[float, ...] = LEVELS,
    check: bool = True,
    max_samples: int = bounds.MAX_SAMPLES,
    extra: SpeedRows | None = None,
) -> TrajectoryResult:
    """Time ``path`` (a :class:`~smsrs_plan.planning.timing.joint_path.JointPath`) along itself, from
    rest at ``path.q_start_rad`` to rest at ``path.q_goal_rad``, within the chain's per-joint
    velocity, acceleration and jerk limits at every instant (module docstring), sampled every
    ``dt_s``.

    Returns a :class:`~smsrs_plan.planning.timing.trajectory.TrajectoryResult`: ``t_s``, ``q_rad``,
    ``qd_rad_s``, ``qdd_rad_s2``, ``qddd_rad_s3`` by the chain rule at ``s(t)`` (exact, not
    differentiated; the first sample is the start and the last the goal, at rest, exactly),
    ``duration_s``, and, the path being one segment from start to goal,
    ``segment_durations_s = [duration_s]``, ``segment_start_s = [0]``, ``waypoints_rad`` (2, n):
    start and goal, ``waypoint_velocities_rad_s`` (zeros), ``independent_min_durations_s``: per
    joint its own time-optimal rest-to-rest move (ruckig), which no motion between the two
    configurations can beat. Besides:

    - ``mode``: ``"along-path"``; ``method``: the method that made the profile (``"global"``
      when ``"pieces"`` found none, which ``method_note`` then says)
    - ``rest_to_rest_duration_s``: the phase-synchronised rest-to-rest ruckig motion between the
      same end points (:func:`~smsrs_plan.planning.timing.trajectory.plan_trajectory`), i.e. along the
      straight segment, the free motion when that segment is collision-free: the reference the
      timed path is measured against (a smooth path has no interior waypoints to rest at)
    - ``s`` (N,), ``sd_1_s``, ``sdd_1_s2``, ``sddd_1_s3``: the path parameter's profile at the
      samples; ``s_profile``: the :class:`SProfile` (``s_profile(t)`` at any time)
    - ``pieces``: per piece of ``s``: ``s_from``, ``s_to``, ``start_s``, ``duration_s``, its box
      (``speed_cap_1_s``, ``acceleration_cap_1_s2``, ``jerk_cap_1_s3``) and ``binding``: the kind
      of joint limit the motion comes nearest along the piece, ``binding_joint`` whose, and
      ``share``: per kind the largest fraction of the limit the bounds allow there
    - ``path_bounds``: the :class:`PathBounds` used; ``within_joint_limits``: the path stays
      inside the chain's joint limits (certified from the same grid)
    - ``timed_check``: :func:`~smsrs_plan.planning.motion_check.check_timed` of the executed
      motion with ``clearance_margin_m`` (None when ``check=False``)
    - ``scale``, ``straight_segment``, ``candidates``: 0, None, [] (the non-stop choice of
      :mod:`~smsrs_plan.planning.timing.nonstop` has no meaning here); ``success`` (always: a timing
      that cannot be made raises) and ``message``; ``timing_s``: wall times (s), ``total``, of
      the ``timing`` (bounds, profile, samples) and of the ``timed_check``

    ``method``, ``pieces``, ``horizon``, ``levels``: how the profile is made (module docstring;
    more pieces and levels give a few percent shorter motions for a few times the cost).
    ``extra``: limits of other quantities that move with the path (:class:`SpeedRows`, e.g. the
    momentum and torque of reaction wheels that hold the base), kept as the joints' are. The result
    depends on its arguments only (no random choice). A trajectory that would need more than
    ``max_samples`` samples raises InputError (source ``--dt``).
    """
    q0, q1 = _checked_arguments(path, chain, dt_s, method, pieces, horizon, levels)
    t_start = time.perf_counter()
    lim = _limits(chain) if extra is None else _with_extra_limits(_limits(chain), extra)
    names = chain.joint_names + (extra.names if extra is not None else ())
    straight = plan_trajectory(np.vstack([q0, q1]), chain, dt_s=dt_s, max_samples=max_samples)
    b, cuts, boxes, used, note = _profile(
        path, chain, lim, method=method, pieces=int(pieces), horizon=int(horizon), levels=levels,
        extra=extra,
    )  # fmt: skip
    prof = SProfile(cuts)
    t = sample_grid(prof.duration_s, dt_s, max_samples)
    s_at = prof(t)  # s, ṡ, s̈, s⃛ at the samples
    samples = (t, s_at, joint_state(path, *s_at))
    t_timed = time.perf_counter()
    timed: MotionCheck | None = None
    if check:
        state_at = _state_at(path, prof)
        timed = check_timed(
            chain, state_at, prof.duration_s, dt_s=dt_s, clearance_margin_m=clearance_margin_m
        )
    t_end = time.perf_counter()
    timing = {"total": t_end - t_start, "timing": t_timed - t_start, "timed_check": t_end - t_timed}
    made = (b, cuts, boxes, used, note)
    return _result(path, chain, prof, samples, made, straight, timed, timing, (lim, names))


def _checked_arguments(path, chain, dt_s, method, pieces, horizon, levels):
    """The path's end points (rad), once :func:`plan_along_path`'s arguments are checked
    (ValueError naming the one that is wrong)."""
    if not dt_s > 0:
        raise ValueError(f"dt_s must be positive, not {dt_s}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, not {method!r}")
    if int(pieces) < 1 or int(horizon) < 1:
        raise ValueError("pieces and horizon must be at least 1")
    if not levels or not all(0.0 < mu < 1.0 for mu in levels):
        raise ValueError(f"levels must lie between 0 and 1, not {levels}")
    q0 = np.asarray(path.q_start_rad, float)
    q1 = np.asarray(path.q_goal_rad, float)
    if q0.shape != (chain.n_joints,) or q1.shape != (chain.n_joints,):
        raise ValueError(f"the path must have {chain.n_joints} joints")
    return q0, q1


def _profile(
    path: JointPath,
    chain: Chain,
    lim,
    *,
    method: str,
    pieces: int,
    horizon: int,
    levels,
    extra: SpeedRows | None = None,
) -> tuple[PathBounds, list[Cut], list[tuple[float, float, float]], str, str]:
    """The profile of s by ``method`` (module docstring): the path's bounds on the pieces, the
    cuts and the box of each, the method that made it (``"global"`` when ``"pieces"`` found
    none) and why it fell back. ``extra``'s rows (:class:`SpeedRows`) join the joints' bounds
    (``lim`` already holds their limits)."""
    note = ""
    boxes: list[tuple[float, float, float]] = []
    cuts: list[Cut] = []
    if not np.any(np.asarray(path.derivative_bound(1), float) > 0):  # the path does not move
        return path_bounds(path, np.array([0.0, 1.0])), cuts, boxes, method, note
    used = method
    sampled = _Sampled(path, np.linspace(0.0, 1.0, _GRID + 1))
    grid_rows = None if extra is None else extra.magnitudes(sampled.s)
    if method == "pieces":
        edges = sampled.edges_for(chain, pieces)
        b = _with_extra_bounds(sampled.bounds(edges), sampled.s, grid_rows)
        try:
            win = _Windows(b, lim, tuple(float(mu) for mu in levels), NU)
            cuts, boxes = _pieces_profile(edges, win, horizon=horizon)
        except RuntimeError as err:
            interrupts.check()  # an interrupt is not a reason to fall back
            used, note = "global", f"pieces: {err}"
    if used == "global":
        b = _with_extra_bounds(sampled.bounds(np.array([0.0, 1.0])), sampled.s, grid_rows)
        cuts, boxes = _global_profile(b, lim)
    return b, cuts, boxes, used, note


def _result(
    path: JointPath,
    chain: Chain,
    prof: SProfile,
    samples: tuple[np.ndarray, tuple, tuple],
    made: tuple[PathBounds, list[Cut], list, str, str],
    straight: TrajectoryResult,
    timed: MotionCheck | None,
    timing: dict[str, float],
    binding: tuple,
) -> TrajectoryResult:
    """The TrajectoryResult of :func:`plan_along_path`: ``samples`` the sample times, the
    profile there and the joints' (q, q̇, q̈, q⃛), ``made`` what :func:`_profile` returned,
    ``binding`` the limits and the names of the rows (the joints' and the extra rows')."""
    T = prof.duration_s
    t, (s, sd, sdd, sddd), states = samples
    b, cuts, boxes, used, note = made
    lim, names = binding
    q0, q1 = np.asarray(path.q_start_rad, float), np.asarray(path.q_goal_rad, float)
    return trajectory_result(
        mode="along-path",
        t_s=t,
        states=states,
        waypoints_rad=np.vstack([q0, q1]),
        dt_s=straight.dt_s,
        duration_s=T,
        segment_durations_s=[T],
        segment_start_s=[0.0],
        independent_min_durations_s=straight.independent_min_durations_s,
        rest_to_rest_duration_s=straight.duration_s,
        message=f"{T:.2f} s along the path, {len(cuts)} piece(s) of s ({used})"
        + (f"; {note}" if note else ""),
        timed_check=timed,
        method=used,
        method_note=note,
        s=s,
        sd_1_s=sd,
        sdd_1_s2=sdd,
        sddd_1_s3=sddd,
        s_profile=prof,
        pieces=_binding(b, lim, prof, boxes, names) if cuts else [],
        path_bounds=b,
        within_joint_limits=bool(
            np.all(b.q_min_rad >= chain.q_min_rad) and np.all(b.q_max_rad <= chain.q_max_rad)
        ),
        timing_s=timing,
    )


class SpeedRows(Protocol):
    """Quantities beyond the joints that move with the path: a value ``y(s)·ṡ`` (like a joint's
    rate) bounded by ``velocity``, and its rate ``y'(s)·ṡ² + y(s)·s̈`` (like an acceleration) by
    ``acceleration`` (each (k,), positive): the momentum and torque of reaction wheels that hold
    the base (``y = −H(q) q'``). ``magnitudes(s)`` gives ``|y|`` and ``|y'|`` (each
    (len(s), k)) at an array of s; ``names`` (k,) name the rows (in ``pieces[].binding_joint``)."""

    names: tuple[str, ...]
    velocity: np.ndarray
    acceleration: np.ndarray

    def magnitudes(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


EXTRA_MARGIN = 1.02  # extra rows are bounded by their largest value on the fine grid, times this


def _with_extra_limits(lim, extra: SpeedRows):
    v, a, j = lim
    k = len(extra.names)
    return (
        np.r_[v, np.asarray(extra.velocity, float) * LIMIT_FRACTION],
        np.r_[a, np.asarray(extra.acceleration, float) * LIMIT_FRACTION],
        np.r_[j, np.full(k, _HUGE)],  # no jerk limit
    )


def _with_extra_bounds(b: PathBounds, s: np.ndarray, rows) -> PathBounds:
    """``b`` with the extra rows' bounds appended as joints: per piece the largest of their
    magnitudes at the grid points it holds, times :data:`EXTRA_MARGIN` (sampled on the fine
    grid, not certified as the joints' are), and no third derivative."""
    if rows is None:
        return b
    Y, Yd = rows
    start = np.searchsorted(s, b.edges_s[:-1])
    per = [np.maximum.reduceat(np.maximum(X[:-1], X[1:]), start, axis=0) * EXTRA_MARGIN
           for X in (Y, Yd)]  # fmt: skip
    out = PathBounds(**b)
    out.update(
        d1_rad=np.hstack([b.d1_rad, per[0]]),
        d2_rad=np.hstack([b.d2_rad, per[1]]),
        d3_rad=np.hstack([b.d3_rad, np.zeros_like(per[0])]),
    )
    return out


def joint_state(path: JointPath, s, sd, sdd, sddd):
    """(q, q̇, q̈, q⃛), each (len(s), n_joints), at path parameters ``s`` moving at rates
    ``ṡ, s̈, s⃛`` (1/s, 1/s², 1/s³): the chain rule of the module docstring."""
    s = np.clip(np.asarray(s, float), 0.0, 1.0)
    d1, d2, d3 = path(s, 1), path(s, 2), path(s, 3)
    sd, sdd, sddd = (np.asarray(x, float)[:, None] for x in (sd, sdd, sddd))
    return (
        path(s, 0),
        d1 * sd,
        d1 * sdd + d2 * sd**2,
        d1 * sddd + 3 * d2 * sd * sdd + d3 * sd**3,
    )


def _state_at(path: JointPath, prof: SProfile) -> Callable:
    """``t_s`` → (Q, V) of the timed path, for :func:`check_timed`."""

    def at(t_s: np.ndarray):
        s, sd, _, _ = prof(np.minimum(np.atleast_1d(t_s), prof.duration_s))
        s = np.clip(s, 0.0, 1.0)
        return path(s, 0), path(s, 1) * sd[:, None]

    return at
