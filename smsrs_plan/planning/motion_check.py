"""Certified self-collision check of a motion along straight joint-space segments.

Conservative advancement. The clearance of a module pair (i, j) is ``‖p_i − p_j‖ − r_i − r_j``
(module centres in the base frame, metres; < 0 means the bounding spheres overlap). Turning one
joint k about its axis (through the point o_k, the origin of its link frame) changes the distance
‖p_i − p_j‖ at a rate of at most ``min(‖p_i − o_k‖, ‖p_j − o_k‖)`` per radian: the joint moves
only the module on its outer side, and the part of that motion along ``p_j − p_i`` is
``u·(ω × (p_i − o_k))``. Each ‖p − o_k‖ is bounded, whatever the configuration, by the length of
the chain between them (the sum of the D-H translations, ``√(a² + d²)`` per row). Only the joints
on the chain between i and j count: the others move both modules rigidly or neither. So along a
segment ``q(s) = q0 + s·Δq``, ``s ∈ [0, 1]``, each pair clearance is Lipschitz in s with constant
``β_ij = Σ_k L_k,ij · |Δq_k|`` (metres), and from a checked s the pair is clear for a step of
``c_ij(s) / β_ij``. The check advances by the smallest such step over the pairs, so between two
checked configurations no pair can touch: "certified" is a guarantee, not a sampling result.

With a clearance margin ``m`` the step is ``(c_ij(s) − m) / β_ij`` and "certified" means every
pair keeps at least ``m`` over the whole motion. The pairs that count are those the joints move
relative to each other (``kinematics(chain).moving``): a pair of neighbours keeps a fixed gap
(107.18 mm on smsrs9), checked once, and is left out of the clearance the check reports.
"""

from __future__ import annotations

import math

import numpy as np
from ..model.result import Result

from ..model.chain import Chain
from ..model.kinematics import kinematics, lipschitz_matrix, pair_clearances_m, pair_index

__all__ = ["MotionCheck", "check_segment", "check_path"]


class MotionCheck(Result):
    """Result of a motion check.

    - ``certified``: every pair keeps a positive clearance over the whole motion (guaranteed)
    - ``collision``: a checked configuration has overlapping modules (a real collision)
    - ``min_clearance_m``: smallest clearance (m) of the moving pairs found at the checked
      configurations (the true minimum over the motion lies between
      ``clearance_lower_bound_m`` and this)
    - ``clearance_lower_bound_m``: certified lower bound of the moving pairs' clearance over the
      whole motion; ``clearance_margin_m``: the margin it had to keep
    - ``worst_pair``: the module names of the moving pair with the smallest clearance found
    - ``s_at_min``: where along the motion (segment index + fraction) that was; ``n_checks``
    - ``message``
    """


def check_segment(chain: Chain, q0_rad: np.ndarray, q1_rad: np.ndarray, **options) -> MotionCheck:
    """Check the straight joint-space segment from ``q0_rad`` to ``q1_rad`` (see :func:`check_path`)."""
    return check_path(chain, np.vstack([q0_rad, q1_rad]), **options)


def check_path(chain: Chain, waypoints_rad: np.ndarray, *, clearance_tol_m: float = 1e-9,
               max_checks: int = 20_000, clearance_margin_m: float = 0.0) -> MotionCheck:
    """Check the piecewise straight path through ``waypoints_rad`` (K, n_joints), segment by segment.

    ``clearance_margin_m``: the gap (m) every moving pair must keep (0: no overlap). The
    advancement stops, not certified, where the clearance comes within ``clearance_tol_m``
    (metres) of the margin (steps shrink with the distance to it, so it would be approached
    forever) or after ``max_checks`` configurations. There the rest of the segment is sampled
    to tell a real collision (``collision`` true) from a near miss.
    """
    W = np.atleast_2d(np.asarray(waypoints_rad, float))
    margin = float(clearance_margin_m)
    moving_pairs = kinematics(chain).moving
    rows = moving_pairs if moving_pairs.size else np.arange(len(pair_index(chain)[0]))
    L = lipschitz_matrix(chain)[rows]
    names = chain.module_names
    pi, pj, _ = (a[rows] for a in pair_index(chain))
    n_checks = 0
    min_c, s_min, worst = math.inf, 0.0, (names[pi[0]], names[pj[0]])
    lower = math.inf
    c_all = pair_clearances_m(chain, W[0])
    fixed = np.setdiff1d(np.arange(c_all.size), rows)
    if fixed.size and c_all[fixed].min() <= 0:  # neighbours that overlap whatever the joints do
        k = int(fixed[np.argmin(c_all[fixed])])
        all_i, all_j, _ = pair_index(chain)
        a, b = names[all_i[k]], names[all_j[k]]
        return _result(False, True, float(c_all[k]), float(c_all[k]), (a, b), 0.0, 1,
                       f"collision: {a} and {b} overlap in every configuration", margin)
    c = c_all[rows]
    n_checks += 1

    def clear(q):
        return pair_clearances_m(chain, q)[rows]

    def note(c_now, s_now):
        nonlocal min_c, s_min, worst
        k = int(np.argmin(c_now))
        if c_now[k] < min_c:
            min_c, s_min, worst = float(c_now[k]), s_now, (names[pi[k]], names[pj[k]])

    note(c, 0.0)
    for seg in range(max(len(W) - 1, 1)):
        if len(W) == 1:
            lower = min(lower, float(c.min()))
            break
        q0, dq = W[seg], W[seg + 1] - W[seg]
        beta = L @ np.abs(dq)
        moving = beta > 0
        s = 0.0
        while True:
            if c.min() <= 0:
                return _result(False, True, min_c, min(lower, float(c.min())), worst, s_min, n_checks,
                               f"collision: {worst[0]} and {worst[1]} overlap on segment {seg + 1} "
                               f"at s = {s:.4f}", margin)
            if c.min() < margin:
                return _result(False, False, min_c, min(lower, float(c.min())), worst, s_min,
                               n_checks, f"not certified: {worst[0]} and {worst[1]} come "
                               f"{min_c * 1e3:.3f} mm apart on segment {seg + 1}, closer than the "
                               f"{margin * 1e3:g} mm margin", margin)
            if s >= 1.0:
                break
            if c.min() - margin < clearance_tol_m or n_checks >= max_checks:
                return _stuck(chain, W, seg, s, c, min_c, worst, s_min, n_checks, rows, margin)
            step = (min(1.0 - s, float(np.min((c[moving] - margin) / beta[moving])))
                    if moving.any() else 1.0 - s)
            s_next = 1.0 if step >= 1.0 - s else s + step
            c_next = clear(W[seg + 1] if s_next == 1.0 else q0 + s_next * dq)
            n_checks += 1
            # both ends of the step bound the pair clearance inside it
            lower = min(lower, float(np.min((c + c_next - beta * (s_next - s)) / 2)))
            note(c_next, seg + s_next)
            c, s = c_next, s_next
    certified = lower > 0 and lower >= margin
    kept = f" (margin {margin * 1e3:g} mm)" if margin > 0 else ""
    msg = (f"certified collision-free: clearance >= {lower * 1e3:.3f} mm over the motion{kept}"
           if certified else f"not certified: the clearance bound reaches "
                             f"{'the margin' if margin > 0 else 'zero'}")
    return _result(certified, False, min_c, lower, worst, s_min, n_checks, msg, margin)


def _stuck(chain, W, seg, s, c, min_c, worst, s_min, n_checks, rows, margin) -> MotionCheck:
    """The advancement cannot go on: sample the rest of the segment to see whether it collides."""
    q0, dq = W[seg], W[seg + 1] - W[seg]
    s_grid = np.linspace(s, 1.0, 2001)[1:]
    C = pair_clearances_m(chain, q0 + s_grid[:, None] * dq)[:, rows]
    k = int(np.argmin(C.min(axis=1)))
    if C[k].min() <= 0:
        pair = _worst(chain, C[k], rows)
        return _result(False, True, float(C[k].min()), float(C[k].min()), pair, seg + float(s_grid[k]),
                       n_checks + C.shape[0], f"collision: {pair[0]} and {pair[1]} overlap on segment "
                                              f"{seg + 1} at s = {s_grid[k]:.4f}", margin)
    if C[k].min() < min_c:
        min_c, worst, s_min = float(C[k].min()), _worst(chain, C[k], rows), seg + float(s_grid[k])
    return _result(False, False, min_c, -math.inf, worst, s_min, n_checks,
                   f"not certified: clearance {c.min():.3g} m at s = {s:.4g} of segment {seg + 1} is "
                   f"too close to {'the margin' if margin > 0 else 'zero'} for the step bound", margin)


def _worst(chain: Chain, c: np.ndarray, rows: np.ndarray) -> list[str]:
    pi, pj, _ = pair_index(chain)
    k = int(rows[np.argmin(c)])
    return [chain.module_names[pi[k]], chain.module_names[pj[k]]]


def _result(certified, collision, min_c, lower, worst, s_min, n_checks, message,
            margin=0.0) -> MotionCheck:
    return MotionCheck(certified=bool(certified), collision=bool(collision), min_clearance_m=float(min_c),
                       clearance_lower_bound_m=float(lower), worst_pair=list(worst),
                       s_at_min=float(s_min), n_checks=int(n_checks), message=message,
                       clearance_margin_m=float(margin))
