"""The attitude along a spline path (planning/attitude/magnus.py): the end rotation and the
rotation after every Magnus step, and their exact Jacobians in the control points, against
central finite differences and against each other; the Magnus integration against base_poses.
"""

import numpy as np
import pytest

from smsrs_plan import load_chain
from smsrs_plan.model.rotations import matrix_to_rotvec
from smsrs_plan.planning.attitude.magnus import (
    MagnusGrid,
    attitude_model,
    end_rotation,
    rotations_along,
)
from smsrs_plan.planning.attitude.physics import base_poses, rotation_angle_deg
from smsrs_plan.planning.attitude.spline import SplinePath, straight_spline


@pytest.fixture(scope="module")
def setup():
    chain = load_chain("smsrs9")
    rng = np.random.default_rng(11)
    q0 = rng.uniform(-0.6, 0.6, chain.n_joints)
    q1 = rng.uniform(-0.6, 0.6, chain.n_joints)
    P = straight_spline(q0, q1, 10).control_points_rad.copy()
    P[1:-1] += rng.normal(0.0, 0.1, P[1:-1].shape)  # a bent path: every axis turns
    model = attitude_model(chain, False)  # the CasADi VM: no compiler in the test
    return chain, model, MagnusGrid(len(P), 5, 32), P, rng


def _directional(f, P, dP, eps=1e-6):
    """Central difference of the right perturbation of the rotation(s) f(P) along dP."""
    R = f(P)
    Rp, Rm = f(P + eps * dP), f(P - eps * dP)
    log = np.vectorize(matrix_to_rotvec, signature="(3,3)->(3)")
    return (log(np.swapaxes(R, -1, -2) @ Rp) - log(np.swapaxes(R, -1, -2) @ Rm)) / (2 * eps)


def test_end_rotation_jacobian_is_exact(setup):
    chain, model, grid, P, rng = setup
    _, J = end_rotation(model, grid, P, True)
    for _ in range(3):
        dP = rng.normal(size=P.shape)
        fd = _directional(lambda X: end_rotation(model, grid, X, False)[0], P, dP)
        exact = np.einsum("aij,ij->a", J, dP)
        np.testing.assert_allclose(exact, fd, rtol=1e-6, atol=1e-9)


def test_rotations_along_end_where_end_rotation_does_with_exact_jacobians(setup):
    chain, model, grid, P, rng = setup
    R, Jk = rotations_along(model, grid, P, True)
    R_end, J_end = end_rotation(model, grid, P, True)
    assert R.shape == (grid.n_steps, 3, 3) and Jk.shape == (grid.n_steps, 3, *P.shape)
    np.testing.assert_allclose(R[-1], R_end, atol=1e-13)
    np.testing.assert_allclose(Jk[-1], J_end, atol=1e-11)
    # the first step's attitude moves with the control points that shape it only
    assert np.abs(Jk[0][:, -3:]).max() == 0.0
    for _ in range(3):
        dP = rng.normal(size=P.shape)
        fd = _directional(lambda X: rotations_along(model, grid, X, False)[0], P, dP)
        exact = np.einsum("kaij,ij->ka", Jk, dP)
        np.testing.assert_allclose(exact, fd, rtol=1e-6, atol=1e-9)


def test_magnus_steps_agree_with_base_poses(setup):
    chain, model, _, P, _ = setup
    grid = MagnusGrid(len(P), 5, 64)  # fourth order: 32 steps agree to 2e-3 deg, 64 to 1.5e-4
    R, _ = rotations_along(model, grid, P, False)
    path = SplinePath(P)
    s = np.linspace(0.0, 1.0, 2049)
    again = base_poses(chain, path(s), qd_rad_s=path(s, 1), t_s=s, substeps=2).R
    at = np.arange(1, grid.n_steps + 1) * (len(s) - 1) // grid.n_steps  # s = (k + 1)/n_steps
    assert rotation_angle_deg(R[-1]) > 30.0  # the base does turn
    for k in (0, grid.n_steps // 2, grid.n_steps - 1):
        assert rotation_angle_deg(R[k].T @ again[at[k]]) < 5e-4


# ---- the QP step (planning/attitude/solver.py) -------------------------------------------------


def test_qp_step_solves_a_small_qp_and_reports_infeasible_rows():
    """min ½|δ|² − δ₀ s.t. δ₀ + δ₁ = 1, δ₁ ≥ 0.8, −1 ≤ x + δ ≤ 1 with x = 0: the row δ₁ ≥ 0.8
    holds, so δ = (0.2, 0.8), its multiplier positive; rows that cannot hold give None."""
    from smsrs_plan.planning.attitude.solver import qp_step

    K, g = np.eye(2), np.array([-1.0, 0.0])
    J, e = np.array([[1.0, 1.0]]), np.array([1.0])
    C, f = np.array([[0.0, 1.0]]), np.array([0.8])
    lo, hi, x = -np.ones(2), np.ones(2), np.zeros(2)
    step = qp_step(K, g, J, e, C, f, lo, hi, x)
    np.testing.assert_allclose(step.d, [0.2, 0.8], atol=1e-12)
    assert step.mu[0] > 0 and abs(abs(step.eta[0]) - 0.8) < 1e-9  # KKT: (0.2−1, 0.8) ∥ rows
    assert qp_step(K, g, J, e, C, np.array([1.5]), lo, hi, x) is None  # δ₁ ≥ 1.5 > the bound
