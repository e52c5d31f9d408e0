"""The knot NLP: a piecewise straight joint path as IPOPT variables, certified by construction.

Knots ``Q_1 .. Q_K`` (joint angles, rad) lie between ``Q_0 = q_start`` and ``Q_{K+1} = q_goal``,
which are parameters. With one more variable per joint and segment, ``W_k ≥ |Q_{k+1} − Q_k|``
(two linear rows each), the certified clearance bound of
:func:`~smsrs_plan.planning.motion_check.clearance_bound` becomes a smooth constraint: every
segment is cut into ``points`` straight pieces, and along a piece a moving pair's clearance cannot
fall below ``(c_a + c_b − L·W_k/points) / 2`` (``L``: the Lipschitz matrix, m/rad). Rows
``2·bound ≥ 2·clearance_m`` (metres of summed end clearances) then make every optimised path
collision-free with ``clearance_m`` by construction; the motion check certifies it again.

The path optimisation (:mod:`~smsrs_plan.planning.paths.pathopt`, ``points = 1``: the bound between
consecutive knots) and the base-attitude path (:func:`~smsrs_plan.planning.attitude.physics.
attitude_path`, 16 pieces per segment) are both built on :func:`knot_nlp`. Each adds its own
objective and rows and makes the ``casadi.nlpsol`` solver.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ...model.chain import Chain
from ...model.kinematics import kinematics
from ..motion_check import clearance_bound

__all__ = ["KnotNLP", "knot_nlp"]


@dataclass(frozen=True, eq=False)
class KnotNLP:
    """The pieces of a knot NLP (:func:`knot_nlp`).

    - ``x``: the variables, ``vec(Q)`` (n × K, knots as columns) then ``vec(W)`` (n × (K+1));
      ``p``: the parameter vector, ``q_start`` (n), ``q_goal`` (n), then ``extra`` entries
    - ``nodes`` (n × (K+2)): start, knots, goal; ``dQ`` (n × (K+1)): the segments
    - ``length``: ``Σ_k ‖Q_{k+1} − Q_k‖²``, the usual objective (short, evenly spread knots)
    - ``g_abs`` (rows ≥ 0): ``W − ΔQ`` and ``W + ΔQ``; ``g_clear`` (rows ≥ ``2·clearance_m``):
      twice the clearance bound of every piece and moving pair
    - ``lbx``, ``ubx``: joint limits for the knots, ``W ≥ 0``; ``lbg_abs``, ``lbg_clear``: the
      lower bounds of the two row groups (their upper bounds are +inf)
    """

    x: ca.MX
    p: ca.MX
    nodes: ca.MX
    dQ: ca.MX
    length: ca.MX
    g_abs: ca.MX
    g_clear: ca.MX
    lbx: np.ndarray
    ubx: np.ndarray
    lbg_abs: np.ndarray
    lbg_clear: np.ndarray
    n_joints: int
    n_knots: int

    def knots_of(self, x: np.ndarray) -> np.ndarray:
        """The knots (K, n_joints) of a solution vector (column-major vec of n × K is the
        row-major flattening of K × n)."""
        K, n = self.n_knots, self.n_joints
        return np.asarray(x, float).ravel()[: K * n].reshape(K, n)

    def initial_x(self, q_start: np.ndarray, knots: np.ndarray, q_goal: np.ndarray) -> np.ndarray:
        """A start vector: the given knots (K, n_joints) and ``W = |ΔQ| + 1 mrad``."""
        nodes = np.vstack([q_start, knots, q_goal])
        w0 = np.abs(np.diff(nodes, axis=0)) + 1e-3
        return np.r_[np.asarray(knots, float).ravel(), w0.ravel()]


def knot_nlp(
    chain: Chain, n_knots: int, clearance_m: float, *, points: int = 1, extra: int = 0
) -> KnotNLP:
    """The knot NLP of ``chain`` with ``n_knots`` interior knots, each segment's clearance bound
    taken over ``points`` pieces, ``extra`` parameters after ``q_start`` and ``q_goal``
    (module docstring). ``clearance_m``: the clearance every piece keeps (m)."""
    n = chain.n_joints
    kin = kinematics(chain)
    clear = kin.clearance_moving_function
    L = ca.DM(kin.lipschitz[kin.moving])
    Q = ca.MX.sym("Q", n, n_knots)
    W = ca.MX.sym("W", n, n_knots + 1)
    p = ca.MX.sym("p", 2 * n + extra)
    nodes = ca.horzcat(p[:n], Q, p[n : 2 * n])
    dQ = nodes[:, 1:] - nodes[:, :-1]
    if points == 1:  # the pieces are the segments: clearances at the nodes
        C = clear.map(n_knots + 2)(nodes)  # (pairs, knots + 2)
        g_clear = ca.vec(2 * clearance_bound(C[:, :-1], C[:, 1:], L @ W))
    else:
        s = ca.DM(np.linspace(0.0, 1.0, points + 1)).T
        rows = []
        for k in range(n_knots + 1):
            C = clear.map(points + 1)(nodes[:, k] + dQ[:, k] @ s)  # (pairs, points + 1)
            rows.append(ca.vec(2 * clearance_bound(C[:, :-1], C[:, 1:], (L @ W[:, k]) / points)))
        g_clear = ca.vertcat(*rows)
    g_abs = ca.vertcat(ca.vec(W - dQ), ca.vec(W + dQ))
    return KnotNLP(
        x=ca.vertcat(ca.vec(Q), ca.vec(W)),
        p=p,
        nodes=nodes,
        dQ=dQ,
        length=ca.sumsqr(dQ),
        g_abs=g_abs,
        g_clear=g_clear,
        lbx=np.r_[np.tile(chain.q_min_rad, n_knots), np.zeros(n * (n_knots + 1))],
        ubx=np.r_[np.tile(chain.q_max_rad, n_knots), np.full(n * (n_knots + 1), np.inf)],
        lbg_abs=np.zeros(g_abs.numel()),
        lbg_clear=np.full(g_clear.numel(), 2 * clearance_m),
        n_joints=n,
        n_knots=n_knots,
    )
