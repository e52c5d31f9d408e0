"""The keep/target problem, apart from any solver: the deformation of a base spline whose base
ends at a given attitude, in the spirit of Drake's ``MathematicalProgram`` (variables, an
objective, constraints with their exact derivatives; a solver takes it).

- Variables: the interior control points of the base spline (the ends stay), flattened
  row-major, inside the joint limits (box bounds: the curve lies in their box, so the whole
  path is inside the limits).
- Objective (:class:`TimeSurrogate`): a smooth surrogate of the timed motion's duration, its
  gradient and a positive semi-definite Hessian model; :func:`damping_metric`, the metric W a
  solver damps its steps with.
- Equality rows: the end attitude's residual ``log(Gᵀ R_end)`` (3 rows, rad) and its exact
  Jacobian (:func:`~.magnus.end_rotation`); the goal ``G`` may be moved (defect correction).
- Inequality rows (:class:`ClearanceRows`): the moving pairs' clearance at sampled s, at least
  margin + buffer; a growing row set: a sample joins the rows in play once it comes within a
  band of its bound, and more samples can be added where a certifier found a dip.

:meth:`AttitudeProblem.evaluate` gives all of them at one decision as an :class:`Iterate`.
A problem that bounds the attitude along the way adds its rows from
:func:`~.magnus.rotations_along` beside these. Angles in radians, lengths in metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ...model.chain import Chain
from ...model.rotations import matrix_to_rotvec
from .magnus import (
    MagnusGrid,
    attitude_model,
    end_rotation,
    rates_along,
    right_jacobian_inv,
    right_jacobians_inv,
    rotations_along,
)
from .spline import SplinePath, basis

__all__ = [
    "AttitudeProblem",
    "ClearanceRows",
    "HoldIterate",
    "HoldProblem",
    "Iterate",
    "TimeSurrogate",
    "damping_metric",
]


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


class TimeSurrogate:
    """The time surrogate of a deformation of ``P0``'s rows ``var`` (a multiple of T0, the
    straight motion's time at top speed), its gradient and a positive semi-definite model of its
    Hessian, at ``n_time`` values of s with the ``p_norm`` over the joints (see :meth:`__call__`).
    """

    def __init__(self, chain: Chain, knots, degree: int, P0, var, *, n_time, p_norm, jerk_term):
        self.n, self.m = chain.n_joints, var.size
        self.v = chain.velocity_max_rad_s
        dq = P0[-1] - P0[0]
        self.T0 = max(float(np.max(np.abs(dq) / self.v)), 1e-6)
        st = (np.arange(n_time) + 0.5) / n_time
        rest = np.delete(P0, var, axis=0)
        B = [basis(knots, degree, st, order) for order in (1, 2, 3)]
        self.Bt, self.Ba, self.Bj = (b[:, var] for b in B)
        self.t_const, self.a_const, self.j_const = (np.delete(b, var, axis=1) @ rest for b in B)
        self.u_scale = self.v * self.T0
        self.a_scale = chain.acceleration_max_rad_s2 * self.T0**2
        self.j_scale = chain.jerk_max_rad_s3 * self.T0**3
        self.p_norm, self.jerk_term = p_norm, jerk_term

    def __call__(self, x, derivatives=True):
        """The surrogate at x, its gradient and Hessian model (None, None without
        ``derivatives``).

        Along a path timed at the limits, the time per unit s is about the largest over the
        joints of ``|q1|/v`` (top speed), ``sqrt(|q2|/a)`` (the acceleration the curvature asks
        at that speed) and ``cbrt(|q3|/j)`` (the jerk), ``qk`` the k-th derivative in s. In
        units of T0: ``u = q1/(v T0)``, ``z2 = (w2² + ε²)^(1/4)`` with ``w2 = q2/(a T0²)``,
        ``z3 = (w3² + ε²)^(1/6)`` with ``w3 = q3/(j T0³)``; the surrogate is the mean over s of
        the p-norm of all of them, a smooth stand-in for their largest. The Hessian keeps the
        p-norm's (convex) part and drops the negative curvature of the roots (Gauss-Newton
        style): it is positive semi-definite."""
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
        return T, *self._chained(x.size, g, h, c, D, D2, kinds)

    def _chained(self, size: int, g, h, c, D, D2, kinds: int):
        """The gradient and Hessian model in x from those in z (see :meth:`__call__`)."""
        m, n, K = self.m, self.n, len(self.Bt)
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
        Hx = Hx4.reshape(size, size)
        return grad, 0.5 * (Hx + Hx.T)


def damping_metric(chain: Chain, knots, degree: int, P0, var, T0: float) -> np.ndarray:
    """The metric ``Σ_j ∫ (δq_j'/(v_j T0 (room_j + 0.1)))² ds`` of a change of the rows ``var``
    (gram ⊗ diag): a joint that moves slower than the straight motion's leading one has room,
    ``room = 1 − |Δq_j|/(v_j T0)``, and is cheap to move."""
    v = chain.velocity_max_rad_s
    sq = np.linspace(0, 1, 2001)
    B1 = basis(knots, degree, sq, 1)[:, var]
    wq = np.full(sq.size, sq[1] - sq[0])
    wq[[0, -1]] /= 2
    room = 1.0 - np.abs(P0[-1] - P0[0]) / (v * T0)
    return np.kron(B1.T @ (B1 * wq[:, None]), np.diag(1.0 / (v * T0 * (room + 0.1)) ** 2))


def min_clearance(c: np.ndarray) -> float:
    """The smallest sampled clearance (m); infinite for a chain whose joints move no pair."""
    return float(c.min()) if c.size else math.inf


class ClearanceRows:
    """The rows ``c_kq(x) ≥ h`` (m): pair q's clearance at the k-th sample of s, ``h`` = margin
    + buffer, linearised for a step as ``C δ ≥ f``. A growing row set: a sample joins the rows in
    play once it has come within a band of ``h`` (:meth:`watch`; at most ``max_rows``, the
    closest) and stays; :meth:`add_samples` adds values of s (and starts the set anew)."""

    def __init__(self, knots, degree, var, *, n_clear, n_pairs, margin_m, buffer_m, band_m,
                 max_rows):  # fmt: skip
        self.knots, self.degree, self.var = knots, degree, var
        self.margin = margin_m
        self.h = margin_m + buffer_m
        self.band, self.max_rows, self.n_pairs = band_m, max_rows, n_pairs
        self._set_samples(np.linspace(0.0, 1.0, n_clear + 1)[1:-1])

    def _set_samples(self, s: np.ndarray) -> None:
        self.s = s
        self.at = basis(self.knots, self.degree, s)  # q(s_k) = at[k] @ P
        self.Bc = self.at[:, self.var]
        self.watched = np.zeros((len(s), self.n_pairs), bool)

    def add_samples(self, s_new: np.ndarray) -> None:
        """Check the clearance at these path parameters too (e.g. where a dip between the
        samples was found); every sample leaves the rows in play."""
        self._set_samples(np.union1d(self.s, np.clip(s_new, 1e-6, 1 - 1e-6)))

    def watch(self, c: np.ndarray, band_m: float) -> None:
        """Samples whose clearance ``c`` (K, pairs) is below h + ``band_m`` join the rows."""
        self.watched[c < self.h + band_m] = True

    def in_play(self, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The rows in play at clearances ``c``: their samples k and pairs q."""
        k, q = np.nonzero(self.watched)
        if k.size > self.max_rows:
            order = np.argsort(c[k, q])[: self.max_rows]
            k, q = k[order], q[order]
        return k, q

    def jacobian(self, k: np.ndarray, q: np.ndarray, Gc: np.ndarray) -> np.ndarray:
        """∂c_kq/∂x (rows, m·n) from the clearance Jacobians ``Gc`` (K, pairs, n_joints)."""
        C = np.einsum("ki,kj->kij", self.Bc[k], Gc[k, q])
        return C.reshape(k.size, self.Bc.shape[1] * Gc.shape[2])

    def rows(self, c: np.ndarray, Gc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The rows in play, linearised at clearances ``c`` and their Jacobians ``Gc``:
        ``C δ ≥ f`` with C (rows, m·n), f = h − c."""
        k, q = self.in_play(c)
        return self.jacobian(k, q, Gc), self.h - c[k, q]

    def shortfall(self, c: np.ndarray) -> float:
        """Σ max(h − c, 0) over every sample (m)."""
        return float(np.maximum(self.h - c, 0.0).sum())


@dataclass
class Iterate:
    """The problem's values at one decision ``x`` (the interior control points, flattened)."""

    x: np.ndarray
    r: np.ndarray  # the end attitude's residual log(Gᵀ R_end) (3,), rad
    J: np.ndarray  # ∂r/∂x (3, x.size)
    c: np.ndarray  # the moving pairs' clearance at the samples (K, pairs), m
    Gc: np.ndarray  # ∂c/∂q at the samples (K, pairs, n_joints), m/rad
    T: float  # the time surrogate (a multiple of T0)
    gT: np.ndarray  # its gradient (x.size,)
    HT: np.ndarray  # its Hessian model (x.size, x.size), positive semi-definite
    r_norm: float  # |r|, rad


class SplineDecision:
    """What keep's and hold's problems share: the interior control points of ``base_path`` as
    the decision ``x`` (the ends stay), their box (the joint limits), the Magnus grid of
    ``n_steps`` steps, the time surrogate (:class:`TimeSurrogate`) and its damping metric ``W``
    (:func:`damping_metric`), and the clearance rows (:class:`ClearanceRows`)."""

    def __init__(self, chain: Chain, base_path: SplinePath, *, compiled, n_steps, n_clear, n_time,
                 p_norm, margin_m, buffer_m, band_m, max_rows, jerk_term):  # fmt: skip
        self.chain = chain
        self.model = attitude_model(chain, compiled)
        self.n = chain.n_joints
        self.degree = deg = base_path.degree
        self.P0 = P0 = base_path.control_points_rad
        self.var = np.arange(1, len(P0) - 1)  # the ends stay
        self.m = self.var.size
        self.grid = MagnusGrid(len(P0), deg, n_steps)
        knots = self.grid.knots
        self.objective = TimeSurrogate(chain, knots, deg, P0, self.var, n_time=n_time,
                                       p_norm=p_norm, jerk_term=jerk_term)  # fmt: skip
        self.W = damping_metric(chain, knots, deg, P0, self.var, self.objective.T0)
        self.x_base = P0[self.var].ravel().copy()
        self.lo = np.tile(chain.q_min_rad, self.m)
        self.hi = np.tile(chain.q_max_rad, self.m)
        self.clearance = ClearanceRows(knots, deg, self.var, n_clear=n_clear,
                                       n_pairs=self.model.n_pairs, margin_m=margin_m,
                                       buffer_m=buffer_m, band_m=band_m, max_rows=max_rows)  # fmt: skip

    def full(self, x: np.ndarray) -> np.ndarray:
        """All control points (M + 1, n) of the decision x."""
        P = self.P0.copy()
        P[self.var] = x.reshape(self.m, self.n)
        return P

    def path(self, x: np.ndarray) -> SplinePath:
        return SplinePath(self.full(x), self.degree)


class AttitudeProblem(SplineDecision):
    """The deformation of ``base_path``'s interior control points (the decision ``x``) along
    which the base turns by ``attitude_change`` (``G``: the end attitude in the start attitude's
    frame), see the module docstring; ``n_steps`` Magnus steps, ``n_clear`` clearance samples,
    ``n_time`` samples and ``p_norm`` of the time surrogate, margin, buffer and band (m) and
    ``max_rows`` of the clearance rows."""

    def __init__(self, chain: Chain, base_path: SplinePath, attitude_change, *, compiled, n_steps,
                 n_clear, n_time, p_norm, margin_m, buffer_m, band_m, max_rows,
                 jerk_term=True):  # fmt: skip
        super().__init__(chain, base_path, compiled=compiled, n_steps=n_steps, n_clear=n_clear,
                         n_time=n_time, p_norm=p_norm, margin_m=margin_m, buffer_m=buffer_m,
                         band_m=band_m, max_rows=max_rows, jerk_term=jerk_term)  # fmt: skip
        self.G = np.asarray(attitude_change, float)

    def evaluate(self, x: np.ndarray) -> Iterate:
        """Everything at x, with derivatives."""
        P = self.full(x)
        R, J = end_rotation(self.model, self.grid, P, True)
        r = matrix_to_rotvec(self.G.T @ R)
        c, Gc = self.model.clearance_at(self.clearance.at @ P)
        J = right_jacobian_inv(r) @ J[:, self.var, :].reshape(3, -1)
        T, gT, HT = self.objective(x)
        return Iterate(x, r, J, c, Gc, T, gT, HT, float(np.linalg.norm(r)))


# ---- hold: the attitude within a band along the whole path ---------------------------------


def _unset() -> np.ndarray:
    return np.empty(0)  # what an iterate of the other kind leaves out


@dataclass
class HoldIterate:
    """The hold problem's values at one decision ``x``: the attitude after each Magnus step
    ``th`` (N, 3, rotation vectors, rad; the start is the identity) and their norms ``nrm``,
    the largest along the way ``e``, the end's residual ``r_end`` (against the problem's
    ``end_goal``) and its largest component ``end``; the clearances ``c``, ``Gc``; with
    derivatives ``G`` (N, 3, x.size) of the attitudes, ``J_end`` (3, x.size), the time
    surrogate ``T``, ``gT``, ``HT``; for the reactionless phase the rates ``u`` (2N, 3) and
    ``Ju`` (2N·3, x.size) instead (what an iterate leaves out is empty)."""

    x: np.ndarray
    th: np.ndarray
    nrm: np.ndarray
    e: float
    r_end: np.ndarray
    end: float
    c: np.ndarray
    Gc: np.ndarray
    G: np.ndarray = field(default_factory=_unset)
    J_end: np.ndarray = field(default_factory=_unset)
    T: float = math.nan
    gT: np.ndarray = field(default_factory=_unset)
    HT: np.ndarray = field(default_factory=_unset)
    u: np.ndarray = field(default_factory=_unset)
    Ju: np.ndarray = field(default_factory=_unset)


class HoldProblem(SplineDecision):
    """The deformation of ``base_path``'s interior control points (the decision ``x``) along
    which the base stays within ``band_rad`` of its start attitude after every one of the
    ``n_steps`` Magnus steps and ends on it (``end_goal``, the identity but for defect
    correction), keeping the clearance rows (:class:`ClearanceRows`) and the joint limits (box
    bounds), with the time surrogate as its objective (:class:`TimeSurrogate`, of the same
    ``n_time`` and ``p_norm`` as keep's) and ``W`` (:func:`damping_metric`, scaled to a largest
    diagonal of 1) as the metric of its steps."""

    def __init__(self, chain: Chain, base_path: SplinePath, *, band_rad, compiled, n_steps,
                 n_clear, margin_m, buffer_m, band_m, max_rows, n_time=64, p_norm=8):  # fmt: skip
        super().__init__(chain, base_path, compiled=compiled, n_steps=n_steps, n_clear=n_clear,
                         n_time=n_time, p_norm=p_norm, margin_m=margin_m, buffer_m=buffer_m,
                         band_m=band_m, max_rows=max_rows, jerk_term=True)  # fmt: skip
        self.band = float(band_rad)
        self.end_goal = np.eye(3)
        self.W = self.W / np.max(np.diag(self.W))
        self.evaluations = 0

    def _free(self, J: np.ndarray) -> np.ndarray:
        """Derivatives (K, 3, M+1, n) with respect to the decision's rows only (K, 3, m·n)."""
        return J[:, :, self.var, :].reshape(J.shape[0], 3, -1)

    def _values(self, x: np.ndarray, jacobian: bool):
        self.evaluations += 1
        P = self.full(x)
        R, J = rotations_along(self.model, self.grid, P, jacobian)
        th = matrix_to_rotvec(R)
        nrm = np.linalg.norm(th, axis=1)
        r_end = matrix_to_rotvec(self.end_goal.T @ R[-1])
        c, Gc = self.model.clearance_at(self.clearance.at @ P)
        it = HoldIterate(x, th, nrm, float(nrm[:-1].max(initial=0.0)), r_end,
                         float(np.abs(r_end).max()), c, Gc)  # fmt: skip
        return it, P, J

    def evaluate(self, x: np.ndarray) -> HoldIterate:
        """Everything at x with the attitudes' and the end's derivatives and the objective."""
        it, _, J = self._values(x, True)
        eps = self._free(J)
        it.G = np.einsum("kab,kbx->kax", right_jacobians_inv(it.th), eps)
        it.J_end = right_jacobian_inv(it.r_end) @ eps[-1]
        it.T, it.gT, it.HT = self.objective(x)
        return it

    def rates(self, x: np.ndarray) -> HoldIterate:
        """The attitudes and clearances at x with the rates and their derivative."""
        it, P, _ = self._values(x, False)
        u, Ju = rates_along(self.model, self.grid, P, True)
        it.u, it.Ju = u, self._free(Ju).reshape(-1, self.m * self.n)
        return it

    def rows(self, it: HoldIterate, band_m: float) -> tuple[np.ndarray, np.ndarray]:
        """The clearance rows in play (``C δ ≥ f``) once the samples within ``band_m`` of
        margin + buffer have joined them."""
        self.clearance.watch(it.c, band_m)
        return self.clearance.rows(it.c, it.Gc)

    def floor_ok(self, it: HoldIterate, new: HoldIterate) -> bool:
        """No clearance sample of ``new`` within the margin, or closer than in ``it``."""
        return min_clearance(new.c) >= min(self.clearance.margin, min_clearance(it.c))
