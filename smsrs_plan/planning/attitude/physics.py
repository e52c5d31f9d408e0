"""The free-floating base: where it goes when the joints move, and where a task wants it.

The satellite floats free with zero momentum, so the base turns and moves as the joints do
(:mod:`smsrs_plan.model.dynamics`: base twist = A(q) q̇). Because A does not depend on time, the
base's pose depends only on the geometric joint path.

- :func:`base_poses`: integrate the base pose in the inertial frame Σ_I along a joint path
  given as samples (the polyline through them, or, with the trajectory's joint rates, the cubic
  Hermite curve through them): per step, the rotation is the exponential of the rotation vector
  ``A_ω(q_mid) Δq`` (midpoint rule, second order), and the position follows
  ``ṙ_b = R_b A_v(q) q̇`` the same way. The centre of mass, which the physics
  keeps still, is computed from the result as a check (``com_drift_m``).
- :func:`free_floating_report`: that, along the samples of the trajectory actually produced,
  with the base rate, the angular momentum a held base would have to absorb, and an estimate of
  the integration error (the same integration on every second sample; the error falls at
  least by 4 when the step halves, so the error of the full one is at most about a third of
  the difference).
- :func:`target_attitude`: the inertial base attitude a case implies at a goal configuration.

Rotations are 3x3 matrices mapping Σ_b components to Σ_I; quaternions are (w, x, y, z).
Radians, metres, seconds, kg; degrees only in the report fields that say so.
"""

from __future__ import annotations

import numpy as np

from ...model.bounds import check_q
from ...model.chain import Chain, as_chain
from ...model.dynamics import mass_properties, momentum_maps
from ...model.files import InputError
from ...model.kinematics import module_poses
from ...model.result import Result
from ...model.rotations import (
    matrix_to_quaternion,
    rotation_angle_deg,  # part of this module's API as well
    rotvec_to_matrix,
    skew_matrices,
)

__all__ = [
    "BasePoses",
    "base_poses",
    "free_floating_report",
    "wheel_momentum",
    "WheelRows",
    "target_attitude",
    "rotation_angle_deg",
    "quaternions_wxyz",
    "ATTITUDE_TOL_DEG",
]

ATTITUDE_TOL_DEG = 0.01  # what keep/target must meet at the end of the executed motion
# target_attitude: the task fixes the base attitude when the second singular value of the fit's
# cross-covariance is at least this share of the first (modules in a line give 0 to rounding)
TARGET_RANK_TOL = 1e-9


def quaternions_wxyz(R: np.ndarray) -> np.ndarray:
    """(N, 4) unit quaternions (w, x, y, z) of (N, 3, 3) rotations, w ≥ 0 at the first and
    continuous in sign along the sequence."""
    wxyz = matrix_to_quaternion(np.asarray(R, float).reshape(-1, 3, 3))
    if wxyz[0, 0] < 0:
        wxyz[0] = -wxyz[0]
    for k in range(1, len(wxyz)):
        if wxyz[k] @ wxyz[k - 1] < 0:
            wxyz[k] = -wxyz[k]
    return wxyz


class BasePoses(Result):
    """Base poses along a joint path (:func:`base_poses`).

    - ``R`` (N, 3, 3): base attitude in Σ_I at each sample; ``p_m`` (N, 3): base origin in Σ_I
    - ``quaternion_wxyz`` (N, 4); ``attitude_change_deg`` (N,): rotation angle of ``R_0ᵀ R_k``
    - ``com_m`` (N, 3): the system centre of mass in Σ_I from those poses; ``com_drift_m``:
      its largest distance from the start (the physics keeps it still: a check)
    """


def _step_maps(chain: Chain, Q: np.ndarray, held: bool = False):
    """A_ω, A_v at the midpoints of the sample polyline, and ρ_c at the samples: the numeric
    momentum map (:func:`~smsrs_plan.model.dynamics.momentum_maps`, no symbolic build or
    compiler), one call for both. ``held``: the base held still in attitude (reaction wheels
    absorb the momentum): A_ω is zero and the base's origin moves at ``−J_c q̇ = (A_v −
    [ρ_c]× A_ω) q̇`` (the centre of mass still keeps still)."""
    N = len(Q)
    maps = momentum_maps(chain, np.vstack([(Q[1:] + Q[:-1]) / 2, Q]))
    Aw, Av = maps.A_omega[: N - 1], maps.A_v[: N - 1]
    if held:
        Av = Av - skew_matrices(maps.com_m[: N - 1]) @ Aw
        Aw = np.zeros_like(Aw)
    return Aw, Av, maps.com_m[N - 1 :]


def _hermite_refine(Q: np.ndarray, V: np.ndarray, t: np.ndarray, m: int) -> np.ndarray:
    """``m`` points per sample interval on the cubic Hermite curve through (q, q̇) at the samples."""
    h = np.diff(t)[:, None, None]
    tau = (np.arange(m) / m)[None, :, None]
    h00, h10 = 2 * tau**3 - 3 * tau**2 + 1, tau**3 - 2 * tau**2 + tau
    h01, h11 = -2 * tau**3 + 3 * tau**2, tau**3 - tau**2
    P = h00 * Q[:-1, None] + h10 * h * V[:-1, None] + h01 * Q[1:, None] + h11 * h * V[1:, None]
    return np.vstack([P.reshape(-1, Q.shape[1]), Q[-1:]])


def _integrate(chain: Chain, Q: np.ndarray, R: np.ndarray, p: np.ndarray, held: bool = False):
    Aw, Av, com_b = _step_maps(chain, Q, held)
    dQ = np.diff(Q, axis=0)
    w = np.einsum("kij,kj->ki", Aw, dQ)  # rotation vector of each step (Σ_b)
    dv = np.einsum("kij,kj->ki", Av, dQ)  # displacement of the base origin (Σ_b)
    Rs = np.empty((len(Q), 3, 3))
    ps = np.empty((len(Q), 3))
    Rs[0], ps[0] = R, p
    if len(w):
        step = rotvec_to_matrix(w)
        half = rotvec_to_matrix(w / 2)
        for k in range(len(w)):
            ps[k + 1] = ps[k] + (Rs[k] @ half[k]) @ dv[k]
            Rs[k + 1] = Rs[k] @ step[k]
    return Rs, ps, com_b


def base_poses(
    chain: Chain,
    Q_rad: np.ndarray,
    *,
    qd_rad_s: np.ndarray | None = None,
    t_s: np.ndarray | None = None,
    substeps: int = 4,
    R0: np.ndarray | None = None,
    p0_m: np.ndarray | None = None,
    held: bool = False,
) -> BasePoses:
    """Base poses in Σ_I along the joint path through the samples ``Q_rad`` (N, n_joints), rad.

    Without ``qd_rad_s``/``t_s`` the path is the polyline through the samples (exact for a
    path of straight segments sampled at its corners). With the joint rates (rad/s) and sample
    times (s) of a trajectory, the path between two samples is the cubic Hermite curve through
    them, followed in ``substeps`` integration steps (a trajectory's path is then followed to
    third order even where it turns between samples). ``R0`` (3x3, Σ_b → Σ_I) and ``p0_m``
    (3, m): the base pose at the first sample (default the identity, the origin). The satellite
    starts at rest with zero momentum; only the geometric path counts, not the speed along it.
    ``held``: the base's attitude is held (reaction wheels take the momentum, :func:`_step_maps`).
    Poses are returned at the given samples.
    """
    chain = as_chain(chain)
    Q = check_q(Q_rad, chain.n_joints, "Q_rad", batch=True)
    if len(Q) == 0:
        raise ValueError("Q_rad must hold at least one sample")
    R = np.eye(3) if R0 is None else np.asarray(R0, float)
    p = np.zeros(3) if p0_m is None else np.asarray(p0_m, float)
    m = 1
    if qd_rad_s is not None and t_s is not None and len(Q) > 1:
        m = max(1, int(substeps))
        Qf = _hermite_refine(Q, np.asarray(qd_rad_s, float), np.asarray(t_s, float), m)
    else:
        Qf = Q
    Rs, ps, com_b = _integrate(chain, Qf, R, p, held)
    Rs, ps, com_b = Rs[::m], ps[::m], com_b[::m]
    com = ps + np.einsum("kij,kj->ki", Rs, com_b)
    change = np.array([rotation_angle_deg(R.T @ Rk) for Rk in Rs])
    return BasePoses(
        R=Rs,
        p_m=ps,
        quaternion_wxyz=quaternions_wxyz(Rs),
        attitude_change_deg=change,
        com_m=com,
        com_drift_m=float(np.linalg.norm(com - com[0], axis=1).max()),
    )


def free_floating_report(
    chain: Chain,
    trajectory,
    *,
    R0: np.ndarray | None = None,
    p0_m: np.ndarray | None = None,
    substeps: int = 4,
    held: bool = False,
) -> Result:
    """The free-floating motion along the samples of ``trajectory`` (a TrajectoryResult).

    Returns ``poses`` (:class:`BasePoses` at the samples), ``base_rate_rad_s`` (N,): |ω_b|,
    ``hold_momentum_N_m_s`` (N,): |H(q) q̇|, the angular momentum the modules would carry with
    the base held still in attitude (what the attitude control would absorb), and
    ``integration_error_deg``: the estimated error of the final attitude (see the module
    docstring), with ``R_final``, ``p_final_m``; ``mass_properties`` (per module, as the physics
    used them: :func:`~smsrs_plan.model.dynamics.mass_properties`) and ``total_mass_kg``.
    ``held``: the base's attitude is held by its reaction wheels (:func:`base_poses`), and
    ``wheel_momentum_N_m_s``, ``wheel_torque_N_m`` (N, 3, Σ_b) are theirs (:func:`wheel_momentum`).
    """
    Q, V = np.asarray(trajectory.q_rad, float), np.asarray(trajectory.qd_rad_s, float)
    t = np.asarray(trajectory.t_s, float)
    poses = base_poses(chain, Q, qd_rad_s=V, t_s=t, substeps=substeps, R0=R0, p0_m=p0_m, held=held)
    N = len(Q)
    maps = momentum_maps(chain, Q)
    Aw, H = maps.A_omega, maps.H
    rate = np.zeros(N) if held else np.linalg.norm(np.einsum("kij,kj->ki", Aw, V), axis=1)
    hold = np.linalg.norm(np.einsum("kij,kj->ki", H, V), axis=1)
    if N >= 3 and not held:  # the same integration on every second sample (ending on the last)
        idx = np.r_[np.arange(0, N - 1, 2), N - 1]
        coarse = base_poses(
            chain, Q[idx], qd_rad_s=V[idx], t_s=t[idx], substeps=substeps, R0=R0, p0_m=p0_m
        )
        err = rotation_angle_deg(coarse.R[-1].T @ poses.R[-1]) / 3
    else:
        err = 0.0
    out = Result(
        poses=poses,
        base_rate_rad_s=rate,
        hold_momentum_N_m_s=hold,
        integration_error_deg=float(err),
        R_final=poses.R[-1],
        p_final_m=poses.p_m[-1],
        held=held,
        mass_properties=mass_properties(chain),
        total_mass_kg=chain.total_mass_kg,
    )
    if held:
        h, tau = wheel_momentum(chain, Q, V, np.asarray(trajectory.qdd_rad_s2, float))
        out.update(wheel_momentum_N_m_s=h, wheel_torque_N_m=tau)
    return out


def wheel_momentum(chain: Chain, Q_rad, qd_rad_s, qdd_rad_s2, *, eps_s: float = 1e-6):
    """The momentum (N m s) and torque (N m) of reaction wheels that hold the base still in
    attitude while the joints move (N, 3 each, Σ_b): the momentum is zero, so the wheels carry
    ``h_w = −H(q) q̇`` (relative to the base), and the torque their motors give them is
    ``τ_w = ḣ_w = −(dH/dt q̇ + H q̈)`` (the base takes −τ_w); dH/dt q̇ by a central difference
    along q̇ of ``eps_s`` seconds (the map is smooth: the difference's error is ~eps²)."""
    Q, V, A = (np.asarray(x, float) for x in (Q_rad, qd_rad_s, qdd_rad_s2))
    N = len(Q)
    H = momentum_maps(chain, np.vstack([Q, Q + eps_s * V, Q - eps_s * V])).H
    h = np.einsum("kij,kj->ki", H[:N], V)
    dH = np.einsum("kij,kj->ki", H[N : 2 * N] - H[2 * N :], V) / (2 * eps_s)
    return -h, -(dH + np.einsum("kij,kj->ki", H[:N], A))


class WheelRows:
    """The base's reaction wheels (``control``: a chain's
    :class:`~smsrs_plan.model.chain.AttitudeControl`) as rows of the timing along ``path``
    (:class:`~smsrs_plan.planning.timing.along_path.SpeedRows`): holding the base, they carry
    ``h_w = −H(q) q' ṡ``, so ``y(s) = H(q(s)) q'(s)`` moves with the path like a joint rate; a
    norm bound is one row (``|y|``), per-axis bounds three (``|y_x|``, ``|y_y|``, ``|y_z|``), a
    bound of the other kind set aside as unlimited there."""

    def __init__(self, chain: Chain, control, path) -> None:
        self.chain, self.control, self.path = chain, control, path
        h, tau, hn, tn = (control.momentum_max_N_m_s, control.torque_max_N_m,
                          control.momentum_norm, control.torque_norm)  # fmt: skip
        big = 1e30
        names, vel, acc = [], [], []
        if hn or tn:
            names.append("wheels (norm)")
            vel.append(h[0] if hn else big)
            acc.append(tau[0] if tn else big)
        if not (hn and tn):
            names += ["wheel x", "wheel y", "wheel z"]
            vel += list(h) if not hn else [big] * 3
            acc += list(tau) if not tn else [big] * 3
        self.names = tuple(names)
        self.velocity, self.acceleration = np.array(vel), np.array(acc)

    def magnitudes(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = self.path
        y, yd = wheel_momentum(self.chain, p(s), p(s, 1), p(s, 2))  # s as the time
        cols = []
        if len(self.names) != 3:
            cols.append((np.linalg.norm(y, axis=1, keepdims=True),
                         np.linalg.norm(yd, axis=1, keepdims=True)))  # fmt: skip
        if len(self.names) != 1:
            cols.append((np.abs(y), np.abs(yd)))
        return np.hstack([c[0] for c in cols]), np.hstack([c[1] for c in cols])


def target_attitude(chain: Chain, case, q_goal_rad: np.ndarray) -> tuple[np.ndarray, str]:
    """The inertial base attitude (3x3) a case implies at the goal configuration, and what it matches.

    A case that has a target for the base module: that target's rotation. Otherwise the rotation
    R that best puts the task modules on their inertial targets given their poses in Σ_b at the
    goal (a least-squares fit, Kabsch/SVD): for a ``pose`` or ``attitude`` task,
    ``min Σ_g ‖R ^bR_g − ^IR_g‖_F²`` over the task modules' attitudes; for a ``position`` task,
    the directions of the task modules' positions from their centroid. The base's position is
    not a choice (the centre of mass stays where it is), so positions are not matched. A task
    that fixes no attitude (a position task on modules in a line: two of them, always) is an
    InputError: the fit would pick one of the equally good turns about that line by rounding.
    """
    targets = {t.module: np.asarray(t.T_inertial, float) for t in case.targets}
    base = chain.base_module.name
    if base in targets:
        return targets[base][:3, :3].copy(), f"the case's inertial target for the base ({base})"
    T = module_poses(chain, q_goal_rad)
    names = sorted(targets)
    if case.error == "position":
        A = np.array([T[chain.module_index(g)][:3, 3] for g in names])
        B = np.array([targets[g][:3, 3] for g in names])
        A, B = A - A.mean(axis=0), B - B.mean(axis=0)
        what = (
            "the directions of the task modules' positions ("
            + ", ".join(names)
            + ") from their centroid, least squares"
        )
    else:
        A = np.vstack([T[chain.module_index(g)][:3, :3].T for g in names])  # rows: axes in Σ_b
        B = np.vstack([targets[g][:3, :3].T for g in names])  # the same in Σ_I
        what = (
            "the inertial attitudes of the task modules ("
            + ", ".join(names)
            + "), least squares over their rotation matrices"
        )
    U, S, Vt = np.linalg.svd(B.T @ A)  # R maps Σ_b to Σ_I: min Σ ‖R a − b‖² (Kabsch)
    if not S[1] > TARGET_RANK_TOL * S[0]:
        # the fit is unique only when the cross-covariance has rank 2 or more; modules in a
        # line (two of them, always) leave any turn about that line as good as another, and
        # the SVD would pick one by rounding (a jump of 90 deg for 1e-9 deg of one joint)
        raise InputError(
            getattr(case, "source", None) or "goal",
            "targets",
            f"--base-attitude target needs a task that fixes the base attitude, and this "
            f"position task on {', '.join(names)} (modules in a line) leaves any turn about "
            f"that line as good as another; use --base-attitude keep or free",
        )
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt, what
