"""Fast detours: OMPL's RRTConnect in joint space with a certified, compiled, batched motion check.

When the straight joint-space segment from start to goal collides, :func:`find_detour` asks OMPL
(the ``ompl`` package) for a path: a ``RealVectorStateSpace`` over the joint box
(``chain.q_min_rad`` .. ``chain.q_max_rad``), ``RRTConnect`` as the planner (or another OMPL
geometric planner by name), OMPL's ``PathSimplifier`` to shorten the answer. OMPL sees the satellite
through two Python callbacks, both backed by the one clearance model of
:mod:`smsrs_plan.model.kinematics` compiled to C (:mod:`smsrs_plan.model.compiled`):

- a configuration is valid when every moving module pair keeps more than ``clearance_m``
  (the clearance ``‖p_i − p_j‖ − r_i − r_j``, metres, module centres in Σ_b);
- a motion (a straight joint-space segment) is valid only when it is *certified* by
  :func:`~smsrs_plan.planning.motion_check.certify_segment`: the clearance bound of the motion
  check, bisected (all new midpoints of one level in one batched call) until every interval's
  bound exceeds ``clearance_m`` (valid) or a point fails, or an interval settled to the
  check's resolution (1e-9 m) still reaches it (not valid).

So every edge OMPL keeps is collision-free by construction. After OMPL's simplifier,
:func:`straighten_joints` puts the joints the detour does not need back on the straight
start → goal line: a random sampling planner moves every joint out and back, while the time a
jerk-limited trajectory takes is set by the joint that travels farthest and by how far the
others lag or lead it at the waypoints. The returned path is checked once more by
:func:`~smsrs_plan.planning.motion_check.check_path`. OMPL's messages are silenced,
and its random numbers are seeded from ``seed`` (``ompl.util.RNG.setSeed``). That seed is the
process's (every RNG OMPL makes draws its seed from it in turn), so one detour runs at a time
(:data:`OMPL_LOCK`): two in two threads would take each other's seeds.

Angles in radians, lengths in metres, times in seconds.
"""

from __future__ import annotations

import functools
import threading
import time
from collections.abc import Callable
from typing import ParamSpec, TypeVar

import numpy as np

from ...model.chain import Chain
from ...model.result import Result
from ..motion_check import BatchClearance, batch_clearance, certify_segment, check_path
from ..options import DETOUR_TIME_S

OMPL_LOCK = threading.Lock()  # one detour at a time in a process (module docstring)
_P = ParamSpec("_P")
_R = TypeVar("_R")


def _one_at_a_time(fun: Callable[_P, _R]) -> Callable[_P, _R]:
    @functools.wraps(fun)
    def run(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        with OMPL_LOCK:
            return fun(*args, **kwargs)

    return run


__all__ = [
    "DetourResult",
    "find_detour",
    "joint_space",
    "straighten_joints",
    "PLANNERS",
]

PLANNERS = ("RRTConnect", "BKPIECE1", "KPIECE1", "RRT", "PRM", "LBKPIECE1")


class DetourResult(Result):
    """``success``; ``waypoints_rad`` (K, n_joints) from start to goal, certified straight segments
    between them (None without success); ``check`` (MotionCheck of the whole path); ``planner``;
    ``raw_waypoints`` (the planner's own vertices before simplification); ``timing_s``
    (``plan``, ``simplify``, ``check``, ``total``); ``n_state_checks``, ``n_motion_checks``,
    ``n_configurations`` (clearance evaluations, each of all moving pairs); ``message``."""


def straighten_joints(
    clearance: BatchClearance,
    waypoints_rad: np.ndarray,
    *,
    velocity_max_rad_s: np.ndarray | None = None,
    clearance_m: float = 1e-3,
    fractions: tuple[float, ...] = (1.0, 0.5, 0.25),
    tol_s: float = 0.05,
    max_rounds: int = 200,
) -> np.ndarray:
    """Move single joints of the interior waypoints towards the straight start → goal line.

    Joint j's straight value at waypoint k is ``q_start_j + σ_k (q_goal_j − q_start_j)``, ``σ_k``
    the projection of waypoint k on the start → goal direction (clipped to [0, 1]), taken once
    from the input path. A joint's distance from its line counts in time: ``max_k |W_kj −
    straight_kj| / v_max_j`` (seconds at its top speed; ``velocity_max_rad_s`` None: 1 rad/s
    each). Greedy: joints in order of that time, the whole way first, then half, a quarter; a
    change is kept when every segment it touches stays certified (:func:`certify_segment` with
    ``clearance_m``), and the search starts again; joints within ``tol_s`` of their line are left.
    Start and goal do not move.

    Why the line and not only fewer reversals: a jerk-limited motion from rest to rest takes at
    least as long as its slowest joint needs for ``|q_goal − q_start|``, and it can keep that
    time only when, at every waypoint, each joint is as far along its own travel as the others
    are: a joint that moves monotonically but ahead of or behind the rest at a waypoint
    makes that segment wait for it. Straightened, the joints the detour does not need sit on
    the straight motion's line and :mod:`~smsrs_plan.planning.timing.nonstop` can time them on it.
    """
    W = np.array(waypoints_rad, float)
    if len(W) < 3:
        return W
    d = W[-1] - W[0]
    sigma = np.clip((W - W[0]) @ d / max(float(d @ d), 1e-300), 0.0, 1.0)
    target = W[0] + sigma[:, None] * d
    speed = (
        np.ones(W.shape[1]) if velocity_max_rad_s is None else np.asarray(velocity_max_rad_s, float)
    )
    for _ in range(max_rounds):
        off_s = (np.abs(W[1:-1] - target[1:-1]) / speed).max(axis=0)
        changed = False
        for f in fractions:
            for j in np.argsort(-off_s, kind="stable"):
                if off_s[j] < tol_s:
                    break
                trial = W.copy()
                trial[1:-1, j] += f * (target[1:-1, j] - W[1:-1, j])
                if all(
                    certify_segment(clearance, a, b, clearance_m=clearance_m)
                    for a, b in zip(trial[:-1], trial[1:])
                ):
                    W, changed = trial, True
                    break
            if changed:
                break
        if not changed:
            break
    return W


def joint_space(chain: Chain):
    """OMPL's state space of the chain's joint vector: the box of its joint limits (rad)."""
    from ompl import base as ob

    n = chain.n_joints
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for k in range(n):
        bounds.setLow(k, float(chain.q_min_rad[k]))
        bounds.setHigh(k, float(chain.q_max_rad[k]))
    space.setBounds(bounds)
    return space


@_one_at_a_time
def find_detour(
    chain: Chain,
    q_start_rad: np.ndarray,
    q_goal_rad: np.ndarray,
    *,
    clearance_m: float = 1e-3,
    planner: str = "RRTConnect",
    time_limit_s: float | None = None,
    simplify: bool = True,
    seed: int = 0,
    clearance_margin_m: float = 0.0,
) -> DetourResult:
    """A certified collision-free piecewise straight path from ``q_start_rad`` to ``q_goal_rad`` (rad).

    ``planner``: one of :data:`PLANNERS` (OMPL geometric planners); ``time_limit_s``: OMPL's
    planning time (default :data:`DETOUR_TIME_S`); ``simplify``: OMPL's ``PathSimplifier``
    (``simplifyMax``: vertex reduction and shortcuts; its edges go through the same certified
    motion check), then :func:`straighten_joints`. ``clearance_m``: the margin every edge keeps
    (m) beyond ``clearance_margin_m`` (the plan's margin, which the final check certifies); an end
    closer than that lowers it to a quarter of the end's own gap beyond the margin.
    """
    if planner not in PLANNERS:
        raise ValueError(f"planner must be one of {PLANNERS}, not {planner!r}")
    t0 = time.perf_counter()
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LogLevel.LOG_NONE)  # no log lines on stdout (they would mix with ours)
    ou.RNG.setSeed(int(seed) + 1)  # OMPL ignores 0
    clearance = batch_clearance(chain)
    evals0 = clearance.evaluations
    n = chain.n_joints
    q0, q1 = np.asarray(q_start_rad, float), np.asarray(q_goal_rad, float)
    margin = float(clearance_margin_m)
    clearance_m = _edge_clearance(clearance, q0, q1, float(clearance_m), margin)
    space = joint_space(chain)
    si = ob.SpaceInformation(space)
    counts = {"state": 0, "motion": 0}
    vector, valid, CertifiedMotion = _checkers(clearance, n, clearance_m, counts)
    si.setStateValidityChecker(valid)
    motion = CertifiedMotion(si)
    si.setMotionValidator(motion)
    si.setup()
    ss = og.SimpleSetup(si)
    start, goal = space.allocState(), space.allocState()
    for k in range(n):
        start[k], goal[k] = float(q0[k]), float(q1[k])
    ss.setStartAndGoalStates(start, goal)
    ss.setPlanner(getattr(og, planner)(si))
    limit = DETOUR_TIME_S if time_limit_s is None else float(time_limit_s)
    status = ss.solve(limit)
    t_plan = time.perf_counter() - t0
    raw = W = None
    t_simplify = 0.0
    if ss.haveExactSolutionPath():
        raw, W, t_simplify = _waypoints(
            ss, si, vector, (q0, q1), chain, clearance, clearance_m, simplify
        )
    t2 = time.perf_counter()
    check = None if W is None else check_path(chain, W, clearance_margin_m=margin)
    t_check = time.perf_counter() - t2
    timing = {
        "plan": t_plan,
        "simplify": t_simplify,
        "check": t_check,
        "total": time.perf_counter() - t0,
    }
    # drop OMPL's objects in a fixed order (the Python motion validator last)
    del ss, si, motion
    found = (W, check, raw)
    searched = (planner, limit, status, counts, clearance.evaluations - evals0)
    return _detour_result(found, searched, timing)


def _detour_result(found: tuple, searched: tuple, timing: dict[str, float]) -> DetourResult:
    """The DetourResult of what OMPL ``found`` (waypoints or None, their check, the raw path)
    and how it ``searched`` (planner, time limit s, status, validity and motion checks,
    clearance evaluations)."""
    W, check, raw = found
    planner, limit, status, counts, evaluations = searched
    common = dict(
        planner=planner,
        raw_waypoints=raw,
        timing_s=timing,
        n_state_checks=counts["state"],
        n_motion_checks=counts["motion"],
        n_configurations=evaluations,
    )
    if W is not None and check is not None and check.success:
        return DetourResult(
            success=True,
            waypoints_rad=W,
            check=check,
            **common,
            message=f"collision-free detour through {len(W) - 2} waypoint(s) found "
            f"by OMPL {planner} in {timing['total']:.3f} s",
        )
    why = (
        f"OMPL {planner} found no collision-free path in {limit:g} s (OMPL status: {status})"
        if check is None
        else f"the path OMPL {planner} found is not certified ({check.message})"
    )
    return DetourResult(success=False, waypoints_rad=None, check=check, **common, message=why)


def _edge_clearance(
    clearance: BatchClearance, q0: np.ndarray, q1: np.ndarray, clearance_m: float, margin: float
) -> float:
    """The clearance (m) every edge of the detour keeps: the margin plus ``clearance_m``, or a
    quarter of the ends' own gap beyond the margin when that is smaller."""
    gap = float(clearance(np.vstack([q0, q1])).min()) - margin
    return margin + (min(clearance_m, gap / 4) if gap > 0 else clearance_m)


def _checkers(clearance: BatchClearance, n: int, clearance_m: float, counts: dict[str, int]):
    """OMPL's state validity checker and motion validator class for the detour: a state keeps
    more than ``clearance_m``, an edge is certified by :func:`certify_segment` (``counts``: how
    many of each were asked), and the state → vector conversion they share."""
    from ompl import base as ob

    def vector(state) -> np.ndarray:
        return np.fromiter((state[k] for k in range(n)), float, n)

    def valid(state) -> bool:
        counts["state"] += 1
        return bool(clearance(vector(state)).min() > clearance_m)  # a Python bool (OMPL needs one)

    class CertifiedMotion(ob.MotionValidator):
        def checkMotion(self, a, b) -> bool:
            counts["motion"] += 1
            return bool(certify_segment(clearance, vector(a), vector(b), clearance_m=clearance_m))

    return vector, valid, CertifiedMotion


def _waypoints(ss, si, vector, ends, chain: Chain, clearance, clearance_m: float, simplify: bool):
    """The solution path of OMPL's ``ss``: its raw states, the waypoints (simplified by OMPL's
    ``PathSimplifier`` and :func:`straighten_joints` with ``simplify``; the ``ends`` (start,
    goal) as given: the planner copies them, they stay bit-exact) and the time simplifying took
    (s)."""
    from ompl import geometric as og

    def states(path) -> np.ndarray:
        return np.array([vector(path.getState(i)) for i in range(path.getStateCount())])

    path = ss.getSolutionPath()
    raw = states(path)
    t1 = time.perf_counter()
    if simplify:
        og.PathSimplifier(si).simplifyMax(path)
    W = states(path)
    W[0], W[-1] = ends
    if not simplify:
        return raw, W, 0.0
    W = straighten_joints(
        clearance, W, velocity_max_rad_s=chain.velocity_max_rad_s, clearance_m=clearance_m
    )
    return raw, W, time.perf_counter() - t1
