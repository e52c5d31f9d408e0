"""The base's attitude along a spline path, and its exact derivative with respect to the path's
control points.

The satellite floats free with zero momentum, so the base turns at ``ω_b = A_ω(q) q̇``
(:mod:`smsrs_plan.model.dynamics`) and its attitude depends on the geometric path alone.

- :class:`AttitudeModel` (:func:`attitude_model`): the two compiled model functions the problems
  evaluate along a path, batched: (q, v) → (A_ω(q), ∂(A_ω(q) v)/∂q) and q → (the moving pairs'
  clearances, their Jacobian); :func:`compile_attitude_model` puts their C in the cache.
- :class:`MagnusGrid`: the fourth-order Magnus steps (two Gauss points each) on which the
  attitude is integrated, as basis matrices of the control points.
- :func:`end_rotation`: the end attitude (relative to the start) and ∂θ/∂P, θ its right
  perturbation; :func:`rotations_along`: the attitude after every step and the same derivative
  for each (the rows a problem that bounds the attitude along the way needs);
  :func:`rates_along`: the base's turn per step at the Gauss points and its derivative.

Rotations as 3x3 matrices (Σ_b components to the start attitude's frame), angles in radians.
"""

from __future__ import annotations

import functools
import math

import casadi as ca
import numpy as np

from ...model.chain import Chain
from ...model.compiled import WhenCached, compile_function
from ...model.dynamics import dynamics
from ...model.kinematics import PointCall, kinematics
from ...model.rotations import rotvec_to_matrix, skew_matrices
from .spline import basis, clamped_knots

__all__ = [
    "AttitudeModel",
    "MagnusGrid",
    "attitude_model",
    "compile_attitude_model",
    "end_rotation",
    "right_jacobian",
    "right_jacobian_inv",
    "right_jacobians_inv",
    "rates_along",
    "rotations_along",
]


def right_jacobian(w: np.ndarray) -> np.ndarray:
    """(N, 3) → (N, 3, 3): J_r(w), exp(w + δ) ≈ exp(w)·exp(J_r(w) δ)."""
    th = np.linalg.norm(w, axis=1)
    small = th < 1e-6
    ths = np.where(small, 1.0, th)
    a = np.where(small, 0.5 - th**2 / 24, (1 - np.cos(ths)) / ths**2)
    b = np.where(small, 1 / 6 - th**2 / 120, (ths - np.sin(ths)) / ths**3)
    K = skew_matrices(w)
    return np.eye(3) - a[:, None, None] * K + b[:, None, None] * (K @ K)


def right_jacobian_inv(r: np.ndarray) -> np.ndarray:
    """J_r(r)⁻¹ for one rotation vector (3,): log(exp(r)·exp(δ)) ≈ r + J_r⁻¹ δ."""
    th = float(np.linalg.norm(r))
    K = skew_matrices(r)
    if th < 1e-6:
        c = 1 / 12
    else:
        c = 1 / th**2 - (1 + math.cos(th)) / (2 * th * math.sin(th))
    return np.eye(3) + 0.5 * K + c * (K @ K)


def right_jacobians_inv(r: np.ndarray) -> np.ndarray:
    """:func:`right_jacobian_inv` of rotation vectors (N, 3) at once (N, 3, 3)."""
    th = np.linalg.norm(r, axis=1)
    small = th < 1e-6
    t = np.where(small, 1.0, th)
    c = np.where(small, 1 / 12, 1 / t**2 - (1 + np.cos(t)) / (2 * t * np.sin(t)))
    K = skew_matrices(r)
    return np.eye(3) + 0.5 * K + c[:, None, None] * (K @ K)


# ---- compiled model functions ------------------------------------------------------------------


class AttitudeModel:
    """The two model functions the problems evaluate along a path, batched and called through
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
        self._calls: dict[tuple[str, int], PointCall] = {}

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
def attitude_model(chain: Chain, compiled: bool | str) -> AttitudeModel:
    """The :class:`AttitudeModel` of ``chain`` (one per chain and ``compiled``: True compiles
    when not cached, ``"cached"`` runs the CasADi VM until the library is there, False the VM)."""
    return AttitudeModel(chain, compiled)


def compile_attitude_model(chain: Chain, *, compile: bool = True) -> str:
    """Put the attitude model of ``chain`` (the two functions of :class:`AttitudeModel`) in the
    cache of :mod:`smsrs_plan.model.compiled` as compiled C (``compile``: run the compiler when it
    is not there yet, minutes for a large chain, once per machine), so that ``compiled="cached"``
    finds it. Returns what the default (``"cached"``) will run: ``"compiled C"`` or
    ``"CasADi VM"``."""
    if compile:
        attitude_model(chain, True)
    dyn, kin = dynamics(chain), kinematics(chain)
    found = all(
        WhenCached(f).compiled() is not None
        for f in (dyn.omega_directional_function, _clearance_jacobian_function(kin))
    )
    return "compiled C" if found else "CasADi VM"


# ---- the attitude along a path -----------------------------------------------------------------


class MagnusGrid:
    """Basis matrices of a control-point count on the integration grid.

    The attitude is integrated by the fourth-order Magnus method: per step of ``h = 1/n_steps``,
    the base rate ``A_ω(q) q'`` at the two Gauss points ``s_mid ∓ h·√3/6``."""

    def __init__(self, n_control: int, degree: int, n_steps: int):
        self.knots, self.degree = clamped_knots(n_control, degree), degree
        self.set_steps(n_steps)

    def set_steps(self, n_steps: int) -> None:
        """Integrate the attitude in ``n_steps`` Magnus steps."""
        h = 1.0 / n_steps
        mid = (np.arange(n_steps) + 0.5) * h
        off = h * math.sqrt(3) / 6
        s = np.concatenate([mid - off, mid + off])  # first all s_a, then all s_b
        self.n_steps = n_steps
        self.at = basis(self.knots, self.degree, s)  # (2N, M+1)
        self.at_d = basis(self.knots, self.degree, s, 1) * h  # q'·h


_MAGNUS_C = math.sqrt(3) / 12


def _rates(model: AttitudeModel, grid: MagnusGrid, P: np.ndarray):
    """The model's A, ∂(A v)/∂q at the Gauss points (2N, 3, n) and the rates u = A q' h (2N, 3)."""
    V = grid.at_d @ P
    A, D = model.omega_at(grid.at @ P, V)
    return A, D, np.einsum("kij,kj->ki", A, V)


def _steps(model: AttitudeModel, grid: MagnusGrid, P: np.ndarray):
    """Per Magnus step k: its rotation vector w_k (N, 3), and the model's A, ∂(A v)/∂q at the
    Gauss points (2N, 3, n), their rates u (2N, 3)."""
    N = grid.n_steps
    A, D, u = _rates(model, grid, P)
    u1, u2 = u[:N], u[N:]
    w = (u1 + u2) / 2 + _MAGNUS_C * np.cross(u1, u2)
    return w, A, D, u1, u2


def _through_steps(grid: MagnusGrid, T: np.ndarray, A, D, u1, u2) -> tuple:
    """With T_k (N, 3, 3) the map from step k's δw_k to the wanted perturbation: the two Gauss
    points' maps Tab (2N, 3, 3) and their products with the model, U = Tab·∂(A v)/∂q (through
    q(s_k)) and W = Tab·A (through q'(s_k)·h)."""
    T1 = T @ (0.5 * np.eye(3) - _MAGNUS_C * skew_matrices(u2))
    T2 = T @ (0.5 * np.eye(3) + _MAGNUS_C * skew_matrices(u1))
    Tab = np.concatenate([T1, T2])  # (2N, 3, 3): dθ = Σ Tab_k du_k
    return Tab @ D, Tab @ A


def end_rotation(model: AttitudeModel, grid: MagnusGrid, P: np.ndarray, jacobian: bool):
    """End attitude (relative to the start) along the spline with control points P (fourth-
    order Magnus steps, :class:`MagnusGrid`); with ``jacobian`` also ∂θ/∂P (3, M+1, n), θ the
    right perturbation of the end attitude (R_end → R_end·exp(θ))."""
    N = grid.n_steps
    w, A, D, u1, u2 = _steps(model, grid, P)
    E = rotvec_to_matrix(w)
    S = np.empty((N, 3, 3))  # S_k = E_{k+1} ... E_{N-1}
    S[-1] = np.eye(3)
    for k in range(N - 1, 0, -1):
        S[k - 1] = E[k] @ S[k]
    R_end = E[0] @ S[0]
    if not jacobian:
        return R_end, None
    T = np.transpose(S, (0, 2, 1)) @ right_jacobian(w)  # (N, 3, 3)
    U, W = _through_steps(grid, T, A, D, u1, u2)
    J = np.einsum("ki,kaj->aij", grid.at, U) + np.einsum("ki,kaj->aij", grid.at_d, W)
    return R_end, J


def rates_along(model: AttitudeModel, grid: MagnusGrid, P: np.ndarray, jacobian: bool):
    """The base's turn per step at the Gauss points, ``u = A_ω(q(s)) q'(s)·h`` (2N, 3: first
    every step's first point, then every second), and with ``jacobian`` ∂u/∂P (2N, 3, M+1, n):
    ``δu = ∂(A_ω v)/∂q δq + A_ω δv``. Small everywhere, they keep the base still (the reaction
    null space)."""
    A, D, u = _rates(model, grid, P)
    if not jacobian:
        return u, None
    return u, np.einsum("ki,kaj->kaij", grid.at, D) + np.einsum("ki,kaj->kaij", grid.at_d, A)


def rotations_along(model: AttitudeModel, grid: MagnusGrid, P: np.ndarray, jacobian: bool):
    """The attitude after each Magnus step (relative to the start), R (N, 3, 3) at
    ``s = (k + 1)/n_steps``; with ``jacobian`` also ∂θ_k/∂P (N, 3, M+1, n), θ_k the right
    perturbation of R_k (R_k → R_k·exp(θ_k)).

    With ``R_i = E_0 ⋯ E_i`` and ``δE_i = E_i·[J_r(w_i) δw_i]×``, ``θ_k = R_kᵀ Σ_{i≤k} R_i J_r(w_i)
    δw_i``: a running sum of each step's contribution in the start frame."""
    N = grid.n_steps
    w, A, D, u1, u2 = _steps(model, grid, P)
    E = rotvec_to_matrix(w)
    R = np.empty((N, 3, 3))
    R[0] = E[0]
    for k in range(1, N):
        R[k] = R[k - 1] @ E[k]
    if not jacobian:
        return R, None
    U, W = _through_steps(grid, R @ right_jacobian(w), A, D, u1, u2)
    # step i's contribution (N, 3, M+1, n), from its two Gauss points (rows i and N + i)
    C = np.einsum("ki,kaj->kaij", grid.at, U) + np.einsum("ki,kaj->kaij", grid.at_d, W)
    C = np.cumsum(C[:N] + C[N:], axis=0)
    return R, np.einsum("kba,kbij->kaij", R, C)
