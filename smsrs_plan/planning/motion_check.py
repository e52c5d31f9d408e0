"""The certified self-collision check of a motion: one clearance bound, one result.

The clearance of a module pair (i, j) is ``‖p_i − p_j‖ − r_i − r_j`` (module centres in the base
frame, metres; < 0 means the bounding spheres overlap). Turning one joint k about its axis
(through the point o_k, the origin of its link frame) changes the distance ‖p_i − p_j‖ at a rate
of at most ``min(‖p_i − o_k‖, ‖p_j − o_k‖)`` per radian: the joint moves only the module on its
outer side, and the part of that motion along ``p_j − p_i`` is ``u·(ω × (p_i − o_k))``. Each
‖p − o_k‖ is bounded, whatever the configuration, by the length of the chain between them (the
sum of the D-H translations, ``√(a² + d²)`` per row). Only the joints on the chain between i and
j count. So with ``L`` the Lipschitz matrix (:func:`~smsrs_plan.model.kinematics.lipschitz_matrix`,
m/rad) a pair's clearance changes by at most ``L @ V · w`` over an interval of width ``w`` in
which joint k moves at most ``V_k`` per unit of the interval's parameter, and between two checked
points with clearances ``c_a``, ``c_b`` it cannot fall below :func:`clearance_bound`

    (c_a + c_b − (L @ V)·w) / 2.

Every certificate of the project is that bound, computed by one bisection (:func:`_bisect`):
from a grid of checked points, an interval closes when its bound clears the margin for every
pair (with a little slack, so the bound reported is not needlessly loose), and the intervals
that do not are halved, all new midpoints of a level in one batched call. Three kinds of motion
give ``V``:

- a piecewise straight path (:func:`check_path`; :func:`check_segment` for one segment):
  segment k is ``τ ∈ [k, k+1]`` with ``V = |Δq_k|`` (intervals never straddle a waypoint);
- a timed motion ``q(t)`` whatever its path (:func:`check_timed`), or a curved path ``q(s)``
  checked with ``s`` as its time: between two checked times ``V_k = (|q̇_k(t_a)| + |q̇_k(t_b)| +
  a_k·w)/2`` with ``a_k`` a bound of ``|q̈_k|``;
- a straight edge of OMPL's roadmap (:func:`certify_segment`): one segment, the bound only
  above the margin, answering yes or no.

With a clearance margin ``m`` "certified" means the bound is at least ``m`` over the whole motion.
The pairs that count are those the joints move relative to each other
(``kinematics(chain).counted_pairs``): a pair of neighbours keeps a fixed gap (107.18 mm on
smsrs9), checked once, and is left out of the clearance the check reports.
"""

from __future__ import annotations

import functools
import math
import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from ..model import bounds
from ..model.chain import Chain
from ..model.compiled import compile_function
from ..model.kinematics import PointCall, kinematics, pair_clearances_m, pair_index, pair_names
from ..model.result import Result

__all__ = [
    "MotionCheck",
    "clearance_bound",
    "check_segment",
    "check_path",
    "check_timed",
    "certify_segment",
    "sampled_collision",
    "BatchClearance",
    "batch_clearance",
    "bisect_bound",
]

RESOLUTION_M = 1e-9  # an interval over which no clearance can change by more than this is settled


class MotionCheck(Result):
    """Result of a motion check.

    - ``success``: the motion is certified: every moving pair keeps at least the margin (and a
      positive clearance) over the whole motion, guaranteed; ``message`` says how or why not
    - ``collision``: a checked configuration has overlapping modules (a real collision) or, for
      a timed motion, comes within the margin
    - ``min_clearance_m``: smallest clearance (m) of the moving pairs found at the checked
      configurations (the true minimum over the motion lies between
      ``clearance_lower_bound_m`` and this)
    - ``clearance_lower_bound_m``: certified lower bound of the moving pairs' clearance over the
      whole motion; ``clearance_margin_m``: the margin it had to keep
    - ``closest_pair``: the module names of the moving pair with the smallest clearance found
    - ``s_at_min``: where along the motion that was (segment index + fraction for a path, the
      time in seconds for a timed motion); ``n_checks``: configurations evaluated
    """


def clearance_bound(c_a: Any, c_b: Any, drop_m: Any) -> Any:
    """The lowest clearance (m) a pair can reach between two checked points whose clearances are
    ``c_a`` and ``c_b``, when it changes by at most ``drop_m`` over the interval (the Lipschitz
    rate ``L @ V`` times the interval's width): ``(c_a + c_b − drop_m) / 2``. Works on numbers,
    numpy arrays and CasADi expressions alike."""
    return (c_a + c_b - drop_m) / 2


def _check(
    success: bool,
    collision: bool,
    min_c: float,
    lower: float,
    closest: tuple[str, str] | list[str],
    s_min: float,
    n_checks: int,
    message: str,
    margin: float = 0.0,
) -> MotionCheck:
    return MotionCheck(
        success=bool(success),
        collision=bool(collision),
        min_clearance_m=float(min_c),
        clearance_lower_bound_m=float(lower),
        closest_pair=list(closest),
        s_at_min=float(s_min),
        n_checks=int(n_checks),
        message=message,
        clearance_margin_m=float(margin),
    )


def _verdict(lower: float, margin: float) -> bool:
    return bool(lower > 0 and lower >= margin)


def _margin_word(margin: float) -> str:
    return "the margin" if margin > 0 else "zero"


# ---- the batched clearance and the bisection ----------------------------------------------


class BatchClearance:
    """Clearances (m) of the moving pairs (``kinematics(chain).moving``) of many configurations in
    one call: the model's ``clearance_moving`` compiled to C (the CasADi VM without a compiler),
    mapped over power-of-two batches and called through its buffer (:class:`PointCall`: the
    same evaluation without converting CasADi matrices, which cost several times the
    evaluation on large chains). Neighbours keep a constant distance and are left out.
    ``lipschitz_m``: the rows of the Lipschitz matrix of those pairs (m/rad); ``evaluations``
    counts the configurations the calling thread evaluated (one object serves every thread)."""

    def __init__(self, chain: Chain) -> None:
        kin = kinematics(chain)
        fun = kin.clearance_moving_function
        self.single = compile_function(fun) or fun
        self._maps: dict[int, PointCall] = {}
        self.moving = kin.moving
        self.lipschitz_m = kin.lipschitz[kin.moving]
        self.n = chain.n_joints
        self._counts = threading.local()

    @property
    def evaluations(self) -> int:
        return int(getattr(self._counts, "n", 0))

    def __call__(self, Q_rad: np.ndarray) -> np.ndarray:
        """(N, n_joints) joint angles (rad) → (N, moving pairs) clearances (m)."""
        Q = np.atleast_2d(np.asarray(Q_rad, float))
        N = Q.shape[0]
        self._counts.n = self.evaluations + N
        size = 1 << (N - 1).bit_length()
        call = self._maps.get(size)
        if call is None:
            fn = self.single if size == 1 else self.single.map(size)
            call = self._maps.setdefault(size, PointCall(fn))  # one per size, whichever thread
        X = np.empty((size, self.n))  # row k: configuration k (CasADi's column-major n x size)
        X[:N] = Q
        X[N:] = Q[-1]
        return call(X)[0].reshape(size, -1)[:N]


@functools.lru_cache(maxsize=8)
def batch_clearance(chain: Chain) -> BatchClearance:
    """The :class:`BatchClearance` of ``chain`` (one per chain and process)."""
    return BatchClearance(chain)


class _Bisection(Result):
    """What :func:`_bisect` found: ``status`` (``certified``; ``collision``: a checked point is at
    or within the margin; ``contact``: an interval over which no pair's clearance can change by
    more than the resolution still reaches the margin, so the motion comes within the
    resolution of it; ``checks``: ``max_checks`` points checked first), ``lower`` (the smallest
    bound of the intervals that closed), ``times``/``clearances`` (every checked point),
    ``n_checks``, ``at`` (the earliest interval left open, for ``contact`` and ``checks``)."""


def _bisect(
    clear: Callable[[np.ndarray], np.ndarray],
    state_at: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray | None]],
    t: np.ndarray,
    drop: Callable[[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None], np.ndarray],
    *,
    margin: float,
    slack: Callable[[np.ndarray], np.ndarray],
    max_checks: float,
    resolution_m: float = RESOLUTION_M,
    C: np.ndarray | None = None,
    V: np.ndarray | None = None,
) -> _Bisection:
    """Certify a motion between the checked times ``t`` by halving intervals.

    ``state_at(t)`` → (positions, velocities or None) at an array of times; ``drop(t_a, t_b,
    v_a, v_b)`` → (intervals, pairs) the most each pair's clearance can change over each
    interval; an interval closes when its :func:`clearance_bound` exceeds ``margin +
    slack(ends)`` for every pair (``ends``: the smaller end clearance of each interval), or,
    once no pair's drop exceeds ``resolution_m`` (m; halving it again would raise the bound by
    at most half that), when the bound keeps the margin. How short an interval must become
    depends on how close its ends are to the margin (an end 1 µm above it, approached at a
    rate of 10 m per unit of the parameter, needs about 1e-7), so the only limit on the width
    is the floating point one. ``C``/``V``: the clearances and velocities at ``t`` when
    already known.
    """
    if C is None:
        Q, V = state_at(t)
        C = clear(Q)
    n_checks = t.size
    lower = math.inf
    ta, tb = t[:-1], t[1:]
    ca_, cb_ = C[:-1], C[1:]
    va, vb = (None, None) if V is None else (np.abs(V[:-1]), np.abs(V[1:]))
    seen_t, seen_c = [t], [C]
    status, at = ("collision" if C.min() <= margin else "certified"), (math.nan, math.nan)
    while status == "certified":
        dropped = drop(ta, tb, va, vb)
        bound = clearance_bound(ca_, cb_, dropped).min(axis=1)
        ends = np.minimum(ca_.min(axis=1), cb_.min(axis=1))
        settled = (dropped.max(axis=1) <= resolution_m) | ((tb - ta) <= 4 * np.spacing(tb))
        done = (bound - margin > slack(ends)) | (settled & (bound >= margin))
        if done.any():
            lower = min(lower, float(bound[done].min()))
        if done.all():
            break
        keep = ~done
        touching = settled & keep
        if touching.any() or n_checks >= max_checks:
            status = "contact" if touching.any() else "checks"
            first = int(np.argmin(np.where(touching if touching.any() else keep, ta, np.inf)))
            at = (float(ta[first]), float(tb[first]))
            break
        ta, tb, ca_, cb_ = ta[keep], tb[keep], ca_[keep], cb_[keep]
        tm = (ta + tb) / 2
        Qm, Vm = state_at(tm)
        cm = clear(Qm)
        n_checks += tm.size
        seen_t.append(tm)
        seen_c.append(cm)
        if cm.min() <= margin:
            status = "collision"
            break
        ta, tb = np.r_[ta, tm], np.r_[tm, tb]
        ca_, cb_ = np.vstack([ca_, cm]), np.vstack([cm, cb_])
        if va is not None and vb is not None and Vm is not None:
            vm = np.abs(Vm)
            va, vb = np.vstack([va[keep], vm]), np.vstack([vm, vb[keep]])
    return _Bisection(
        status=status, lower=lower, times=seen_t, clearances=seen_c, n_checks=n_checks, at=at
    )


def bisect_bound(
    values_at: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    t: np.ndarray,
    drop: Callable[[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None], np.ndarray],
    *,
    slack: Callable[[np.ndarray], np.ndarray],
    resolution: float,
    max_checks: float,
) -> _Bisection:
    """The bisection of :func:`_bisect` for a quantity other than a clearance (the base's room in
    its attitude band, :mod:`smsrs_plan.planning.attitude.hold`): ``values_at(t)`` gives the
    values (len(t), k) that must stay positive and the rates (len(t), m) ``drop`` bounds their
    fall with; the same bound ``(c_a + c_b − drop)/2``, slack and stopping rules, ``resolution``
    in the values' unit."""
    return _bisect(lambda X: X, values_at, t, drop, margin=0.0, slack=slack,
                   max_checks=max_checks, resolution_m=resolution)  # fmt: skip


def certify_segment(
    clearance: BatchClearance,
    q0_rad: np.ndarray,
    q1_rad: np.ndarray,
    *,
    clearance_m: float = 1e-3,
    c0: np.ndarray | None = None,
    c1: np.ndarray | None = None,
    max_checks: int = 200_000,
) -> bool:
    """True when the straight edge q0 → q1 keeps every moving pair above ``clearance_m`` (m).

    Certified, not sampled: the bisection of the module docstring with ``V = |Δq|``. ``c0``,
    ``c1``: the end clearances when already known. False also when the edge comes within
    :data:`RESOLUTION_M` of ``clearance_m`` (a contact the bisection cannot settle) or
    ``max_checks`` configurations would not settle it.
    """
    q0 = np.asarray(q0_rad, float)
    dq = np.asarray(q1_rad, float) - q0
    beta = clearance.lipschitz_m @ np.abs(dq)
    ends = None if c0 is None or c1 is None else np.vstack([c0, c1])
    run = _bisect(
        clearance,
        lambda s: (q0 + s[:, None] * dq, None),
        np.array([0.0, 1.0]),
        lambda ta, tb, va, vb: beta * (tb - ta)[:, None],
        margin=float(clearance_m),
        slack=np.zeros_like,
        max_checks=max_checks,
        C=ends,
    )
    return run.status == "certified"


def _certify(
    chain: Chain,
    state_at: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray | None]],
    t: np.ndarray,
    drop: Callable[[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None], np.ndarray],
    *,
    margin: float,
    clearance_tol_m: float,
    target_m: float,
    max_checks: float,
    where: Callable[[float], str],
    motion: str,
) -> MotionCheck:
    """The MotionCheck of a motion checked by :func:`_bisect` from the points ``t`` (resolution
    ``clearance_tol_m``): the moving pairs' smallest clearance found and their certified bound;
    the pairs no joint moves checked once for overlap. ``where(t)`` says where a point of the
    motion is, ``motion`` what the motion is (both for messages)."""
    clear = batch_clearance(chain)
    n_pairs = len(pair_index(chain)[0])
    Q, V = state_at(t)
    if clear.moving.size == 0:  # every distance is constant: the start's clearances hold throughout
        c = pair_clearances_m(chain, Q[0])
        k = int(np.argmin(c))
        ok = _verdict(float(c[k]), margin)
        return _check(
            ok, bool(c[k] <= 0), float(c[k]), float(c[k]), pair_names(chain, k), 0.0, 1,
            "every pair keeps a constant distance", margin,
        )  # fmt: skip
    fixed = np.setdiff1d(np.arange(n_pairs), clear.moving)
    if fixed.size:  # pairs no joint moves: their clearance is the same all along
        c_fixed = pair_clearances_m(chain, Q[0])[fixed]
        f = int(np.argmin(c_fixed))
        if c_fixed[f] <= 0:  # neighbours that overlap whatever the joints do
            a, b = pair_names(chain, fixed[f])
            c_f = float(c_fixed[f])
            return _check(
                False, True, c_f, c_f, (a, b), 0.0, 1,
                f"collision: {a} and {b} overlap in every configuration", margin,
            )  # fmt: skip
    run = _bisect(
        clear,
        state_at,
        t,
        drop,
        margin=margin,
        slack=lambda ends: np.maximum(clearance_tol_m, np.minimum(target_m, (ends - margin) / 2)),
        max_checks=max_checks,
        resolution_m=clearance_tol_m,
        C=clear(Q),
        V=V,
    )
    t_all, c_all = np.concatenate(run.times), np.vstack(run.clearances)
    n_checks = run.n_checks
    if run.status == "collision":  # where does it begin? 2049 samples up to the first found
        t_bad = float(t_all[c_all.min(axis=1) <= margin].min())
        t_dense = np.linspace(float(t[0]), t_bad, 2049)
        t_all = np.r_[t_all, t_dense]
        c_all = np.vstack([c_all, clear(state_at(t_dense)[0])])
        n_checks += t_dense.size
    k, p = (int(i) for i in np.unravel_index(int(np.argmin(c_all)), c_all.shape))
    closest = pair_names(chain, clear.moving[p])
    min_c, t_min = float(c_all[k, p]), float(t_all[k])
    lower = {"certified": run.lower, "collision": min(run.lower, min_c)}.get(run.status, -math.inf)
    certified = run.status == "certified" and _verdict(lower, margin)
    msg = _message(
        run, chain, clear.moving, t_all, c_all, k, p, margin=margin, lower=lower,
        certified=certified, where=where, motion=motion, resolution_m=clearance_tol_m,
    )  # fmt: skip
    collision = run.status == "collision" and min_c <= 0
    return _check(certified, collision, min_c, lower, closest, t_min, n_checks, msg, margin)


def _message(
    run: _Bisection,
    chain: Chain,
    moving: np.ndarray,
    t_all: np.ndarray,
    c_all: np.ndarray,
    k: int,
    p: int,
    *,
    margin: float,
    lower: float,
    certified: bool,
    where: Callable[[float], str],
    motion: str,
    resolution_m: float,
) -> str:
    """What :func:`_certify` says of a bisection: ``t_all``/``c_all`` every checked point,
    ``(k, p)`` the point and moving pair of the smallest clearance."""
    a, b = pair_names(chain, moving[p])
    min_c, t_min = float(c_all[k, p]), float(t_all[k])
    smallest = f"smallest clearance {min_c * 1e3:.3f} mm, {a}-{b}, {where(t_min)}"
    if run.status == "collision":
        hit = c_all.min(axis=1) <= (0.0 if min_c <= 0 else margin)
        first = int(np.flatnonzero(hit)[np.argmin(t_all[hit])])
        q = int(np.argmin(c_all[first]))
        fa, fb = pair_names(chain, moving[q])
        what = (
            "overlap"
            if min_c <= 0
            else f"come {c_all[first, q] * 1e3:.3f} mm apart, closer than the {margin * 1e3:g} "
            "mm margin,"
        )
        return (
            f"{'collision' if min_c <= 0 else 'not certified'}: {fa} and {fb} {what} first "
            f"{where(float(t_all[first]))} ({smallest})"
        )
    if certified:
        kept = f" (margin {margin * 1e3:g} mm)" if margin > 0 else ""
        return (
            f"certified collision-free: clearance >= {lower * 1e3:.3f} mm over the {motion}{kept}"
        )
    if run.status == "contact":  # an interval settled to the resolution reaches the margin
        near = np.isin(t_all, run.at)
        j = int(np.flatnonzero(near)[np.argmin(c_all[near].min(axis=1))])
        q = int(np.argmin(c_all[j]))
        ca, cb = pair_names(chain, moving[q])
        return (
            f"not certified: the {motion} comes within {resolution_m:.0e} m of "
            f"{_margin_word(margin)} {where(run.at[0])} ({ca}-{cb} at {c_all[j, q] * 1e3:.6f} "
            f"mm: a contact at {_margin_word(margin)}; {smallest})"
        )
    if run.status == "checks":
        return (
            f"not certified: {run.n_checks} configurations checked without settling the "
            f"clearance bound of the {motion} {where(run.at[0])} ({smallest})"
        )
    return f"not certified: the clearance bound of the {motion} reaches {_margin_word(margin)}"


def check_segment(
    chain: Chain, q0_rad: np.ndarray, q1_rad: np.ndarray, **options: Any
) -> MotionCheck:
    """Check the straight joint-space segment ``q0_rad`` → ``q1_rad`` (:func:`check_path`)."""
    return check_path(chain, np.vstack([q0_rad, q1_rad]), **options)


def check_path(
    chain: Chain,
    waypoints_rad: np.ndarray,
    *,
    clearance_tol_m: float = 1e-9,
    target_m: float = 1e-3,
    max_checks: int = 200_000,
    clearance_margin_m: float = 0.0,
) -> MotionCheck:
    """Certify the piecewise straight path through ``waypoints_rad`` (K, n_joints).

    Segment k is the parameter interval ``τ ∈ [k, k+1]`` (``s_at_min`` is such a τ: segment
    index + fraction), along which joint j moves ``|Δq_kj|`` per unit of τ: the bisection of the
    module docstring from the waypoints, with the slack and stopping rules of
    :func:`check_timed`. ``clearance_margin_m``: the gap (m) every moving pair must keep (0: no
    overlap).
    """
    W = bounds.check_q(waypoints_rad, chain.n_joints, "waypoints_rad", batch=True)
    margin = float(clearance_margin_m)
    K = len(W) - 1
    if K == 0:  # one configuration: its clearances are the motion's
        W = np.vstack([W, W])
        K = 1
    dW = np.diff(W, axis=0)
    beta = np.abs(dW) @ batch_clearance(chain).lipschitz_m.T  # (segments, moving pairs)

    def segment_of(tau: np.ndarray) -> np.ndarray:
        return np.minimum(np.floor(tau).astype(int), K - 1)

    def state_at(tau: np.ndarray) -> tuple[np.ndarray, None]:
        seg = segment_of(tau)
        Q = W[seg] + (tau - seg)[:, None] * dW[seg]
        Q[tau == K] = W[K]
        return Q, None

    def drop(ta: np.ndarray, tb: np.ndarray, va: Any, vb: Any) -> np.ndarray:
        return beta[segment_of(ta)] * (tb - ta)[:, None]

    def where(tau: float) -> str:
        seg = int(segment_of(np.array([tau]))[0])
        return f"on segment {seg + 1} at s = {tau - seg:.4f}"

    return _certify(
        chain, state_at, np.arange(K + 1, dtype=float), drop, margin=margin,
        clearance_tol_m=clearance_tol_m, target_m=target_m, max_checks=max_checks, where=where,
        motion="path",
    )  # fmt: skip


def check_timed(
    chain: Chain,
    state_at: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    duration_s: float,
    *,
    dt_s: float = 0.1,
    clearance_tol_m: float = 1e-9,
    target_m: float = 1e-3,
    max_checks: int = 200_000,
    clearance_margin_m: float = 0.0,
    acceleration_max_rad_s2: np.ndarray | None = None,
) -> MotionCheck:
    """Certify a timed motion ``q(t)``, ``t ∈ [0, duration_s]``, whatever its path (curved or not).

    ``state_at(t_s)`` maps an array of times (s) to ``(Q_rad, V_rad_s)``, each (len(t), n_joints):
    the motion's positions and velocities, and the motion must keep ``|q̈_k| ≤``
    ``chain.acceleration_max_rad_s2[k]`` (a ruckig trajectory does; ``acceleration_max_rad_s2``
    gives another bound, e.g. ``max |q''(s)|`` of a path ``q(s)`` checked with ``s`` as the
    "time"). Between two checked times ``t_a < t_b`` joint k's speed cannot exceed
    ``V_k = (|q̇_k(t_a)| + |q̇_k(t_b)| + a_k·Δt) / 2``, so a pair's clearance cannot fall below
    :func:`clearance_bound` ``(c(t_a) + c(t_b) − (L @ V)·Δt) / 2``. Starting from a grid of step
    ``dt_s``, intervals whose bound is not above ``clearance_tol_m`` (nor above ``target_m`` or
    half the clearance at its ends, whichever is smaller, so that the bound reported is not
    needlessly loose) are halved, all new midpoints of a level in one batched call, until every
    bound is positive (certified), a checked time collides (``collision``), an interval over
    which no pair's clearance can change by more than ``clearance_tol_m`` still reaches the
    margin (the motion comes within that of it: a contact, not certified) or ``max_checks``
    configurations were evaluated (not certified). How short an interval becomes is not
    limited otherwise: an end just above the margin (an IK goal keeps it by 1 µm) is settled
    by intervals as short as that gap requires. ``s_at_min`` is
    the time (s) of the smallest clearance found, among the pairs the joints move relative to
    each other, as :func:`check_path` reports it; pairs whose distance no joint changes are
    checked once for overlap. With ``clearance_margin_m`` every bound must exceed the margin
    (m) instead of zero, and "certified" means the motion keeps it.
    """
    amax = (
        chain.acceleration_max_rad_s2
        if acceleration_max_rad_s2 is None
        else np.asarray(acceleration_max_rad_s2, float)
    )
    T = float(duration_s)
    n_steps = max(1, int(math.ceil(T / dt_s - 1e-9)))
    L_T = batch_clearance(chain).lipschitz_m.T

    def drop(
        ta: np.ndarray, tb: np.ndarray, va: np.ndarray | None, vb: np.ndarray | None
    ) -> np.ndarray:
        assert va is not None and vb is not None  # a timed motion has its velocities
        width = tb - ta
        speed = (va + vb + amax * width[:, None]) / 2
        return (speed @ L_T) * width[:, None]

    return _certify(
        chain, state_at, np.linspace(0.0, T, n_steps + 1), drop,
        margin=float(clearance_margin_m), clearance_tol_m=clearance_tol_m, target_m=target_m,
        max_checks=max_checks, where=lambda t: f"at t = {t:.3f} s",
        motion="timed motion",
    )  # fmt: skip


def sampled_collision(
    chain: Chain, q0_rad: np.ndarray, q1_rad: np.ndarray, *, samples: int = 257
) -> MotionCheck | None:
    """A quick look for a real collision on the straight segment q0 → q1: ``samples`` evenly
    spaced configurations in one batched call. The MotionCheck of the overlap it finds (at the
    deepest sample), or None when no sample overlaps (which proves nothing: then run
    :func:`check_segment`)."""
    clear = batch_clearance(chain)
    q0 = np.asarray(q0_rad, float)
    dq = np.asarray(q1_rad, float) - q0
    s = np.linspace(0.0, 1.0, int(samples))
    if clear.moving.size == 0:  # no joint moves one module relative to another
        return None
    C = clear(q0 + s[:, None] * dq)
    k, p = np.unravel_index(int(np.argmin(C)), C.shape)
    if C[k, p] > 0:
        return None
    pair = clear.moving[p]
    closest = pair_names(chain, pair)
    return _check(
        False, True, float(C[k, p]), float(C[k, p]), closest, float(s[k]), int(samples),
        f"collision: {closest[0]} and {closest[1]} overlap on segment 1 at s = {s[k]:.4f}",
    )  # fmt: skip
