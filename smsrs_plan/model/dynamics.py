"""Free-floating physics of the chain: mass properties, centre of mass, the momentum map.

No external force or torque acts on the satellite, and it starts at rest, so its linear momentum
P and its angular momentum L stay zero while the joints move. With the base twist written in the
base frame Σ_b (``v_b``: velocity of the base frame's origin, ``ω_b``: angular velocity, both
components in Σ_b) and ``ρ_i(q)`` the centre of mass of module i in Σ_b, ``r_i = ρ_i − ρ_c`` its
offset from the system's centre of mass ``ρ_c = Σ m_i ρ_i / M``:

- P = 0 keeps the centre of mass still in Σ_I:   ``v_b + ω_b × ρ_c + J_c q̇ = 0``,
  ``J_c = ∂ρ_c/∂q``;
- L = 0 about the centre of mass:   ``I_sys(q) ω_b + H(q) q̇ = 0``, with the composite inertia
  ``I_sys = Σ (R_i I_i R_iᵀ − m_i [r_i]×²)`` and ``H = Σ (m_i [r_i]× J_i + R_i I_i R_iᵀ J_ω,i)``
  (``J_i = ∂ρ_i/∂q``, ``J_ω,i`` the angular-velocity Jacobian of module i, all in Σ_b).

So ``ω_b = −I_sys⁻¹ H q̇ = A_ω(q) q̇`` and ``v_b = −ω_b × ρ_c − J_c q̇ = A_v(q) q̇``: the base
twist is linear in q̇ (the momentum map; with a module's own Jacobian it gives the generalized
Jacobian of Umetani and Yoshida, :func:`generalized_jacobian`). Because it is linear in q̇ with
no dependence on time, the base's rotation depends only on the geometric joint path, not on the
speed along it. ``H q̇`` alone is the angular momentum the modules carry when the base is held
still in attitude (``ω_b = 0``): what reaction wheels would have to absorb instead.

Every expression is built from the symbols of :func:`smsrs_plan.model.kinematics.kinematics`
(the one symbolic chain). SI units: kg, m, kg m², rad, s; vectors in Σ_b unless said otherwise.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .bounds import check_q
from .chain import (  # cos_sin: the model's exact 0 / ±1 constants
    SIDES,
    Chain,
    cos_sin,
    dh_transform,
)
from .kinematics import Kinematics, kinematics
from .rotations import skew_matrices

__all__ = [
    "Dynamics",
    "dynamics",
    "mass_properties",
    "generalized_jacobian",
    "skew",
    "MomentumMaps",
    "momentum_maps",
]


def skew(v) -> ca.SX:
    """``[v]×``: the 3x3 matrix with ``[v]× w = v × w``."""
    return ca.vertcat(
        ca.horzcat(0, -v[2], v[1]), ca.horzcat(v[2], 0, -v[0]), ca.horzcat(-v[1], v[0], 0)
    )


def mass_properties(chain: Chain) -> list[dict]:
    """``[{module, mass_kg, inertia_kg_m2, com_offset_m}]`` as the physics uses them (module frames)."""
    return [
        {
            "module": m.name,
            "mass_kg": float(m.mass_kg),
            "inertia_kg_m2": np.asarray(m.inertia_kg_m2).tolist(),
            "com_offset_m": np.asarray(m.com_offset_m).tolist(),
        }
        for m in chain.modules
    ]


@dataclass(frozen=True, eq=False)
class Dynamics:
    """The free-floating model of a chain (:func:`dynamics`), CasADi expressions in ``kin.q``.

    - ``total_mass_kg``; ``com`` (3, SX): the centre of mass in Σ_b (m); ``com_jacobian`` (3 x n)
    - ``body_com`` (per module, 3 SX) and ``body_inertia`` (per module, 3x3 SX in Σ_b, about its
      centre of mass); ``body_jacobian`` / ``body_angular_jacobian`` (per module, 3 x n)
    - ``system_inertia`` (3x3 SX, kg m², about the centre of mass, Σ_b); ``coupling`` H (3 x n)
    - ``A_omega`` (3 x n), ``A_v`` (3 x n): the momentum map, base twist = A(q) q̇ (rad/s, m/s)
    - ``map_function``: ``q_rad`` → (A_omega, A_v, com_m) numerically
    """

    kin: Kinematics
    total_mass_kg: float
    com: ca.SX
    com_jacobian: ca.SX
    body_com: tuple
    body_inertia: tuple
    body_jacobian: tuple
    body_angular_jacobian: tuple
    system_inertia: ca.SX
    coupling: ca.SX
    A_omega: ca.SX
    A_v: ca.SX

    @functools.cached_property
    def map_function(self) -> ca.Function:
        """``q_rad`` → ``A_omega`` (3 x n, rad per rad), ``A_v`` (3 x n, m per rad), ``com_m`` (3)."""
        return ca.Function(
            "momentum_map",
            [self.kin.q],
            [self.A_omega, self.A_v, self.com],
            ["q_rad"],
            ["A_omega", "A_v", "com_m"],
        )

    @functools.cached_property
    def omega_function(self) -> ca.Function:
        """``q_rad`` → ``A_omega`` (3 x n): the base angular velocity per joint rate, Σ_b."""
        return ca.Function("omega_map", [self.kin.q], [self.A_omega], ["q_rad"], ["A_omega"])

    @functools.cached_property
    def omega_directional_function(self) -> ca.Function:
        """(``q_rad``, ``v``) → ``A_omega`` (3 x n) and ``dA_v`` = ∂(A_omega(q) v)/∂q (3 x n):
        the momentum map and its derivative along a joint displacement ``v`` (rad), what the
        variation of the base attitude along a path needs. Built from :func:`_omega_along`
        (``A_omega(q) v`` by a recursion along the chain, linear in the number of joints, so
        its derivatives are too) with CasADi's reverse mode; the same values as ``A_omega``."""
        q = self.kin.q
        v = ca.SX.sym("v", q.numel())
        w = _omega_along(self.kin.chain, q, v)
        return ca.Function(
            "omega_directional",
            [q, v],
            [ca.densify(ca.jacobian(w, v)), ca.densify(ca.jacobian(w, q))],
            ["q_rad", "v"],
            ["A_omega", "dA_v"],
        )

    @functools.cached_property
    def hold_function(self) -> ca.Function:
        """``q_rad`` → ``H`` (3 x n): angular momentum (N m s, Σ_b) per joint rate with the base held still."""
        return ca.Function("hold_momentum", [self.kin.q], [self.coupling], ["q_rad"], ["H"])


def _omega_along(chain: Chain, q: ca.SX, v: ca.SX) -> ca.SX:
    """``A_omega(q) v`` (3, SX): the base's angular velocity (Σ_b) for joint rates ``v``, from
    zero momentum. Along each side, outward: a joint row adds ``z v_k`` to the angular velocity
    (``z`` its axis, the z axis of its link frame, whose origin lies on it), and a link frame's
    origin moves as the previous link carries it (``ṗ_i = ṗ_{i−1} + ω_{i−1} × (o_i − o_{i−1})``);
    then, with the base held, ``H v = Σ m r × ṗ + I ω`` about the centre of mass and
    ``ω_b = −I_sys⁻¹ H v``. One pass over the rows, where ``A_omega`` has a Jacobian per module."""
    frames = {"base": [(ca.SX.eye(4), ca.SX.zeros(3), ca.SX.zeros(3))]}  # (T, ω, ṗ of origin)
    for side in SIDES:
        T, w, pd = ca.SX.eye(4), ca.SX.zeros(3), ca.SX.zeros(3)
        out = [(T, w, pd)]
        for row, k in chain.row_walk(side):
            if k is None:
                T_new = T @ ca.DM(
                    dh_transform(row.alpha_rad, row.a_m, 0.0, row.d_m, row.theta_offset_rad)
                )
                w_new = w
            else:
                T_new = T @ dh_transform(
                    row.alpha_rad, row.a_m, q[k], row.d_m, row.theta_offset_rad
                )
                w_new = w + T_new[:3, 2] * v[k]
            pd = pd + ca.cross(w, T_new[:3, 3] - T[:3, 3])
            T, w = T_new, w_new
            out.append((T, w, pd))
        frames[side] = out
    masses = [float(m.mass_kg) for m in chain.modules]
    parts = []
    for m, mass in zip(chain.modules, masses):
        T, w, pd = frames[m.side][m.link]
        R = T[:3, :3]
        c = T[:3, 3] + R @ ca.DM(np.asarray(m.com_offset_m, float))
        parts.append((mass, c, R @ ca.DM(np.asarray(m.inertia_kg_m2, float)) @ R.T, w,
                      pd + ca.cross(w, c - T[:3, 3])))  # fmt: skip
    M = chain.total_mass_kg
    com = sum((mi * c for mi, c, _, _, _ in parts), ca.SX.zeros(3)) / M
    I_sys, L = ca.SX.zeros(3, 3), ca.SX.zeros(3)
    for mi, c, Ii, w, cd in parts:
        r = c - com
        I_sys = I_sys + Ii - mi * (skew(r) @ skew(r))
        L = L + mi * ca.cross(r, cd) + Ii @ w
    return -ca.solve(I_sys, L)


def _angular_jacobian(R: ca.SX, q: ca.SX) -> ca.SX:
    """3 x n: column k is vee(∂R/∂q_k · Rᵀ), the angular velocity per unit q̇_k (frame of R's parent)."""
    cols = []
    for k in range(q.numel()):
        W = ca.jacobian(ca.vec(R), q[k])
        W = ca.reshape(W, 3, 3) @ R.T
        cols.append(ca.vertcat(W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]) / 2)
    return ca.horzcat(*cols)


@functools.lru_cache(maxsize=32)
def dynamics(chain: Chain) -> Dynamics:
    """The free-floating model of ``chain`` (cached: one construction per chain per process)."""
    kin = kinematics(chain)
    q = kin.q
    masses = [float(m.mass_kg) for m in chain.modules]
    M = chain.total_mass_kg
    rho, inertia, Jv, Jw = [], [], [], []
    for T, m in zip(kin.frames, chain.modules):
        R = T[:3, :3]
        p = T[:3, 3] + R @ ca.DM(np.asarray(m.com_offset_m, float))
        rho.append(p)
        inertia.append(R @ ca.DM(np.asarray(m.inertia_kg_m2, float)) @ R.T)
        Jv.append(ca.jacobian(p, q))
        Jw.append(_angular_jacobian(R, q))
    com = sum((mi * p for mi, p in zip(masses, rho)), ca.SX.zeros(3)) / M
    Jc = ca.jacobian(com, q)
    I_sys = ca.SX.zeros(3, 3)
    H = ca.SX.zeros(3, q.numel())
    for mi, p, Ii, Jvi, Jwi in zip(masses, rho, inertia, Jv, Jw):
        r = skew(p - com)
        I_sys = I_sys + Ii - mi * (r @ r)
        H = H + mi * (r @ Jvi) + Ii @ Jwi
    A_omega = -ca.solve(I_sys, H)
    A_v = skew(com) @ A_omega - Jc  # v_b = −ω_b × ρ_c − J_c q̇ = ρ_c × ω_b − J_c q̇
    return Dynamics(
        kin, M, com, Jc, tuple(rho), tuple(inertia), tuple(Jv), tuple(Jw), I_sys, H, A_omega, A_v
    )


def generalized_jacobian(chain: Chain, module: str) -> ca.Function:
    """Umetani and Yoshida's generalized Jacobian of a module: ``q_rad`` → 6 x n matrix J* with
    ``[v; ω] = J* q̇`` the velocity of the module's frame origin and its angular velocity, both in
    the base frame's current axes, for a free-floating satellite of zero momentum (Σ_b-fixed
    Jacobian plus the base's motion through the momentum map)."""
    dyn = dynamics(chain)
    kin = dyn.kin
    i = chain.module_index(module)
    T = kin.frames[i]
    p = T[:3, 3]
    Jp = ca.jacobian(p, kin.q)
    Jw = _angular_jacobian(T[:3, :3], kin.q)
    # base motion: v = v_b + ω_b × p (+ Jp q̇), ω = ω_b (+ Jw q̇)
    Jv_star = Jp + dyn.A_v - skew(p) @ dyn.A_omega
    Jw_star = Jw + dyn.A_omega
    return ca.Function(
        f"generalized_jacobian_{module}",
        [kin.q],
        [ca.vertcat(Jv_star, Jw_star)],
        ["q_rad"],
        ["J_star"],
    )


# ---- the same momentum map, numerically: no symbolic build, no compiler -----------------------


@dataclass(frozen=True)
class MomentumMaps:
    """:func:`momentum_maps` at N configurations: ``A_omega``, ``A_v``, ``H`` (N, 3, n),
    ``com_m`` (N, 3) and ``inertia_kg_m2`` (N, 3, 3): the system's inertia about its centre of
    mass, in Σ_b, SI units (the symbolic :class:`Dynamics`' ``A_omega``, ``A_v``, ``coupling``,
    ``com``, ``system_inertia``)."""

    A_omega: np.ndarray
    A_v: np.ndarray
    H: np.ndarray
    com_m: np.ndarray
    inertia_kg_m2: np.ndarray


@functools.lru_cache(maxsize=32)
def _geometry(chain: Chain) -> tuple:
    """What :func:`momentum_maps` needs of the chain, as arrays: per side its rows' constants,
    each joint's row, each module's link frame and the joints before it, the mass properties."""

    sides = []
    for side in SIDES:
        walk = chain.row_walk(side)
        const = []
        for r, _ in walk:
            ca_, sa = cos_sin(r.alpha_rad)
            c0, s0 = cos_sin(r.theta_offset_rad)
            const.append((ca_, sa, r.a_m, r.d_m, c0, s0, r.fixed))
        joints = np.array([-1 if k is None else k for _, k in walk], dtype=int)  # -1: fixed
        sides.append((side, const, joints))
    # the modules joint k moves are those of its side from some link on: per side, its modules
    # ordered outward, and per joint the first of them it moves (sums over a joint's modules are
    # then suffix sums along the side, no matrix product)
    order: list[int] = []
    first = np.zeros(chain.n_joints, dtype=int)
    for side in SIDES:
        mods = chain.modules_outward(side)
        links = np.array([chain.modules[i].link for i in mods], dtype=int)
        base = len(order)
        order += mods
        for row_index, (_, k) in enumerate(chain.row_walk(side), start=1):
            if k is not None:  # rows 1..link lie between the base and a module at ``link``
                first[k] = base + int(np.searchsorted(links, row_index))
    masses = np.array([float(m.mass_kg) for m in chain.modules])
    inertia = np.array([np.asarray(m.inertia_kg_m2, float) for m in chain.modules])
    com_offset = np.array([np.asarray(m.com_offset_m, float) for m in chain.modules])
    side_end = np.zeros(chain.n_joints, dtype=int)  # where the joint's side ends in ``order``
    n_a = len(chain.side_joints("a"))
    n_mod_a = len(chain.modules_outward("a"))
    side_end[:n_a], side_end[n_a:] = n_mod_a, len(order)
    return sides, np.array(order, dtype=int), first, side_end, masses, inertia, com_offset


def momentum_maps(chain: Chain, Q_rad: np.ndarray) -> MomentumMaps:
    """The momentum map of :func:`dynamics` at the configurations ``Q_rad`` (N, n) (rad),
    computed numerically in one pass over the chain: every link frame by the D-H products; joint
    k (axis z_k through o_k, Σ_b) moves module i's centre of mass at ``z_k × (ρ_i − o_k)`` and
    turns it at ``z_k`` per unit q̇_k when k lies between the base and i; then ρ_c, J_c, I_sys,
    H and ``A_ω = −I_sys⁻¹ H``, ``A_v = [ρ_c]× A_ω − J_c`` as the module docstring writes them.

    The same values as the symbolic model to rounding (tested), at a cost linear in modules ×
    joints and with no symbolic build or compilation (why: docs/design.md §5b)."""
    Q = check_q(Q_rad, chain.n_joints, "Q_rad", batch=True)
    if len(Q) > _CHUNK:  # in blocks: the intermediate arrays stay small (memory, cache)
        parts = [_momentum_maps(chain, Q[k : k + _CHUNK]) for k in range(0, len(Q), _CHUNK)]
        return MomentumMaps(*(np.concatenate(p) for p in zip(*parts)))
    return MomentumMaps(*_momentum_maps(chain, Q))


_CHUNK = 256  # configurations per block of momentum_maps


def _momentum_maps(chain: Chain, Q: np.ndarray) -> tuple:
    N, n = Q.shape
    sides, order, first, side_end, masses, inertia, com_offset = _geometry(chain)
    z = np.zeros((N, n, 3))  # joint axes in Σ_b
    o = np.zeros((N, n, 3))  # a point of each axis
    cq, sq = np.cos(Q), np.sin(Q)
    link_frames = {"base": [np.broadcast_to(np.eye(4), (N, 4, 4))]}
    for side, const, joint in sides:  # joint: the joint of each row (fixed rows: -1, unused)
        # every row's D-H transform at every configuration at once: (rows, N, 4, 4)
        C = np.array([row[:6] for row in const])  # cos α, sin α, a, d, cos θ0, sin θ0
        fixed = np.array([row[6] for row in const], dtype=bool)
        c_q = np.where(fixed[:, None], 1.0, cq.T[np.maximum(joint, 0)])
        s_q = np.where(fixed[:, None], 0.0, sq.T[np.maximum(joint, 0)])
        ca_, sa, a, d, c0, s0 = (C[:, j, None] for j in range(6))
        ct, st = c0 * c_q - s0 * s_q, s0 * c_q + c0 * s_q
        D = np.zeros((len(const), N, 4, 4))
        D[..., 0, 0], D[..., 0, 1], D[..., 0, 3] = ct, -st, a
        D[..., 1, 0], D[..., 1, 1], D[..., 1, 2], D[..., 1, 3] = st * ca_, ct * ca_, -sa, -sa * d
        D[..., 2, 0], D[..., 2, 1], D[..., 2, 2], D[..., 2, 3] = st * sa, ct * sa, ca_, ca_ * d
        D[..., 3, 3] = 1.0
        T = link_frames["base"][0]
        frames = [T]
        for r in range(len(const)):
            T = T @ D[r]
            if not fixed[r]:  # Rot(z, θ) Tran(z, d) keep the axis: z of this frame, its origin
                z[:, joint[r]], o[:, joint[r]] = T[:, :3, 2], T[:, :3, 3]
            frames.append(T)
        link_frames[side] = frames
    T_mod = np.stack([link_frames[m.side][m.link] for m in chain.modules], axis=1)  # (N, M, 4, 4)
    R = T_mod[:, :, :3, :3]
    rho = T_mod[:, :, :3, 3] + (R @ com_offset[None, :, :, None])[..., 0]  # (N, M, 3)
    I_b = R @ inertia[None] @ R.transpose(0, 1, 3, 2)  # R I Rᵀ, (N, M, 3, 3)
    M = masses.sum()
    com = masses @ rho / M  # (N, 3)
    r = rho - com[:, None, :]  # (N, M, 3): offsets from the centre of mass
    rr = np.einsum("nmi,nmj->nmij", r, r)
    I_sys = (
        I_b
        - masses[None, :, None, None]
        * (rr - np.einsum("nmkk->nm", rr)[..., None, None] * np.eye(3))
    ).sum(axis=1)  # Σ R I Rᵀ − m [r]×², [r]×² = r rᵀ − |r|² 1
    # joint k moves the modules after it (weights w[k, i] = m_i there, else 0): with sums over
    # those modules, Σ m (ρ − o_k) = P − m_S o_k, Σ m r × (z × (ρ − o)) = z (s1 − v·o) − T z
    # + o (v·z) (r × (z × a) = z (r·a) − a (r·z)), Σ R I Rᵀ z = S z

    def over_modules(X):  # Σ over the modules joint k moves of X (N, M, ...): (N, n, ...)
        Xs = X[:, order]
        c = np.concatenate([np.zeros_like(Xs[:, :1]), np.cumsum(Xs, axis=1)], axis=1)
        return c[:, side_end] - c[:, first]

    mw = masses[None, :, None]
    P = over_modules(mw * rho)
    m_S = over_modules(np.broadcast_to(masses[None, :], (1, len(masses))))[..., None]
    v = over_modules(mw * r)
    s1 = over_modules(masses[None, :] * np.einsum("nmi,nmi->nm", r, rho))
    T = over_modules(mw[..., None] * np.einsum("nmi,nmj->nmij", rho, r))
    S = over_modules(I_b)
    Jc = np.cross(z, P - m_S * o) / M  # (N, n, 3)
    H = (
        z * (s1 - np.einsum("nki,nki->nk", v, o))[..., None]
        - np.einsum("nkij,nkj->nki", T, z)
        + o * np.einsum("nki,nki->nk", v, z)[..., None]
        + np.einsum("nkij,nkj->nki", S, z)
    )  # (N, n, 3)
    H, Jc = H.transpose(0, 2, 1), Jc.transpose(0, 2, 1)  # (N, 3, n)
    A_omega = -np.linalg.solve(I_sys, H)
    A_v = skew_matrices(com) @ A_omega - Jc
    return A_omega, A_v, H, com, I_sys


# ---- bounds of the base's rate along a path ------------------------------------------------------


@dataclass(frozen=True, eq=False)
class RateBoundGeometry:
    """What bounds the change of the held-base momentum ``h = H(q) q'`` and of the system inertia
    along a joint path (:func:`momentum_rate_bounds`), from the chain alone (every configuration):

    - ``moves`` (modules, n): joint k moves module i (it lies between the base and i)
    - ``lever_m`` (modules, n): ``‖ρ_i − o_k‖ ≤ lever`` (the chain length from joint k's axis
      point to module i's frame, ``√(a² + d²)`` per row, plus its centre-of-mass offset)
    - ``offset_m`` (modules,): ``‖ρ_i − ρ_c‖ ≤ offset`` (a mass-weighted mean of such lengths)
    - ``mass_kg``, ``inertia_norm_kg_m2`` (modules,): each module's mass and ‖I_i‖
    - ``inertia_floor_kg_m2``: Σ λ_min(I_i), below which the system inertia's smallest
      eigenvalue never falls (the parallel-axis terms only add)
    """

    moves: np.ndarray
    lever_m: np.ndarray
    offset_m: np.ndarray
    mass_kg: np.ndarray
    inertia_norm_kg_m2: np.ndarray
    inertia_floor_kg_m2: float


@functools.lru_cache(maxsize=32)
def rate_bound_geometry(chain: Chain) -> RateBoundGeometry:
    """The :class:`RateBoundGeometry` of ``chain``."""
    arcs = {
        side: np.r_[0.0, np.cumsum([np.hypot(r.a_m, r.d_m) for r in rows])]
        for side, rows in (("a", chain.rows_a), ("b", chain.rows_b))
    }
    joints = [
        (side, k)
        for side, rows in (("a", chain.rows_a), ("b", chain.rows_b))
        for k, row in enumerate(rows, start=1)
        if not row.fixed
    ]
    mods = chain.modules
    off = np.array([np.linalg.norm(np.asarray(m.com_offset_m, float)) for m in mods])
    side = ["a" if m.side == "base" else m.side for m in mods]
    x = np.array([arcs[s][m.link] for s, m in zip(side, mods)])
    moves = np.array([[m.side == s and k <= m.link for s, k in joints] for m in mods])
    lever = np.array([[x[i] - arcs[s][k] + off[i] for s, k in joints] for i in range(len(mods))])
    dist = np.array(
        [[abs(x[i] - x[j]) if side[i] == side[j] else x[i] + x[j] for j in range(len(mods))]
         for i in range(len(mods))]
    ) + off[:, None] + off[None, :]  # fmt: skip
    mass = np.array([float(m.mass_kg) for m in mods])
    inertia = [np.asarray(m.inertia_kg_m2, float) for m in mods]
    return RateBoundGeometry(
        moves=moves,
        lever_m=np.where(moves, lever, 0.0),
        offset_m=dist @ mass / mass.sum(),
        mass_kg=mass,
        inertia_norm_kg_m2=np.array([np.linalg.norm(In, 2) for In in inertia]),
        inertia_floor_kg_m2=float(sum(np.linalg.eigvalsh(In)[0] for In in inertia)),
    )


def momentum_rate_bounds(
    geometry: RateBoundGeometry, rate: np.ndarray, curvature: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of ``‖dh/ds‖`` (N m s per unit s²) and ``‖dI_sys/ds‖`` (kg m² per unit s) on
    intervals of a joint path ``q(s)`` on which ``|q'_k| ≤ rate[:, k]`` (K, n) and everywhere
    ``|q''_k| ≤ curvature[k]`` (n,), whatever the configuration.

    With the base held (Σ_b), module i turns at ``ω_i = Σ z_k q'_k`` (``|ω_i| ≤ W_i = Σ V_k``
    over the joints that move it, ``|ω̇_i| ≤ Σ A_k + W_i²``: an axis turns with the joints
    before it) and its centre of mass moves at ``|ṗ_i| ≤ U_i = Σ V_k lever_ik``, accelerating
    at ``|p̈_i| ≤ 3 W_i U_i + Σ A_k lever_ik``. ``h = Σ m_i r_i × ṗ_i + I_i ω_i`` (r_i from the
    centre of mass) changes by ``Σ m_i r_i × p̈_i + ω_i × I_i ω_i + I_i ω̇_i`` (``Σ m_i ṙ_i × ṗ_i
    = −ṗ_c × M ṗ_c = 0``); ``I_sys = Σ R_i I_i R_iᵀ − m_i [r_i]×²`` by at most
    ``Σ 2‖I_i‖ W_i + 2 m_i ‖r_i‖ (U_i + Ū)``, ``Ū`` the mass-weighted mean of the U_i."""
    g = geometry
    V = np.atleast_2d(np.asarray(rate, float))
    A = np.asarray(curvature, float)
    mv = g.moves.astype(float)
    W = V @ mv.T  # (K, modules)
    U = V @ g.lever_m.T
    alpha = (mv @ A)[None, :] + W**2
    acc = 3 * W * U + (g.lever_m @ A)[None, :]
    m, rbar, Inorm = g.mass_kg, g.offset_m, g.inertia_norm_kg_m2
    h_rate = (m * rbar * acc + Inorm * (W**2 + alpha)).sum(axis=1)
    U_mean = U @ m / m.sum()
    I_rate = (2 * Inorm * W + 2 * m * rbar * (U + U_mean[:, None])).sum(axis=1)
    return h_rate, I_rate
