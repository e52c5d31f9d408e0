"""The one symbolic model of a chain: every function of the joint vector is built from it.

``kinematics(chain)`` builds, once per chain, the CasADi symbol of the joint angles ``q`` (rad)
and from it the pose of every module in the base frame Σ_b (modified D-H rows, Eq. 3), the
module centres, the squared distance of every module pair, and the topology the solvers need:
which joints lie between two modules, which pairs the joints can move relative to each other,
and the per-joint bound on how fast a pair's clearance can change (the Lipschitz matrix of the
certified motion check). The fitness (:mod:`smsrs_plan.model.fitness`), the IPOPT problems
(:mod:`smsrs_plan.ik`), the motion check and the path optimisation (:mod:`smsrs_plan.planning`)
all take their pieces from here; nothing else calls ``ca.SX.sym`` on the joint vector.

All poses are in the base module's frame Σ_b; the satellite floats free, so nothing here knows
the inertial pose of the base. Angles are radians, lengths metres.
"""

from __future__ import annotations

import functools
import math
import threading
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .bounds import check_q
from .chain import SIDES, Chain, Row, dh_transform

__all__ = [
    "Kinematics",
    "kinematics",
    "module_pairs",
    "module_poses",
    "pair_clearances_m",
    "pair_index",
    "pair_names",
    "lipschitz_matrix",
    "joints_between",
    "PointCall",
]


class PointCall:
    """A CasADi function of one point called through its buffer: numpy in, numpy out, no DM
    conversion; the values are those of ``Function.__call__`` (it is the same evaluation), at a
    fraction of its cost (why: docs/design.md §5b).

    ``call(*args)`` copies the arguments (flattened, float) into the buffer, runs the function
    and returns a copy of every output, flattened column-major (CasADi's order). The function's
    inputs and outputs must be dense. A lock keeps concurrent calls from sharing the buffer.
    """

    def __init__(self, fun: ca.Function):
        for i in range(fun.n_out()):
            if not fun.sparsity_out(i).is_dense():
                raise ValueError(f"{fun.name()}: output {i} is not dense")
        for i in range(fun.n_in()):
            if not fun.sparsity_in(i).is_dense():
                raise ValueError(f"{fun.name()}: input {i} is not dense")
        self.fun = fun
        self.args = [np.zeros(fun.nnz_in(i)) for i in range(fun.n_in())]
        self.outs = [np.zeros(fun.nnz_out(i)) for i in range(fun.n_out())]
        self.buffer, self.run = fun.buffer()
        # ndarray.data is memoryview(array) (numpy's stubs give ndarray the buffer protocol only from
        # Python 3.12); casadi.pyi asks set_arg/set_res for a size in bytes too, which the runtime
        # reads from the memoryview (casadi's docstring: set_arg(0, memoryview(a))): call-arg ignored
        for i, a in enumerate(self.args):
            self.buffer.set_arg(i, a.data)  # type: ignore[call-arg]
        for i, o in enumerate(self.outs):
            self.buffer.set_res(i, o.data)  # type: ignore[call-arg]
        self.lock = threading.Lock()

    def __call__(self, *args) -> list[np.ndarray]:
        with self.lock:
            for buf, a in zip(self.args, args, strict=True):
                buf[:] = np.ravel(a)
            self.run()
            return [o.copy() for o in self.outs]


def module_pairs(chain: Chain) -> list[tuple[int, int]]:
    """Every unordered pair of modules (indices into ``chain.modules``), as the collision model checks."""
    n = len(chain.modules)
    return [(i, j) for i in range(n) for j in range(i + 1, n)]


def _fixed_transform(row: Row) -> ca.DM:
    return ca.DM(dh_transform(row.alpha_rad, row.a_m, 0.0, row.d_m, row.theta_offset_rad))


def _module_frames(chain: Chain, q: ca.SX) -> list[ca.SX]:
    """4x4 symbolic pose of every module in the base frame, in ``chain.modules`` order."""
    frames = {"base": [ca.SX.eye(4)]}
    for side in SIDES:
        T = ca.SX.eye(4)
        link_frames = [T]
        for row, k in chain.row_walk(side):
            if k is None:
                T = T @ _fixed_transform(row)
            else:
                T = T @ dh_transform(row.alpha_rad, row.a_m, q[k], row.d_m, row.theta_offset_rad)
            link_frames.append(T)
        frames[side] = link_frames
    return [frames[m.side][m.link] for m in chain.modules]


def _module_joints(chain: Chain, module: int) -> set[int]:
    """Joint indices (joint-vector order) between the base and a module."""
    m = chain.modules[module]
    return set(chain.side_joints(m.side, m.link))


def joints_between(chain: Chain, i: int, j: int) -> np.ndarray:
    """The joints on the chain between modules i and j (they alone move j relative to i)."""
    return np.array(sorted(_module_joints(chain, i) ^ _module_joints(chain, j)), dtype=int)


def _arc_lengths(rows) -> np.ndarray:
    """Chain length from the base to each link frame origin of one side (index 0: the base)."""
    return np.r_[0.0, np.cumsum([math.hypot(r.a_m, r.d_m) for r in rows])]


@functools.lru_cache(maxsize=32)
def lipschitz_matrix(chain: Chain) -> np.ndarray:
    """``L`` (pairs, n_joints), metres per radian: ``|d clearance_ij / d q_k| ≤ L[ij, k]`` anywhere.

    Turning joint k about its axis (through the origin o_k of its link frame) changes the
    distance of modules i and j at a rate of at most ``min(‖p_i − o_k‖, ‖p_j − o_k‖)`` per
    radian when k lies between them on the chain (else it moves both or neither), and each
    ``‖p − o_k‖`` is bounded, in every configuration, by the chain length between the two points
    (``√(a² + d²)`` per row). Pairs in :func:`module_pairs` order. ``β_ij = L @ |Δq|`` bounds the
    change of a pair's clearance along a straight joint-space step Δq. A row of zeros is a pair
    whose distance no joint can change (neighbours: every joint axis between them passes through
    one of the two centres).
    """
    arcs = {side: _arc_lengths(chain.rows(side)) for side in SIDES}
    joints = [  # (side, row index 1.., arc of its axis point), in joint-vector order
        (side, k, arcs[side][k])
        for side in SIDES
        for k, (_, joint) in enumerate(chain.row_walk(side), start=1)
        if joint is not None
    ]

    def place(m):
        side = "a" if m.side == "base" else m.side
        return side, m.link, arcs[side][m.link]

    def path(side1, x1, side2, x2):  # chain length between two points (the base is arc 0)
        return abs(x1 - x2) if side1 == side2 else x1 + x2

    pairs = module_pairs(chain)
    L = np.zeros((len(pairs), len(joints)))
    for p, (i, j) in enumerate(pairs):
        si, li, xi = place(chain.modules[i])
        sj, lj, xj = place(chain.modules[j])
        for k, (sk, rk, xk) in enumerate(joints):
            moves_i = sk == si and rk <= li
            moves_j = sk == sj and rk <= lj
            if moves_i != moves_j:  # on the chain between them: moves one relative to the other
                L[p, k] = min(path(sk, xk, si, xi), path(sk, xk, sj, xj))
    return L


@dataclass(frozen=True, eq=False)
class Kinematics:
    """The symbolic chain, built once per chain (:func:`kinematics`), shared by every solver.

    - ``q``: the joint angles (rad), an ``n_joints`` CasADi SX symbol
    - ``frames``: 4x4 SX pose of each module in Σ_b (``chain.modules`` order)
    - ``module_pairs``: every unordered module pair; ``sq_distance``: their squared centre
      distances (SX, m²); ``min_distance_m``: ``r_i + r_j`` per pair (m)
    - ``lipschitz``: :func:`lipschitz_matrix`; ``moving``: indices of the pairs whose distance
      the joints can change (a nonzero row of it): the only pairs a constraint needs;
      :attr:`counted_pairs`: the pairs a check or a report counts
    """

    chain: Chain
    q: ca.SX
    frames: tuple
    module_pairs: tuple[tuple[int, int], ...]
    sq_distance: ca.SX
    min_distance_m: np.ndarray
    lipschitz: np.ndarray
    moving: np.ndarray

    def relative_pose(self, i: int, j: int) -> tuple[ca.SX, ca.SX]:
        """(R, p) of module j seen from module i: rotation and position (m) in i's frame."""
        Ti, Tj = self.frames[i], self.frames[j]
        Ri = Ti[:3, :3]
        return Ri.T @ Tj[:3, :3], Ri.T @ (Tj[:3, 3] - Ti[:3, 3])

    def joints_between(self, i: int, j: int) -> np.ndarray:
        """See :func:`joints_between`."""
        return joints_between(self.chain, i, j)

    @functools.cached_property
    def counted_pairs(self) -> np.ndarray:
        """The pairs that count (indices, :attr:`module_pairs` order): those whose clearance a
        check, a margin and a report are about. The :attr:`moving` pairs (neighbours keep a
        fixed gap, which says nothing of a motion), or every pair of a chain in which none
        moves."""
        return self.moving if self.moving.size else np.arange(len(self.module_pairs))

    @functools.cached_property
    def clearance_moving(self) -> ca.SX:
        """Clearance ``‖p_i − p_j‖ − r_i − r_j`` (SX, m) of the :attr:`moving` pairs, in order."""
        radii = [m.radius_m for m in self.chain.modules]
        pairs = self.module_pairs
        return ca.vertcat(
            *[
                ca.norm_2(self.frames[pairs[p][0]][:3, 3] - self.frames[pairs[p][1]][:3, 3])
                - radii[pairs[p][0]]
                - radii[pairs[p][1]]
                for p in self.moving
            ]
        )

    @functools.cached_property
    def clearance_moving_function(self) -> ca.Function:
        """``q_rad`` → :attr:`clearance_moving` (m): the clearances every path constraint and
        the batched motion check evaluate."""
        return ca.Function("clearance_moving", [self.q], [self.clearance_moving])

    @functools.cached_property
    def poses_function(self) -> ca.Function:
        """``q_rad`` → the 4 x (4·n_modules) row of module poses in Σ_b."""
        return ca.Function(
            "module_poses", [self.q], [ca.densify(ca.horzcat(*self.frames))], ["q_rad"], ["T_base"]
        )

    @functools.cached_property
    def centres_function(self) -> ca.Function:
        """``q_rad`` → 3 x n_modules module centres in Σ_b (m)."""
        return ca.Function("centres", [self.q], [ca.horzcat(*[T[:3, 3] for T in self.frames])])

    @functools.cached_property
    def sq_distance_function(self) -> ca.Function:
        return ca.Function("sq_distance", [self.q], [ca.densify(self.sq_distance)])

    @functools.cached_property
    def poses_call(self) -> PointCall:
        """:attr:`poses_function` through its buffer (:class:`PointCall`)."""
        return PointCall(self.poses_function)

    @functools.cached_property
    def sq_distance_call(self) -> PointCall:
        """:attr:`sq_distance_function` through its buffer (:class:`PointCall`)."""
        return PointCall(self.sq_distance_function)


@functools.lru_cache(maxsize=32)
def kinematics(chain: Chain) -> Kinematics:
    """The symbolic model of ``chain`` (cached: one construction per chain per process)."""
    q = ca.SX.sym("q", chain.n_joints)
    frames = _module_frames(chain, q)
    pairs = tuple(module_pairs(chain))
    d2 = ca.vertcat(*[ca.sumsqr(frames[i][:3, 3] - frames[j][:3, 3]) for i, j in pairs])
    radii = np.array([m.radius_m for m in chain.modules])
    min_d = np.array([radii[i] + radii[j] for i, j in pairs])
    L = lipschitz_matrix(chain)
    moving = np.flatnonzero(L.sum(axis=1) > 0)
    return Kinematics(chain, q, tuple(frames), pairs, d2, min_d, L, moving)


def module_poses(chain: Chain, q_rad: np.ndarray) -> np.ndarray:
    """Numeric poses of all modules in the base frame Σ_b: array (n_modules, 4, 4), metres."""
    q = check_q(q_rad, chain.n_joints)
    T = kinematics(chain).poses_call(q)[0]  # the 4 x 4n matrix, column-major
    return T.reshape(len(chain.modules), 4, 4).transpose(0, 2, 1)


@functools.lru_cache(maxsize=32)
def pair_index(chain: Chain) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per module pair (:func:`module_pairs` order): index i, index j, ``r_i + r_j`` (m)."""
    pairs = np.array(module_pairs(chain))
    radii = np.array([m.radius_m for m in chain.modules])
    return pairs[:, 0], pairs[:, 1], radii[pairs[:, 0]] + radii[pairs[:, 1]]


def pair_names(chain: Chain, k: int) -> tuple[str, str]:
    """The module names of pair ``k`` (:func:`module_pairs` order)."""
    pi, pj, _ = pair_index(chain)
    return chain.module_names[pi[k]], chain.module_names[pj[k]]


def pair_clearances_m(chain: Chain, Q_rad: np.ndarray) -> np.ndarray:
    """Clearance of every module pair (:func:`module_pairs` order), metres: (N, pairs) or (pairs,).

    ``‖p_i − p_j‖ − r_i − r_j`` with the module centres in Σ_b; below zero the spheres overlap.
    """
    Q = np.asarray(Q_rad, float)
    single = Q.ndim == 1
    Q = np.atleast_2d(Q)
    fn = kinematics(chain).centres_function
    C = np.array(fn.map(Q.shape[0])(Q.T)).reshape(3, Q.shape[0], len(chain.modules))
    i, j, rsum = pair_index(chain)
    d = np.linalg.norm(C[:, :, i] - C[:, :, j], axis=0) - rsum
    return d[0] if single else d
