"""Smooth joint paths along which the free-floating base ends at a given attitude
(``--base-attitude keep|target``).

The satellite floats free with zero momentum, so the base's angular velocity is
``ω_b = A_ω(q) q̇`` (:mod:`smsrs_plan.model.dynamics`) and its attitude at the end of a motion
depends on the geometric joint path alone. :func:`smooth_attitude_path` finds a smooth path from
the start to the goal configuration (both fixed) along which the base turns by a given rotation
(the identity for keep), near the free path (the straight segment, or the certified OMPL
detour), certified collision-free and inside the joint limits over the whole path; the path is
then timed along itself (:mod:`smsrs_plan.planning.timing.along_path`), so the motion does not stop and
the attitude is the path's.

- :class:`SplinePath`: the path family, a clamped quintic B-spline following
  :class:`~smsrs_plan.planning.timing.joint_path.JointPath` (derivatives to order 5, bounds from the
  control points of the derivative splines); :func:`straight_spline`, :func:`fitted_spline`.
- The end attitude by fourth-order Magnus steps and its exact Jacobian with respect to the
  control points (:func:`_end_rotation`, from ``dynamics.omega_directional_function``).
- :class:`_Solver`: SQP on a surrogate of the timed motion's duration under the linearised
  attitude rows (a homotopy towards the goal), the sampled clearance rows of the moving pairs
  and the limits; defect correction against a finer integration; certification by
  :func:`~smsrs_plan.planning.motion_check.check_timed` with s as the time
  (:func:`certify_spline`); :func:`compile_attitude_model` puts the model's C in the cache.

docs/design.md (§6, ``--base-attitude``) explains the choices and the measurements behind them.
Angles in radians, lengths in metres, rotations as 3x3 matrices (Σ_b components to Σ_I); ``s``
has no unit.
"""

from __future__ import annotations

import functools
import math
import time

import casadi as ca
import numpy as np

from ...blas import one_blas_thread
from ...model.chain import Chain
from ...model.compiled import WhenCached, compile_function
from ...model.dynamics import dynamics
from ...model.kinematics import PointCall, kinematics
from ...model.result import Result
from ...model.rotations import matrix_to_rotvec, rotvec_to_matrix, skew_matrices
from ..motion_check import check_timed
from .physics import base_poses, rotation_angle_deg

__all__ = [
    "SplinePath",
    "straight_spline",
    "fitted_spline",
    "smooth_attitude_path",
    "AttitudePathResult",
    "certify_spline",
    "compile_attitude_model",
]

DEGREE = 5  # quintic B-splines: C^4 at simple knots


# ---- the path family ---------------------------------------------------------------------------


def _clamped_knots(n_control: int, degree: int) -> np.ndarray:
    interior = np.linspace(0.0, 1.0, n_control - degree + 1)[1:-1]
    return np.r_[np.zeros(degree + 1), interior, np.ones(degree + 1)]


@functools.lru_cache(maxsize=64)
def _basis_function(knots: tuple[float, ...], degree: int) -> ca.Function:
    """CasADi's B-spline with identity coefficients: the basis functions' values at s."""
    n_control = len(knots) - degree - 1
    s = ca.MX.sym("s")
    b = ca.bspline(s, ca.DM(np.eye(n_control).ravel()), [list(knots)], [degree], n_control, {})
    return ca.Function("bspline_basis", [s], [b])


def _basis(knots: np.ndarray, degree: int, s: np.ndarray, order: int = 0) -> np.ndarray:
    """(len(s), n_control): the ``order``-th derivative of each B-spline basis function at s,
    as the basis of the derivative spline (degree − order, the inner knots) times the control
    points' differences (:func:`_derivative_matrix`)."""
    s = np.atleast_1d(np.asarray(s, float))
    n_control = len(knots) - degree - 1
    if order > degree:
        return np.zeros((s.size, n_control))
    D = np.eye(n_control)
    for _ in range(order):
        D = _derivative_matrix(knots, degree) @ D
        knots, degree = knots[1:-1], degree - 1
    if degree == 0:  # piecewise constant (CasADi's degree-0 B-spline corrupts its memory)
        n0 = len(knots) - 1
        inner = np.clip(np.searchsorted(knots, s, side="right") - 1, degree, n0 - 1)
        return np.eye(n0)[inner] @ D
    f = _basis_function(tuple(float(k) for k in knots), int(degree))
    return np.array(f.map(s.size)(s.reshape(1, -1))).T.reshape(s.size, -1) @ D


def _greville(knots: np.ndarray, degree: int) -> np.ndarray:
    n_control = len(knots) - degree - 1
    return np.array([knots[i + 1 : i + degree + 1].mean() for i in range(n_control)])


def _derivative_matrix(knots: np.ndarray, degree: int) -> np.ndarray:
    """(M, M+1): the control points of the derivative B-spline (degree − 1, knots[1:-1]) from
    those of the spline: ``Q_i = p·(P_{i+1} − P_i)/(t_{i+p+1} − t_{i+1})``."""
    n_control = len(knots) - degree - 1
    D = np.zeros((n_control - 1, n_control))
    for i in range(n_control - 1):
        f = degree / (knots[i + degree + 1] - knots[i + 1])
        D[i, i], D[i, i + 1] = -f, f
    return D


class SplinePath:
    """A clamped B-spline ``q(s) = Σ_i P_i B_i(s)``, ``s ∈ [0, 1]``, of degree ``degree``
    (default 5: C^4) on uniform knots; ``control_points_rad`` (M + 1, n_joints), the first and
    last being the path's ends. Follows :class:`~smsrs_plan.planning.timing.joint_path.JointPath`.

    Bounds come from the convex hull property: the curve lies in the box of its control points,
    and its derivative of order o is a B-spline whose control points are differences of those,
    so ``derivative_bound(o)`` is the largest of their magnitudes (an upper bound over the whole
    of [0, 1], not a sample)."""

    def __init__(self, control_points_rad: np.ndarray, degree: int = DEGREE) -> None:
        P = np.array(control_points_rad, dtype=float)
        self.max_derivative_order = int(degree)  # derivatives and bounds up to the degree
        if P.ndim != 2 or len(P) < degree + 1:
            raise ValueError(f"control_points_rad must be (at least {degree + 1}, n_joints)")
        self.degree = int(degree)
        self.control_points_rad = P
        self.knots = _clamped_knots(len(P), self.degree)
        self.q_start_rad = P[0].copy()
        self.q_goal_rad = P[-1].copy()

    def __call__(self, s: np.ndarray, order: int = 0) -> np.ndarray:
        s = np.clip(np.atleast_1d(np.asarray(s, float)), 0.0, 1.0)
        if order > self.degree:
            return np.zeros((s.size, self.control_points_rad.shape[1]))
        return _basis(self.knots, self.degree, s, order) @ self.control_points_rad

    @functools.lru_cache(maxsize=8)  # noqa: B019 (a path is immutable; few orders)
    def derivative_bound(self, order: int) -> np.ndarray:
        P = self.control_points_rad
        if order == 0:
            return np.abs(P).max(axis=0)
        if order > self.degree:
            return np.zeros(P.shape[1])
        knots, degree = self.knots, self.degree
        for _ in range(order):  # the derivative spline: degree - 1 on knots[1:-1]
            P = _derivative_matrix(knots, degree) @ P
            knots, degree = knots[1:-1], degree - 1
        return np.abs(P).max(axis=0)

    def range_rad(self) -> tuple[np.ndarray, np.ndarray]:
        """Per joint, the smallest and largest control point: the path stays between them."""
        P = self.control_points_rad
        return P.min(axis=0), P.max(axis=0)


def straight_spline(q_start_rad, q_goal_rad, n_control: int, degree: int = DEGREE) -> SplinePath:
    """The straight segment as a :class:`SplinePath`: control points at the Greville abscissae,
    so ``q(s) = q_start + s·(q_goal − q_start)`` exactly."""
    q0, q1 = np.asarray(q_start_rad, float), np.asarray(q_goal_rad, float)
    g = _greville(_clamped_knots(n_control, degree), degree)
    return SplinePath(q0 + np.outer(g, q1 - q0), degree)


# ---- rotations ---------------------------------------------------------------------------------


def _right_jacobian(w: np.ndarray) -> np.ndarray:
    """(N, 3) → (N, 3, 3): J_r(w), exp(w + δ) ≈ exp(w)·exp(J_r(w) δ)."""
    th = np.linalg.norm(w, axis=1)
    small = th < 1e-6
    ths = np.where(small, 1.0, th)
    a = np.where(small, 0.5 - th**2 / 24, (1 - np.cos(ths)) / ths**2)
    b = np.where(small, 1 / 6 - th**2 / 120, (ths - np.sin(ths)) / ths**3)
    K = skew_matrices(w)
    return np.eye(3) - a[:, None, None] * K + b[:, None, None] * (K @ K)


def _right_jacobian_inv(r: np.ndarray) -> np.ndarray:
    """J_r(r)⁻¹ for one rotation vector (3,): log(exp(r)·exp(δ)) ≈ r + J_r⁻¹ δ."""
    th = float(np.linalg.norm(r))
    K = skew_matrices(r)
    if th < 1e-6:
        c = 1 / 12
    else:
        c = 1 / th**2 - (1 + math.cos(th)) / (2 * th * math.sin(th))
    return np.eye(3) + 0.5 * K + c * (K @ K)


def _log(R: np.ndarray) -> np.ndarray:
    return matrix_to_rotvec(R)


# ---- compiled model functions ------------------------------------------------------------------


class _Maps:
    """The two model functions the method evaluates along a path, batched and called through
    their buffers: (q, v) → (A_ω(q), ∂(A_ω(q) v)/∂q) and q → (the moving pairs' clearances, their
    Jacobian)."""

    def __init__(self, chain: Chain, compiled: bool | str):
        dyn = dynamics(chain)
        kin = kinematics(chain)
        clear = _clearance_jacobian_function(kin)
        self.omega = _function(dyn.omega_directional_function, compiled)
        self.clear = _function(clear, compiled)
        self.n = chain.n_joints
        self.n_pairs = int(kin.moving.size)
        self._calls: dict = {}

    def _call(self, which: str, N: int) -> PointCall:
        key = (which, N)
        if key not in self._calls:
            self._calls[key] = PointCall(getattr(self, which).map(N))
        return self._calls[key]

    def omega_at(self, Q: np.ndarray, V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, n) points and displacements → A (N, 3, n), dA_v (N, 3, n)."""
        N, n = Q.shape
        A, D = self._call("omega", N)(Q, V)
        return A.reshape(N, n, 3).transpose(0, 2, 1), D.reshape(N, n, 3).transpose(0, 2, 1)

    def clearance_at(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, n) → clearances (N, pairs), Jacobians (N, pairs, n)."""
        N, n = Q.shape
        c, G = self._call("clear", N)(Q)
        return c.reshape(N, self.n_pairs), G.reshape(N, n, self.n_pairs).transpose(0, 2, 1)


def _clearance_jacobian_function(kin) -> ca.Function:
    """q → the moving pairs' clearances (m) and their Jacobian (m/rad, dense)."""
    c = kin.clearance_moving
    return ca.Function("clearance_moving_jacobian", [kin.q], [c, ca.densify(ca.jacobian(c, kin.q))])


def _function(f: ca.Function, compiled: bool | str) -> ca.Function:
    if compiled is True:
        return compile_function(f, index=True) or f
    if compiled == "cached":
        return WhenCached(f).function()
    return f


@functools.lru_cache(maxsize=8)
def _maps(chain: Chain, compiled: bool | str) -> _Maps:
    return _Maps(chain, compiled)


def compile_attitude_model(chain: Chain, *, compile: bool = True) -> str:
    """Put the attitude model of ``chain`` (the two functions of :class:`_Maps`) in the cache of
    :mod:`smsrs_plan.model.compiled` as compiled C (``compile``: run the compiler when it is not
    there yet, minutes for a large chain, once per machine), so that ``compiled="cached"`` finds
    it. Returns what the default (``"cached"``) will run: ``"compiled C"`` or ``"CasADi VM"``."""
    if compile:
        _maps(chain, True)
    dyn, kin = dynamics(chain), kinematics(chain)
    found = all(
        WhenCached(f).compiled() is not None
        for f in (dyn.omega_directional_function, _clearance_jacobian_function(kin))
    )
    return "compiled C" if found else "CasADi VM"


# ---- the end attitude and its Jacobian ---------------------------------------------------------


class _Grid:
    """Basis matrices of a control-point count on the integration and clearance grids.

    The attitude is integrated by the fourth-order Magnus method: per step of ``h = 1/n_steps``,
    the base rate ``A_ω(q) q'`` at the two Gauss points ``s_mid ∓ h·√3/6``."""

    def __init__(self, n_control: int, degree: int, n_steps: int, n_clear: int):
        self.knots, self.degree = _clamped_knots(n_control, degree), degree
        self.set_steps(n_steps)
        self.s_clear = np.linspace(0.0, 1.0, n_clear + 1)[1:-1]
        self.clear = _basis(self.knots, degree, self.s_clear)

    def set_steps(self, n_steps: int) -> None:
        """Integrate the attitude in ``n_steps`` Magnus steps."""
        h = 1.0 / n_steps
        mid = (np.arange(n_steps) + 0.5) * h
        off = h * math.sqrt(3) / 6
        s = np.concatenate([mid - off, mid + off])  # first all s_a, then all s_b
        self.n_steps = n_steps
        self.at = _basis(self.knots, self.degree, s)  # (2N, M+1)
        self.at_d = _basis(self.knots, self.degree, s, 1) * h  # q'·h


_MAGNUS_C = math.sqrt(3) / 12


def _end_rotation(maps: _Maps, grid: _Grid, P: np.ndarray, jacobian: bool):
    """End attitude (relative to the start) along the spline with control points P (fourth-
    order Magnus steps, :class:`_Grid`); with ``jacobian`` also ∂θ/∂P (3, M+1, n), θ the right
    perturbation of the end attitude (R_end → R_end·exp(θ))."""
    N = grid.n_steps
    Q = grid.at @ P
    V = grid.at_d @ P
    A, D = maps.omega_at(Q, V)
    u = np.einsum("kij,kj->ki", A, V)
    u1, u2 = u[:N], u[N:]
    w = (u1 + u2) / 2 + _MAGNUS_C * np.cross(u1, u2)
    E = rotvec_to_matrix(w)
    S = np.empty((N, 3, 3))  # S_k = E_{k+1} ... E_{N-1}
    S[-1] = np.eye(3)
    for k in range(N - 1, 0, -1):
        S[k - 1] = E[k] @ S[k]
    R_end = E[0] @ S[0]
    if not jacobian:
        return R_end, None
    T = np.transpose(S, (0, 2, 1)) @ _right_jacobian(w)  # (N, 3, 3)
    T1 = T @ (0.5 * np.eye(3) - _MAGNUS_C * skew_matrices(u2))
    T2 = T @ (0.5 * np.eye(3) + _MAGNUS_C * skew_matrices(u1))
    Tab = np.concatenate([T1, T2])  # (2N, 3, 3): dθ = Σ Tab_k du_k
    U = Tab @ D  # (2N, 3, n): through q(s_k)
    W = Tab @ A  # through q'(s_k)·h
    J = np.einsum("ki,kaj->aij", grid.at, U) + np.einsum("ki,kaj->aij", grid.at_d, W)
    return R_end, J


def _pnorm_terms(U: np.ndarray, p: int):
    """Per row of U (K, n): f = (Σ_j u_j^p)^(1/p) (p even), its gradient g (K, n), and its
    Hessian in u as diagonal minus rank one: ``diag(h) − c g gᵀ`` (h (K, n), c (K,))."""
    a = np.abs(U).max(axis=1, keepdims=True) + 1e-12
    Z = U / a
    f1 = (Z**p).sum(axis=1, keepdims=True) ** (1.0 / p)  # of the scaled rows
    f = a * f1
    Y = Z / f1  # u_j / f
    g = Y ** (p - 1)
    c = (p - 1) / f
    return f[:, 0], g, c * Y ** (p - 2), c[:, 0]


class _Problem:
    """The deformation of a base spline's control points ``var`` (rows of P) as the decision
    ``x`` (their values, flattened row-major), with everything the step needs."""

    def __init__(
        self,
        chain,
        base_path,
        attitude_change,
        *,
        compiled,
        n_steps,
        n_clear,
        n_time,
        p_norm,
        margin_m,
        buffer_m,
        jerk_term=True,
    ):
        self.chain = chain
        self.maps = _maps(chain, compiled)
        self.n = chain.n_joints
        self.degree = deg = base_path.degree
        self.P0 = P0 = base_path.control_points_rad
        M1 = len(P0)
        self.var = np.arange(1, M1 - 1)  # the ends stay
        self.m = self.var.size
        self.grid = _Grid(M1, deg, n_steps, n_clear)
        self.G = np.asarray(attitude_change, float)
        self.v = chain.velocity_max_rad_s
        knots = self.grid.knots
        # damping metric: Σ_j ∫ (δq_j'/v_j)² ds, W = gram ⊗ diag(1/v²)
        sq = np.linspace(0, 1, 2001)
        B1 = _basis(knots, deg, sq, 1)[:, self.var]
        wq = np.full(sq.size, sq[1] - sq[0])
        wq[[0, -1]] /= 2
        # time surrogate: mean over s of the p-norm of q'(s)/(v T0), T0 the straight time
        dq = P0[-1] - P0[0]
        self.T0 = max(float(np.max(np.abs(dq) / self.v)), 1e-6)
        # a joint that moves slower than the straight motion's leading one has room: weight
        # a change by 1/(room + 0.1)², room = 1 − |Δq_j|/(v_j T0)
        room = 1.0 - np.abs(dq) / (self.v * self.T0)
        self.W = np.kron(
            B1.T @ (B1 * wq[:, None]), np.diag(1.0 / (self.v * self.T0 * (room + 0.1)) ** 2)
        )
        st = (np.arange(n_time) + 0.5) / n_time
        Bt = _basis(knots, deg, st, 1)
        self.Bt = Bt[:, self.var]
        self.t_const = np.delete(Bt, self.var, axis=1) @ np.delete(P0, self.var, axis=0)
        Ba = _basis(knots, deg, st, 2)
        self.Ba = Ba[:, self.var]
        self.a_const = np.delete(Ba, self.var, axis=1) @ np.delete(P0, self.var, axis=0)
        self.a_scale = chain.acceleration_max_rad_s2 * self.T0**2
        Bj = _basis(knots, deg, st, 3)
        self.Bj = Bj[:, self.var]
        self.j_const = np.delete(Bj, self.var, axis=1) @ np.delete(P0, self.var, axis=0)
        self.j_scale = chain.jerk_max_rad_s3 * self.T0**3
        self.u_scale = self.v * self.T0
        self.jerk_term = jerk_term

        self.p_norm = p_norm
        self.x_base = P0[self.var].ravel().copy()
        self.lo = np.tile(chain.q_min_rad, self.m)
        self.hi = np.tile(chain.q_max_rad, self.m)
        self.margin = margin_m
        self.h = margin_m + buffer_m
        self.Bc = self.grid.clear[:, self.var]

    def add_clearance_samples(self, s_new: np.ndarray) -> None:
        """Check the clearance at these path parameters too (e.g. where a dip between the
        samples was found)."""
        s_all = np.union1d(self.grid.s_clear, np.clip(s_new, 1e-6, 1 - 1e-6))
        knots = self.grid.knots
        self.grid.s_clear = s_all
        self.grid.clear = _basis(knots, self.degree, s_all)
        self.Bc = self.grid.clear[:, self.var]

    def full(self, x):
        P = self.P0.copy()
        P[self.var] = x.reshape(self.m, self.n)
        return P

    def evaluate(self, x, jac=True):
        P = self.full(x)
        R, J = _end_rotation(self.maps, self.grid, P, jac)
        r = _log(self.G.T @ R)
        c, Gc = self.maps.clearance_at(self.grid.clear @ P)
        if jac:
            J = _right_jacobian_inv(r) @ J[:, self.var, :].reshape(3, -1)
        return r, J, c, Gc

    def time(self, x, derivatives=True):
        """The time surrogate (a multiple of T0), its gradient and a positive semi-definite
        approximation of its Hessian in x.

        Along a path timed at the limits, the time per unit s is about the largest over the
        joints of ``|q1|/v`` (top speed), ``sqrt(|q2|/a)`` (the acceleration the curvature asks
        at that speed) and ``cbrt(|q3|/j)`` (the jerk), ``qk`` the k-th derivative in s. In
        units of T0, the straight motion's time at top speed: ``u = q1/(v T0)``,
        ``z2 = (w2² + ε²)^(1/4)`` with ``w2 = q2/(a T0²)``, ``z3 = (w3² + ε²)^(1/6)`` with
        ``w3 = q3/(j T0³)``; the surrogate is the mean over s of the p-norm of all of them, a
        smooth stand-in for their largest. The Hessian keeps the p-norm's (convex) part and
        drops the negative curvature of the roots (Gauss-Newton style): it is positive
        semi-definite."""
        X = x.reshape(self.m, self.n)
        n, K = self.n, len(self.Bt)
        eps = 0.05
        W2 = (self.Ba @ X + self.a_const) / self.a_scale
        W3 = (self.Bj @ X + self.j_const) / self.j_scale
        r2, r3 = W2**2 + eps**2, W3**2 + eps**2
        kinds = 3 if self.jerk_term else 2
        Z = np.hstack([(self.Bt @ X + self.t_const) / self.u_scale, r2**0.25, r3 ** (1 / 6)])
        Z = Z[:, : kinds * n]
        f, g, h, c = _pnorm_terms(Z, self.p_norm)
        T = float(f.mean())
        if not derivatives:
            return T, None, None
        # dz/d(q1, q2, q3) per sample and joint, and the roots' second derivatives (kept where
        # positive)
        D = np.hstack(
            [
                np.broadcast_to(1 / self.u_scale, (K, n)),
                0.5 * W2 * r2**-0.75 / self.a_scale,
                W3 / 3 * r3 ** (-5 / 6) / self.j_scale,
            ]
        )
        D2 = np.hstack(
            [
                np.zeros((K, n)),
                np.maximum(0.5 * r2**-0.75 - 0.75 * W2**2 * r2**-1.75, 0) / self.a_scale**2,
                np.maximum(r3 ** (-5 / 6) / 3 - 5 / 9 * W3**2 * r3 ** (-11 / 6), 0)
                / self.j_scale**2,
            ]
        )
        D, D2 = D[:, : kinds * n], D2[:, : kinds * n]
        m = self.m
        B3 = np.stack([self.Bt, self.Ba, self.Bj][:kinds], axis=1)  # (K, kinds, m)
        gd = (g * D).reshape(K, kinds, n)  # ∂f/∂(q1, q2, q3) at each sample
        Gk = np.einsum("kca,kcj->kaj", B3, gd).reshape(K, m * n)  # ∂f_k/∂x
        grad = Gk.sum(axis=0) / K
        # Hessian in z: diag(h) − c g gᵀ (the p-norm) plus diag(g·D2) (the roots), chained
        # through z = D·(B3 x): diagonal part per joint, rank-one part per sample
        dd = ((h * D**2 + g * D2) / K).reshape(K * kinds, n)
        Bf = B3.reshape(K * kinds, m)
        Hd = np.einsum("ra,rj,rb->jab", Bf, dd, Bf)  # (n, m, m)
        Hx = -(Gk.T * (c / K)) @ Gk
        Hx4 = Hx.reshape(m, n, m, n)
        j = np.arange(n)
        Hx4[:, j, :, j] += Hd
        Hx = Hx4.reshape(x.size, x.size)
        return T, grad, 0.5 * (Hx + Hx.T)


def _block(A: np.ndarray, B: np.ndarray, H: np.ndarray) -> np.ndarray:
    """Σ_k A[k,a] B[k,b] H[k,j,l] as an (m·n, m·n) matrix, rows (a, j), columns (b, l)."""
    K, m = A.shape
    n = H.shape[1]
    X = H.reshape(K, n * n, 1) * B[:, None, :]  # (K, n², m)
    Y = (A.T @ X.reshape(K, -1)).reshape(m, n, n, m)  # [a, j, l, b]
    return Y.transpose(0, 1, 3, 2).reshape(m * n, m * n)


def _step(K, g, J, e, C, f, C_lin, b_lin, x):
    """min ½δᵀKδ + gᵀδ  s.t.  Jδ = e,  Cδ ≥ f,  C_lin (x + δ) ≥ b_lin.

    The equality rows are eliminated in closed form; the inequalities through their dual, a
    non-negative least-squares problem (scipy's nnls) on the rows in play: the rows C, and the
    linear rows the answer would violate (added until none is). Returns δ, the multipliers of
    the equality rows and of the rows C (non-negative)."""
    from scipy.linalg import cho_factor, cho_solve  # noqa: PLC0415 (only when a path is solved)
    from scipy.optimize import nnls  # noqa: PLC0415

    factor = cho_factor(K)

    def kinv(Y):
        return cho_solve(factor, Y)

    ZJ = kinv(J.T)
    SJJ = J @ ZJ
    # a ridge keeps the step finite where the path cannot turn the base about some axis
    SJJ = SJJ + 1e-12 * (np.trace(SJJ) + 1e-300) * np.eye(len(SJJ))
    kg = kinv(g)
    eta = np.linalg.solve(SJJ, e + J @ kg)
    d0 = -kg + ZJ @ eta
    scale = np.abs(b_lin) + 1e-3
    active = np.flatnonzero(C_lin @ (x + d0) - b_lin < 0.0)
    d, mu = d0, np.zeros(len(C))
    for _ in range(10):
        Ca = np.vstack([C, C_lin[active]])
        fa = np.r_[f, b_lin[active] - C_lin[active] @ x]
        if len(Ca) == 0:
            break
        qv = Ca @ d0 - fa
        if np.all(qv >= 0):
            d, mu = d0, np.zeros(len(Ca))
        else:
            ZC = kinv(Ca.T)
            SCJ = Ca @ ZJ
            T = np.linalg.solve(SJJ, SCJ.T)
            Q = Ca @ ZC - SCJ @ T
            Q = Q + 1e-10 * (np.trace(Q) / len(Q) + 1e-30) * np.eye(len(Q))
            L = np.linalg.cholesky(Q)
            mu, _ = nnls(L.T, -np.linalg.solve(L, qv), maxiter=50 * len(Q))
            d = d0 + ZC @ mu - ZJ @ (T @ mu)
            eta = eta - T @ mu
        add = np.setdiff1d(np.flatnonzero(C_lin @ (x + d) - b_lin < -1e-12 * scale), active)
        if add.size == 0:
            break
        active = np.union1d(active, add)
    return d, eta, mu[: len(C)]


def _cmin(c: np.ndarray) -> float:
    """The smallest sampled clearance (m); infinite for a chain whose joints move no pair."""
    return float(c.min()) if c.size else math.inf


class _Solver:
    """The deformation's iteration (see :func:`smooth_attitude_path`): SQP on the merit
    ``w·T(x) + μ‖r(x)‖ + κ·V(x)`` (T the time surrogate, r the end attitude's error, V the
    sampled clearance rows' shortfall below margin + buffer), each step from :func:`_step` with
    the Hessian of T damped by ``ρ W``, the attitude rows asking at most ``turn`` of the
    error at once (a homotopy towards the goal), the second-order correction when the step is
    refused; then, when the time no longer improves, Gauss-Newton steps of least W-norm on the
    attitude alone."""

    def __init__(self, pb: _Problem, *, band_m, max_rows, turn_rad, verbose):
        self.pb = pb
        self.nv = pb.x_base.size
        eye = np.eye(self.nv)
        self.C_lin = np.vstack([eye, -eye])
        self.b_lin = np.r_[pb.lo, -pb.hi]
        self.watched = np.zeros((len(pb.Bc), pb.maps.n_pairs), bool)
        self.band = band_m
        self.max_rows = max_rows
        self.turn0 = turn_rad
        self.verbose = verbose
        self.evaluations = 0
        self.iterations = 0
        self.history: list = []

    def _shortfall(self, c):
        return float(np.maximum(self.pb.h - c, 0.0).sum())

    def _merit(self, st, weights):
        w_t, mu_pen, kappa = weights
        return w_t * st["T"] + mu_pen * st["nr"] + kappa * self._shortfall(st["c"])

    def _state(self, x):
        self.evaluations += 1
        r, J, c, Gc = self.pb.evaluate(x)
        T, gT, HT = self.pb.time(x)
        return dict(x=x, r=r, J=J, c=c, Gc=Gc, T=T, gT=gT, HT=HT, nr=float(np.linalg.norm(r)))

    def run(self, x, *, tol_rad, optimise, max_iterations, deadline):
        pb = self.pb
        st = self._state(x)
        rho = 0.1 * float(np.max(np.diag(st["HT"]))) / float(np.max(np.diag(pb.W)))
        mu_pen, kappa = 10.0, 1e4
        turn = self.turn0
        polish = not optimise
        recent: list[float] = []
        status = "iterations"
        for _ in range(max_iterations):
            if st["nr"] <= tol_rad and _cmin(st["c"]) >= pb.h - 1e-6:
                status = "converged"
                break
            if time.perf_counter() > deadline:
                status = "time"
                break
            self.iterations += 1
            nr, c = st["nr"], st["c"]
            beta = min(1.0, turn / nr) if nr > 0 else 1.0
            w_t = 0.0 if polish else 1.0
            self.watched[c < pb.h + self.band] = True
            k, q = np.nonzero(self.watched)
            if k.size > self.max_rows:
                order = np.argsort(c[k, q])[: self.max_rows]
                k, q = k[order], q[order]
            C = np.einsum("ki,kj->kij", pb.Bc[k], st["Gc"][k, q]).reshape(k.size, self.nv)
            f = pb.h - c[k, q]
            Kmat = w_t * st["HT"] + rho * pb.W if not polish else pb.W
            x = st["x"]
            d, eta, mu_c = _step(
                Kmat, w_t * st["gT"], st["J"], -beta * st["r"], C, f, self.C_lin, self.b_lin, x
            )
            mu_pen = max(mu_pen, 1.5 * float(np.abs(eta).max()))
            if mu_c.size:
                kappa = max(kappa, 1.5 * float(mu_c.max()))
            V = self._shortfall(c)
            V_lin = V - float(np.maximum(f, 0).sum()) + float(np.maximum(f - C @ d, 0).sum())
            pred = (
                -w_t * (st["gT"] @ d + 0.5 * d @ st["HT"] @ d)
                + mu_pen * beta * nr
                + kappa * (V - V_lin)
            )
            weights = (w_t, mu_pen, kappa)
            phi = self._merit(st, weights)

            floor = min(pb.margin, _cmin(c))  # no sample may come closer than this
            new = self._state(np.clip(x + d, pb.lo, pb.hi))
            ratio = (phi - self._merit(new, weights)) / pred if pred > 0 else -1.0
            ok = ratio > 0.05 and _cmin(new["c"]) >= floor
            if not ok and pred > 0 and _cmin(new["c"]) >= floor and new["nr"] > tol_rad:
                # second-order correction: the attitude the step's linearisation missed,
                # removed by a least-norm step with the same Jacobian (the Maratos effect)
                d_c, _, _ = _step(
                    pb.W,
                    np.zeros(self.nv),
                    st["J"],
                    -new["r"],
                    C,
                    f - C @ d,
                    self.C_lin,
                    self.b_lin,
                    new["x"],
                )
                soc = self._state(np.clip(new["x"] + d_c, pb.lo, pb.hi))
                ratio_soc = (phi - self._merit(soc, weights)) / pred
                if ratio_soc > 0.05 and _cmin(soc["c"]) >= floor:
                    new, ratio, ok = soc, ratio_soc, True
            self.watched[new["c"] < pb.h + self.band / 2] = True
            if self.verbose:
                print(
                    f"{'polish' if polish else 'opt':6s} |r| {math.degrees(nr):10.4g} -> "
                    f"{math.degrees(new['nr']):10.4g} deg T {st['T']:.4f} -> {new['T']:.4f} "
                    f"cmin {_cmin(new['c']) * 1e3:7.2f} mm rows {len(f):4d} turn "
                    f"{math.degrees(turn):6.2f} rho {rho:.2g} ratio {ratio:.3f} step "
                    f"{np.abs(d).max():.3g} {'ok' if ok else 'rejected'}"
                )
            self.history.append(
                (polish, nr, new["nr"], st["T"], new["T"], float(_cmin(new["c"])), ok)
            )
            if ok:
                if not polish:
                    recent.append(st["T"] - new["T"])
                    # the time no longer improves (or the budget of this phase is spent):
                    # finish the attitude alone
                    stalled = len(recent) >= 3 and sum(recent[-3:]) < 3e-3 * new["T"]
                    if new["nr"] < 1e-3 and (stalled or len(recent) > 60):
                        polish = True
                st = new
                if ratio > 0.75:
                    rho /= 3
                    turn = min(2 * turn, math.pi)
            else:
                rho *= 4
                turn /= 2
                if turn < 1e-10:
                    status = "stalled"
                    break
        return st, status


def fitted_spline(
    waypoints_rad: np.ndarray,
    velocity_max_rad_s: np.ndarray,
    n_control: int,
    degree: int = DEGREE,
    samples: int = 400,
) -> SplinePath:
    """A :class:`SplinePath` near the polyline through ``waypoints_rad`` (K, n_joints), with
    its ends: the least-squares fit of ``n_control`` control points to the polyline sampled
    at ``samples`` points, parametrised by each segment's time at top speed (so the joints keep
    the pace they have along it). It cuts the corners; nothing here keeps it collision-free."""
    W = np.asarray(waypoints_rad, float)
    if len(W) == 2:
        return straight_spline(W[0], W[1], n_control, degree)
    seg = np.max(np.abs(np.diff(W, axis=0)) / np.asarray(velocity_max_rad_s, float), axis=1)
    sig = np.r_[0.0, np.cumsum(seg)] / max(seg.sum(), 1e-300)
    s = np.linspace(0.0, 1.0, samples)
    Q = np.column_stack([np.interp(s, sig, W[:, j]) for j in range(W.shape[1])])
    B = _basis(_clamped_knots(n_control, degree), degree, s)
    rhs = Q - np.outer(B[:, 0], W[0]) - np.outer(B[:, -1], W[-1])
    X = np.linalg.lstsq(B[:, 1:-1], rhs, rcond=None)[0]
    return SplinePath(np.vstack([W[0], X, W[-1]]), degree)


class AttitudePathResult(Result):
    """Result of :func:`smooth_attitude_path`.

    - ``success``; ``path``: the :class:`SplinePath` (None without success); ``message``
    - ``attitude_error_deg``: the end attitude's distance from the goal, integrated again
      along the path (:func:`~smsrs_plan.planning.attitude.physics.base_poses` on 2048 steps)
    - ``check``: the motion check of the path (``s`` as its time); ``within_limits``
      (the path stays in the box of its control points, all inside the joint limits)
    - ``duration_factor``: the time surrogate (≈ time at top speed along the path / that of
      the straight segment); ``iterations``, ``evaluations``, ``timing_s`` (``total``)
    """


def _independent_end(chain, path) -> np.ndarray:
    """The end attitude (relative to the start) along ``path`` by the project's own integrator
    (:func:`~smsrs_plan.planning.attitude.physics.base_poses`: midpoint exponential steps on the
    cubic Hermite curves through 513 samples and their derivatives, 4 steps each)."""
    s = np.linspace(0.0, 1.0, 513)
    return base_poses(chain, path(s), qd_rad_s=path(s, 1), t_s=s, substeps=4).R[-1]


def certify_spline(chain: Chain, path, *, clearance_margin_m: float, dt: float = 1 / 128):
    """:func:`~smsrs_plan.planning.motion_check.check_timed` of the path with ``s`` as its
    time: positions and derivatives at requested ``s``, ``|q''| ≤ path.derivative_bound(2)``."""

    def state_at(s):
        return path(s), path(s, 1)

    return check_timed(
        chain,
        state_at,
        1.0,
        dt_s=dt,
        clearance_margin_m=clearance_margin_m,
        acceleration_max_rad_s2=path.derivative_bound(2),
    )


def _attempt(
    chain: Chain,
    q_start_rad: np.ndarray,
    q_goal_rad: np.ndarray,
    *,
    deadline: float,
    attitude_change: np.ndarray,
    waypoints_rad: np.ndarray | None = None,
    clearance_margin_m: float = 0.005,
    tol_deg: float = 1e-3,
    independent_tol_deg: float = 0.01,
    n_control: int = 10,
    n_steps: int = 64,
    n_clear: int = 96,
    n_time: int = 64,
    p_norm: int = 8,
    compiled: bool | str = "cached",
    clearance_buffer_m: float = 0.002,
    clearance_band_m: float = 0.03,
    max_rows: int = 200,
    turn_deg: float = 10.0,
    jerk_term: bool = True,
    max_iterations: int = 300,
    verbose: bool = False,
) -> AttitudePathResult:
    """One homotopy of :func:`smooth_attitude_path` (its first asked turn ``turn_deg``).

    Settings: ``tol_deg`` (the end attitude the solver's fine integration must meet; the
    independent one, :func:`~smsrs_plan.planning.attitude.physics.base_poses` on 2048 steps, within
    ``independent_tol_deg``); ``n_control`` control points of a straight base path (a detour's
    fit has ``4·segments + 6``); ``n_steps`` Magnus steps (refined up to 4x when the fine
    integration disagrees); ``n_clear`` clearance samples, which must keep margin +
    ``clearance_buffer_m``, those within ``clearance_band_m`` of it as rows (at most
    ``max_rows``); ``n_time`` samples and the ``p_norm`` of the time surrogate, with the jerk
    term or not (``jerk_term``); ``max_iterations`` of the first run; ``deadline`` (perf_counter
    time) after which it stops; ``verbose`` prints every step."""
    t0 = time.perf_counter()
    q0, q1 = np.asarray(q_start_rad, float), np.asarray(q_goal_rad, float)
    G = np.asarray(attitude_change, float)
    margin = float(clearance_margin_m)
    if waypoints_rad is None or len(waypoints_rad) <= 2:
        base = straight_spline(q0, q1, n_control)
    else:
        W = np.asarray(waypoints_rad, float)
        base = fitted_spline(W, chain.velocity_max_rad_s, max(n_control, 4 * (len(W) - 1) + 6))
    pb = _Problem(
        chain,
        base,
        G,
        compiled=compiled,
        n_steps=n_steps,
        n_clear=n_clear,
        n_time=n_time,
        p_norm=p_norm,
        margin_m=margin,
        buffer_m=clearance_buffer_m,
        jerk_term=jerk_term,
    )
    solver = _Solver(
        pb,
        band_m=clearance_band_m,
        max_rows=max_rows,
        turn_rad=math.radians(turn_deg),
        verbose=verbose,
    )
    tol_rad = math.radians(tol_deg) / 10
    st, status = solver.run(
        pb.x_base.copy(),
        tol_rad=tol_rad,
        optimise=True,
        max_iterations=max_iterations,
        deadline=deadline,
    )
    fine = _Grid(len(pb.P0), pb.degree, 4 * n_steps, 2)

    def measured(st):
        """The path of a state, its end attitude on the fine grid and that one's error (deg)."""
        path = SplinePath(pb.full(st["x"]), pb.degree)
        R_fine = _end_rotation(pb.maps, fine, path.control_points_rad, False)[0]
        return path, R_fine, rotation_angle_deg(G.T @ R_fine)

    path, R_fine, err = measured(st)
    check = None
    for _ in range(6):
        for _ in range(5):
            if status != "converged" or err <= tol_deg / 2:
                break
            # defect correction: the solver's integration (Magnus, n_steps) against the fine
            # one; aim the solver at the goal rotated by their difference and polish
            R_coarse, _ = _end_rotation(pb.maps, pb.grid, pb.full(st["x"]), False)
            E = _log(R_coarse.T @ R_fine)
            if np.linalg.norm(E) > math.radians(0.05) and pb.grid.n_steps < 4 * n_steps:
                # the path turns too much per step for the solver's integration: refine it
                # (the fine grid too) rather than correct a large, fast-changing defect
                pb.grid.set_steps(2 * pb.grid.n_steps)
                fine.set_steps(4 * pb.grid.n_steps)
                pb.G = G
            else:
                pb.G = pb.G @ rotvec_to_matrix(-E)
            st, status = solver.run(
                st["x"], tol_rad=tol_rad, optimise=False, max_iterations=40, deadline=deadline
            )
            path, R_fine, err = measured(st)
            if verbose:
                print(f"defect correction: {math.degrees(np.linalg.norm(E)):.3g} deg -> {err:.3g}")
        if status != "converged" or err > tol_deg:
            break
        check = certify_spline(chain, path, clearance_margin_m=margin)
        if verbose:
            print("check:", check.message)
        if check.success:
            break
        # not certified between the samples: check the clearance where it dipped too, ask a
        # little more of every sample, and polish
        s_bad = check.s_at_min
        pb.add_clearance_samples(s_bad + np.linspace(-1.0, 1.0, 9) / (2 * n_clear))
        solver.watched = np.zeros((len(pb.Bc), pb.maps.n_pairs), bool)
        pb.h += clearance_buffer_m / 2
        st, status = solver.run(
            st["x"], tol_rad=tol_rad, optimise=False, max_iterations=40, deadline=deadline
        )
        path, R_fine, err = measured(st)
    err_independent = math.nan
    if check is not None and check.success:  # integrated again by another method
        err_independent = rotation_angle_deg(G.T @ _independent_end(chain, path))
    lo, hi = path.range_rad()
    within = bool(np.all(lo >= chain.q_min_rad) and np.all(hi <= chain.q_max_rad))
    ok = bool(
        check is not None
        and check.success
        and status == "converged"
        and err <= tol_deg
        and err_independent <= independent_tol_deg
        and within
    )
    if ok and check is not None:
        message = (
            f"smooth path ends {err:.2g} deg from the goal attitude, certified collision-free "
            f"({check.message}), inside the joint limits"
        )
    else:
        message = _failure(pb, st, status, err, check)
    return AttitudePathResult(
        success=ok,
        path=path if ok else None,
        candidate=path,
        message=message,
        attitude_error_deg=float(err),
        attitude_error_independent_deg=float(err_independent),
        check=check,
        within_limits=within,
        duration_factor=float(st["T"]),
        iterations=solver.iterations,
        evaluations=solver.evaluations,
        status=status,
        history=solver.history,
        timing_s={"total": time.perf_counter() - t0},
    )


def _failure(pb: _Problem, st: dict, status: str, err: float, check) -> str:
    """One line: why no path was found."""
    res = f"{err:.3g} deg short of the goal attitude"
    if status == "converged" and check is not None and not check.success:
        return f"the path meets the attitude but is not certified collision-free ({check.message})"
    x = st["x"]
    sv = np.linalg.svd(st["J"], compute_uv=False)
    zero = max(1e-4, 1e-6 * sv[0])  # rad of base turn per rad of control point: none
    if sv[-1] < zero:
        rank = int((sv > zero).sum())
        how = (
            "the base's turn does not depend on the path here"
            if rank == 0
            else f"a change of the path turns the base about {rank} axis/axes only"
        )
        return f"no smooth path found: {res} ({how})"
    at_limit = np.unique(
        np.flatnonzero(((x <= pb.lo + 1e-9) | (x >= pb.hi - 1e-9)).reshape(pb.m, pb.n).any(0))
    )
    names = [pb.chain.joint_names[j] for j in at_limit]
    if status == "time":
        why = "the time limit ran out"
    elif names:
        why = f"the joint limits leave no room (joints {', '.join(names)} at their limits)"
    elif _cmin(st["c"]) < pb.h:
        why = "the modules' clearance leaves no room"
    else:
        why = f"the iteration {status}"
    return f"no smooth path found: {res} ({why})"


def smooth_attitude_path(
    chain: Chain,
    q_start_rad: np.ndarray,
    q_goal_rad: np.ndarray,
    *,
    attitude_change: np.ndarray,
    waypoints_rad: np.ndarray | None = None,
    clearance_margin_m: float = 0.005,
    turns_deg: tuple[float, ...] = (10.0,),
    time_limit_s: float = 60.0,
    compiled: bool | str = "cached",
    **options,
) -> AttitudePathResult:
    """A smooth joint path from ``q_start_rad`` to ``q_goal_rad`` (rad; both kept: the goal still
    solves the task) along which the free-floating base turns by ``attitude_change`` (3x3: the
    end attitude in the start attitude's frame, ``R_startᵀ R_end``; the identity keeps the
    attitude, whatever the start attitude), near the free path (``waypoints_rad``: the straight
    segment when None or two rows, else the certified detour's waypoints), certified
    collision-free with ``clearance_margin_m`` (m) with s as its time, inside the joint limits
    everywhere (its control points are), its end attitude within 0.001° (and within 0.01°
    integrated again by :func:`~smsrs_plan.planning.attitude.physics.base_poses`). The method is
    in docs/design.md (§6, ``--base-attitude``) and :class:`_Solver`.

    ``turns_deg``: the first turn the homotopy asks of each attempt; with several, each runs
    and the answer with the shortest time surrogate wins (the local optimum depends on the
    homotopy; ``benchmarks/free_floating.py --turns 10,20`` measures what a second one gives for
    its planning time). ``time_limit_s`` bounds the whole.
    ``compiled``: the model as compiled C (True: compile when not cached), only when cached
    (``"cached"``, default; else the CasADi VM) or the VM (False). ``options``: the solver's
    settings (:func:`_attempt`). Returns an :class:`AttitudePathResult`.
    """
    t0 = time.perf_counter()
    deadline = t0 + float(time_limit_s)
    results: list[AttitudePathResult] = []
    with one_blas_thread(load=("scipy.linalg",)):  # bit for bit (and threads only contend)
        _attempts(results, turns_deg, deadline, chain, q_start_rad, q_goal_rad,
                  attitude_change=attitude_change, waypoints_rad=waypoints_rad,
                  clearance_margin_m=clearance_margin_m, compiled=compiled, **options)  # fmt: skip
    good = [r for r in results if r.success]
    best = min(good, key=lambda r: r.duration_factor) if good else results[0]
    best["attempts"] = [
        {"turn_deg": float(t), "success": r.success, "duration_factor": r.duration_factor}
        for t, r in zip(turns_deg, results)
    ]
    best["timing_s"] = {"total": time.perf_counter() - t0}
    return best


def _attempts(results, turns_deg, deadline, chain, q_start_rad, q_goal_rad, **kwargs) -> None:
    for turn in turns_deg:
        results.append(
            _attempt(
                chain, q_start_rad, q_goal_rad, deadline=deadline, turn_deg=float(turn), **kwargs
            )  # fmt: skip
        )
        if time.perf_counter() > deadline:
            break
