"""The path family of the keep/target (and hold) problems: clamped B-splines ``q(s)``,
``s ∈ [0, 1]``, following :class:`~smsrs_plan.planning.timing.joint_path.JointPath`.

- :class:`SplinePath`: derivatives to order 5, bounds over the whole of [0, 1] from the control
  points of the derivative splines (the convex-hull property);
- :func:`straight_spline` (the straight segment exactly), :func:`fitted_spline` (near a
  polyline, e.g. a certified detour);
- :func:`basis`: the basis functions (or their derivatives) at given s, the matrices the
  problems multiply control points by.

Angles in radians; ``s`` has no unit.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

__all__ = ["DEGREE", "SplinePath", "basis", "clamped_knots", "fitted_spline", "straight_spline"]

DEGREE = 5  # quintic B-splines: C^4 at simple knots


def clamped_knots(n_control: int, degree: int) -> np.ndarray:
    """The clamped uniform knot vector of ``n_control`` control points."""
    interior = np.linspace(0.0, 1.0, n_control - degree + 1)[1:-1]
    return np.r_[np.zeros(degree + 1), interior, np.ones(degree + 1)]


@functools.lru_cache(maxsize=64)
def _basis_function(knots: tuple[float, ...], degree: int) -> ca.Function:
    """CasADi's B-spline with identity coefficients: the basis functions' values at s."""
    n_control = len(knots) - degree - 1
    s = ca.MX.sym("s")
    b = ca.bspline(s, ca.DM(np.eye(n_control).ravel()), [list(knots)], [degree], n_control, {})
    return ca.Function("bspline_basis", [s], [b])


def basis(knots: np.ndarray, degree: int, s: np.ndarray, order: int = 0) -> np.ndarray:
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
        self.knots = clamped_knots(len(P), self.degree)
        self.q_start_rad = P[0].copy()
        self.q_goal_rad = P[-1].copy()

    def __call__(self, s: np.ndarray, order: int = 0) -> np.ndarray:
        s = np.clip(np.atleast_1d(np.asarray(s, float)), 0.0, 1.0)
        if order > self.degree:
            return np.zeros((s.size, self.control_points_rad.shape[1]))
        return basis(self.knots, self.degree, s, order) @ self.control_points_rad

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
    g = _greville(clamped_knots(n_control, degree), degree)
    return SplinePath(q0 + np.outer(g, q1 - q0), degree)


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
    B = basis(clamped_knots(n_control, degree), degree, s)
    rhs = Q - np.outer(B[:, 0], W[0]) - np.outer(B[:, -1], W[-1])
    X = np.linalg.lstsq(B[:, 1:-1], rhs, rcond=None)[0]
    return SplinePath(np.vstack([W[0], X, W[-1]]), degree)
