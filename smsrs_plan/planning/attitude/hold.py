"""A smooth joint path along which the base's attitude stays within a band of its start attitude
at every point, and ends on it (``--base-attitude hold``).

The satellite floats free with zero momentum, so the base turns at ``ω_b = A_ω(q) q̇``
(:mod:`smsrs_plan.model.dynamics`): a path along which ``A_ω(q) q' ≈ 0`` (the reaction null
space, 21 of smsrs9's 24 directions at every configuration) barely turns it. The path is the
family of :mod:`.smooth` (a clamped quintic B-spline, the ends fixed, the interior control points
the decision, inside the joint limits); the attitude after each of ``n_steps`` fourth-order Magnus
steps and its exact Jacobian (:func:`attitude_profile`). Three phases:

1. **reactionless** (:func:`reactionless`): Levenberg-Marquardt on the base's rates at the Magnus
   steps' Gauss points (least squares), the moving pairs' clearance rows and the joint limits as
   the constraints of each step's QP; it stops once every attitude along the way is within the
   band;
2. **band** (:class:`BandSQP`): an ℓ∞-penalty SQP (Fletcher's Sℓ∞QP) on the time surrogate of
   :mod:`.smooth`: the largest attitude along the way is a variable ``t`` of the QP with the
   penalty ``μ·t``, bounded below by the solver's band (0.8 of the band); each attitude's norm
   linearised along its direction, and along cutting planes that the step's own prediction
   adds and later steps keep; the end attitude likewise with its own ``t_e``; a second-order
   correction of the end after every trial step (least W-norm, keeping the QP's active rows);
   the merit counts an excursion only beyond 0.85 of the band, so the linearisation's error is
   not a reason to refuse a step;
3. **polish**: the end attitude to ``tol_deg`` against a finer integration (defect correction),
   the band rows held.

The answer is certified: collision-free with the margin (:func:`~.smooth.certify_spline`), within
the band at every s (:func:`certify_band`: a bound between checked points, as the clearance's),
ending within ``tol_deg``, inside the joint limits (its control points are).

docs/design.md (§6, ``--base-attitude hold``) has the reasons and the measurements. Angles in
radians, lengths in metres; ``s`` has no unit.
"""

from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np
from threadpoolctl import threadpool_limits

from ...model.chain import Chain
from ...model.dynamics import momentum_maps, momentum_rate_bounds, rate_bound_geometry
from ...model.kinematics import PointCall
from ...model.result import Result
from ...model.rotations import matrix_to_rotvec, rotvec_to_matrix, skew_matrices
from ..motion_check import _bisect
from . import smooth as _sm
from .physics import rotation_angle_deg
from .smooth import _MAGNUS_C, _right_jacobian

__all__ = ["attitude_profile", "certify_band", "hold_attitude_path", "HoldPathResult"]

INF = 1e20
_G = math.sqrt(3) / 6  # the Gauss points of a Magnus step at its middle ∓ h·√3/6


def _right_jacobian_inv_batch(r: np.ndarray) -> np.ndarray:
    """(N, 3) → (N, 3, 3): J_r(r)⁻¹, log(exp(r)·exp(δ)) ≈ r + J_r⁻¹ δ."""
    th = np.linalg.norm(r, axis=1)
    small = th < 1e-4
    ths = np.where(small, 1.0, th)
    big = 1 / ths**2 - (1 + np.cos(ths)) / (2 * ths * np.sin(ths))
    c = np.where(small, 1 / 12 + th**2 / 720, big)
    K = skew_matrices(r)
    return np.eye(3) + 0.5 * K + c[:, None, None] * (K @ K)


def attitude_profile(maps, grid, P: np.ndarray, jacobian: bool | str = True):
    """The attitude after each Magnus step of ``grid`` along the spline with control points ``P``
    (M+1, n), relative to the start: ``R`` (N+1, 3, 3) with ``R[0] = I``; ``theta`` (N+1, 3)
    their rotation vectors; ``u`` (2N, 3) the rates ``A_ω q' h`` at the Gauss points; with
    ``jacobian`` ``eps`` (N+1, 3, (M+1)·n), the right perturbation of each R_k per control point
    (``R_k → R_k·exp(eps δP)``, row-major P); with ``jacobian="rate"`` instead ∂u/∂P.

    With ``R_k = E_0 ⋯ E_{k−1}``, ``E_i = exp(w_i)``: ``eps_k = R_kᵀ Σ_{i<k} R_{i+1} J_r(w_i) δw_i``
    (a running sum in the start frame), ``δw_i`` from the two Gauss points' ``δu = ∂(A_ω v)/∂q δq
    + A_ω δv`` as in :func:`~.smooth._end_rotation`."""
    N = grid.n_steps
    Q, V = grid.at @ P, grid.at_d @ P
    A, D = maps.omega_at(Q, V)
    u = np.einsum("kij,kj->ki", A, V)
    u1, u2 = u[:N], u[N:]
    w = (u1 + u2) / 2 + _MAGNUS_C * np.cross(u1, u2)
    E = rotvec_to_matrix(w)
    R = np.empty((N + 1, 3, 3))
    R[0] = np.eye(3)
    for k in range(N):
        R[k + 1] = R[k] @ E[k]
    theta = matrix_to_rotvec(R)
    size = P.size
    if jacobian == "rate":
        Ju = np.einsum("ki,kaj->kaij", grid.at, D) + np.einsum("ki,kaj->kaij", grid.at_d, A)
        return R, theta, u, Ju.reshape(2 * N, 3, size)
    if not jacobian:
        return R, theta, u, None
    T1 = 0.5 * np.eye(3) - _MAGNUS_C * skew_matrices(u2)
    T2 = 0.5 * np.eye(3) + _MAGNUS_C * skew_matrices(u1)
    Uq = np.concatenate([T1 @ D[:N], T2 @ D[N:]])  # (2N, 3, n): through q(s)
    Uv = np.concatenate([T1 @ A[:N], T2 @ A[N:]])  # through q'(s)·h
    dw = np.einsum("ki,kaj->kaij", grid.at, Uq) + np.einsum("ki,kaj->kaij", grid.at_d, Uv)
    dw = (dw[:N] + dw[N:]).reshape(N, 3, size)
    F = np.einsum("kab,kbc,kcx->kax", R[1:], _right_jacobian(w), dw)
    C = np.concatenate([np.zeros((1, 3, size)), np.cumsum(F, axis=0)])
    return R, theta, u, np.einsum("kba,kbx->kax", R, C)


# ---- the QP --------------------------------------------------------------------------------


class _DenseQP:
    """min ½ zᵀHz + gᵀz s.t. lba ≤ A z ≤ uba, lbx ≤ z ≤ ubx: CasADi's ``conic`` with a dense
    solver, called through its buffer (no conversion of the dense matrices)."""

    def __init__(self, solver: str, nz: int, nc: int):
        sp = {"h": ca.Sparsity.dense(nz, nz), "a": ca.Sparsity.dense(nc, nz)}
        opts: dict = {"error_on_fail": False}
        if solver == "qpoases":
            opts.update(printLevel="none", sparse=False)
        self.f = ca.conic("hold_qp", solver, sp, opts)
        self.names = self.f.name_in()
        self.call = PointCall(self.f)
        self.i_x = self.f.name_out().index("x")

    def __call__(self, H, g, A, lba, uba, lbx, ubx) -> np.ndarray:
        vals = {"h": H.T, "g": g, "a": A.T, "lba": lba, "uba": uba, "lbx": lbx, "ubx": ubx}
        args = [vals[k] if k in vals else np.zeros(self.f.nnz_in(k)) for k in self.names]
        return self.call(*args)[self.i_x]


class _QPs:
    """Dense QPs of one solver, one per size (rows padded to a power of two, at least 32)."""

    def __init__(self, solver: str):
        self.solver = solver
        self.cache: dict = {}
        self.calls = 0
        self.seconds = 0.0

    def solve(self, H, g, A, lba, uba, lbx, ubx) -> np.ndarray:
        nz, nc = H.shape[0], A.shape[0]
        ncp = max(32, 1 << max(nc - 1, 0).bit_length())
        if ncp > nc:
            A = np.vstack([A, np.zeros((ncp - nc, nz))])
            lba = np.r_[lba, np.full(ncp - nc, -INF)]
            uba = np.r_[uba, np.full(ncp - nc, INF)]
        if (nz, ncp) not in self.cache:
            self.cache[nz, ncp] = _DenseQP(self.solver, nz, ncp)
        t = time.perf_counter()
        z = self.cache[nz, ncp](H, g, A, lba, uba, lbx, ubx)
        self.seconds += time.perf_counter() - t
        self.calls += 1
        return z


# ---- the problem ---------------------------------------------------------------------------


class HoldProblem:
    """The deformation of ``base_path``'s interior control points ``x`` (flattened row-major)
    keeping the base within ``band_rad``: the attitudes along the way and at the end, the moving
    pairs' clearance rows (a growing set, :mod:`.smooth`'s rule) and the time surrogate."""

    def __init__(self, chain: Chain, base_path, *, band_rad: float, margin_m: float,
                 n_steps: int, n_clear: int, buffer_m: float, compiled, qp: str):  # fmt: skip
        self.core = c = _sm._Problem(
            chain, base_path, np.eye(3), compiled=compiled, n_steps=n_steps, n_clear=n_clear,
            n_time=64, p_norm=8, margin_m=margin_m, buffer_m=buffer_m,
        )  # fmt: skip
        self.chain, self.maps, self.grid = chain, c.maps, c.grid
        self.P0, self.var = c.P0, c.var
        self.M1, self.n = c.P0.shape
        self.nv = c.x_base.size
        self.lo, self.hi = c.lo, c.hi
        self.margin, self.h = margin_m, c.h
        self.W = c.W / np.max(np.diag(c.W))
        self.band = band_rad
        self.end_goal = np.eye(3)  # the end attitude the solver aims at (defect correction)
        self.watched = np.zeros((len(c.Bc), c.maps.n_pairs), bool)
        self.qps = _QPs(qp)
        self.evaluations = 0

    def full(self, x: np.ndarray) -> np.ndarray:
        return self.core.full(x)

    def path(self, x: np.ndarray) -> _sm.SplinePath:
        return _sm.SplinePath(self.full(x))

    def _var(self, J: np.ndarray) -> np.ndarray:
        K = J.shape[0]
        return J.reshape(K, 3, self.M1, self.n)[:, :, self.var, :].reshape(K, 3, self.nv)

    def evaluate(self, x: np.ndarray, kind: str = "band") -> dict:
        """The values at x: attitudes ``th`` (N+1, 3) and their norms ``nrm``, the largest along
        the way ``e`` (rad), the end's residual ``r_end`` (against ``end_goal``) and its norm
        ``end``, clearances ``c`` and ``Gc``; with ``kind="band"`` the attitudes' Jacobians ``G``
        and the end's ``J_end``, the time surrogate ``T``, ``gT``, ``HT``; with ``"rate"`` the
        rates ``u`` and ``Ju``."""
        self.evaluations += 1
        P = self.full(x)
        R, th, u, J = attitude_profile(self.maps, self.grid, P, "rate" if kind == "rate" else True)
        c, Gc = self.maps.clearance_at(self.grid.clear @ P)
        nrm = np.linalg.norm(th, axis=1)
        r_end = matrix_to_rotvec(self.end_goal.T @ R[-1])
        st = dict(x=x, th=th, nrm=nrm, e=float(nrm[1:-1].max()), r_end=r_end,
                  end=float(np.abs(r_end).max()), c=c, Gc=Gc)  # fmt: skip
        if kind == "rate":
            st.update(u=u, Ju=self._var(J))
            return st
        eps = self._var(J)
        G = np.einsum("kab,kbx->kax", _right_jacobian_inv_batch(th), eps)
        J_end = _right_jacobian_inv_batch(r_end[None])[0] @ eps[-1]
        T, gT, HT = self.core.time(x)
        st.update(G=G, J_end=J_end, T=T, gT=gT, HT=HT)
        return st

    def clearance_rows(self, st: dict, band_m: float = 0.03, max_rows: int = 300):
        """The rows in play, ``C δ ≥ f``: samples that came within ``band_m`` of margin +
        buffer (and stay), at most ``max_rows`` (the closest)."""
        c = st["c"]
        self.watched[c < self.h + band_m] = True
        k, q = np.nonzero(self.watched)
        if k.size > max_rows:
            o = np.argsort(c[k, q])[:max_rows]
            k, q = k[o], q[o]
        C = np.einsum("ki,kj->kij", self.core.Bc[k], st["Gc"][k, q]).reshape(k.size, self.nv)
        return C, self.h - c[k, q]

    def watch(self, st: dict) -> None:
        self.watched[st["c"] < self.h + 0.015] = True

    def floor_ok(self, st: dict, new: dict) -> bool:
        """No clearance sample of ``new`` comes closer than the margin (or than ``st``'s)."""
        return bool(new["c"].min() >= min(self.margin, st["c"].min()))

    def add_clearance_samples(self, s_new: np.ndarray) -> None:
        self.core.add_clearance_samples(s_new)
        self.watched = np.zeros((len(self.core.Bc), self.maps.n_pairs), bool)


# ---- phase 1: reactionless ------------------------------------------------------------------


def reactionless(pb: HoldProblem, x: np.ndarray, *, target_rad: float, iterations: int = 60,
                 rho0: float = 0.1, deadline: float = math.inf, log=None) -> dict:  # fmt: skip
    """Levenberg-Marquardt on Σ|u|² (the base's rates at the Gauss points), each step a QP with
    the clearance rows and the joint limits; until every attitude is below ``target_rad``, the
    iterations or the deadline run out, or the damping grows past use. Returns the last state."""
    scale = math.sqrt(pb.grid.n_steps / 2)  # u ~ ω·h: Σ|u|² ~ the mean of |ω|² over s
    st = pb.evaluate(x, "rate")
    r, J = st["u"].ravel() * scale, st["Ju"].reshape(-1, pb.nv) * scale
    rho = rho0 * float(np.trace(J.T @ J)) / float(np.trace(pb.W))
    for it in range(iterations):
        if max(st["e"], st["end"]) < target_rad or time.perf_counter() > deadline or rho > 1e12:
            break
        JtJ, g = J.T @ J, J.T @ r
        C, f = pb.clearance_rows(st, band_m=0.1)  # long steps: pairs farther off come close
        x = st["x"]
        d = pb.qps.solve(JtJ + rho * pb.W, g, C, f, np.full(len(f), INF), pb.lo - x, pb.hi - x)
        for alpha in (1.0, 0.5, 0.25):  # shorter along d where a pair came too close
            new = pb.evaluate(np.clip(x + alpha * d, pb.lo, pb.hi), "rate")
            if pb.floor_ok(st, new):
                break
            pb.watch(new)
        rn, Jn = new["u"].ravel() * scale, new["Ju"].reshape(-1, pb.nv) * scale
        pred = -(alpha * g @ d + 0.5 * alpha**2 * d @ JtJ @ d)
        ratio = (r @ r - rn @ rn) / (2 * pred) if pred > 0 else -1.0
        ok = ratio > 0.05 and pb.floor_ok(st, new)
        pb.watch(new)
        if log:
            log(f"reactionless {it:3d}: largest {math.degrees(st['e']):8.3f} -> "
                f"{math.degrees(new['e']):8.3f} deg, ratio {ratio:.3f}, rho {rho:.3g}, "
                f"{'taken' if ok else 'refused'}")  # fmt: skip
        if ok:
            st, r, J = new, rn, Jn
            rho *= 0.3 if ratio > 0.75 else (1.0 if ratio > 0.25 else 2.0)
        else:
            rho *= 4
    return st


# ---- phase 2: the band ----------------------------------------------------------------------


class BandSQP:
    """Sℓ∞QP on the time surrogate with the band and the end attitude (module docstring).

    ``frac``: the band the QP asks for (share of the problem's); ``merit_frac``: beyond which an
    excursion counts in the merit; ``mu``, ``mu_end``: the penalties of the largest excursion and
    of the end's (per rad); ``kappa``: of the clearance shortfall (per m); ``rho``: the damping's
    start; ``turn_rad``: the most the QP may ask an excursion to fall by at once (doubled when
    the model predicts well, halved when a step is refused)."""

    def __init__(self, pb: HoldProblem, *, frac=0.8, merit_frac=0.85, end_tol_rad=3.5e-5,
                 mu=100.0, mu_end=1000.0, kappa=1e4, rho=3000.0, turn_rad=math.radians(10)):  # fmt: skip
        from scipy.linalg import cho_factor, cho_solve  # noqa: PLC0415 (only when a path is solved)

        self.pb = pb
        self.Bf, self.Bm = pb.band * frac, pb.band * merit_frac
        self.end_tol = end_tol_rad
        self.mu, self.mu_e, self.kappa = mu, mu_end, kappa
        self.rho, self.turn = rho, turn_rad
        factor = cho_factor(pb.W)
        self._w_solve = lambda Y: cho_solve(factor, Y)
        self.cuts: dict[int, list[np.ndarray]] = {}
        self.iterations = 0
        self.best_e = math.inf

    def merit(self, st: dict) -> float:
        short = float(np.maximum(self.pb.h - 0.001 - st["c"], 0).sum())
        return (st["T"] + self.mu * max(0.0, st["e"] - self.Bm)
                + self.mu_e * max(0.0, st["end"] - self.end_tol) + self.kappa * short)  # fmt: skip

    def feasible(self, st: dict) -> bool:
        """The band and the end met, no clearance sample within the margin."""
        return bool(st["e"] <= self.Bm and st["end"] <= self.end_tol
                    and st["c"].min(initial=math.inf) >= self.pb.margin)  # fmt: skip

    def _band_rows(self, st: dict, polish: bool):
        """``[n·G_k, −1, 0] z ≤ −n·θ_k``: each sample's tangent (samples above 0.3 of the
        largest), the cutting planes kept; the end's tangent in ``t_e`` (not when polishing:
        then the end is an equality row)."""
        th, G, nrm = st["th"], st["G"], st["nrm"]
        N = len(th) - 1
        big = np.flatnonzero(nrm[1:N] > 0.3 * max(st["e"], self.Bf)) + 1
        ks = list(big) + [k for k, planes in self.cuts.items() for _ in planes]
        dirs = [th[k] / nrm[k] for k in big] + [p for planes in self.cuts.values() for p in planes]
        rows = np.einsum("ki,kix->kx", np.array(dirs).reshape(-1, 3), G[np.array(ks, int)])
        ub = -np.einsum("ki,ki->k", np.array(dirs).reshape(-1, 3), th[np.array(ks, int)])
        A = np.hstack([rows, -np.ones((len(ks), 1)), np.zeros((len(ks), 1))])
        lba = np.full(len(ks), -INF)
        if polish:  # J_end δ = −r_end
            A = np.vstack([A, np.hstack([st["J_end"], np.zeros((3, 2))])])
            return A, np.r_[lba, -st["r_end"]], np.r_[ub, -st["r_end"]]
        # |r_end + J_end δ|∞ ≤ t_e: every component (a tangent alone lets the end turn sideways)
        Je = st["J_end"]
        A = np.vstack([A, np.hstack([Je, np.zeros((3, 1)), -np.ones((3, 1))]),
                       np.hstack([Je, np.zeros((3, 1)), np.ones((3, 1))])])  # fmt: skip
        r = st["r_end"]
        return A, np.r_[lba, np.full(3, -INF), -r], np.r_[ub, -r, np.full(3, INF)]

    def _solve(self, st: dict, polish: bool):
        """The QP's step z = (δ, t, t_e), its rows and which are active; cutting planes are
        added (and kept) where the step's predicted attitude leaves its t."""
        pb, nv = self.pb, self.pb.nv
        H = np.zeros((nv + 2, nv + 2))
        H[:nv, :nv] = (0 if polish else st["HT"]) + self.rho * pb.W
        H[nv, nv] = H[nv + 1, nv + 1] = 1e-3
        g = np.r_[0 * st["gT"] if polish else st["gT"], self.mu, self.mu_e]
        t_lo = self.Bm if polish else max(self.Bf, st["e"] - self.turn)
        lbx = np.r_[pb.lo - st["x"], t_lo, max(0.0, st["end"] - self.turn)]
        ubx = np.r_[pb.hi - st["x"], self.Bm if polish else INF, INF]
        C, f_c = pb.clearance_rows(st)
        Cc = np.hstack([C, np.zeros((len(C), 2))])
        th, G = st["th"], st["G"]
        N = len(th) - 1
        for _ in range(4):
            Ab, lb, ub = self._band_rows(st, polish)
            A = np.vstack([Ab, Cc])
            lba, uba = np.r_[lb, f_c], np.r_[ub, np.full(len(Cc), INF)]
            z = pb.qps.solve(H, g, A, lba, uba, lbx, ubx)
            lin = th[1:N] + np.einsum("kix,x->ki", G[1:N], z[:nv])
            ln = np.linalg.norm(lin, axis=1)
            bad = np.flatnonzero(ln > z[nv] * 1.02 + 1e-9) + 1
            if bad.size == 0:
                break
            for k in bad:  # a cutting plane of the ball at the predicted attitude
                planes = self.cuts.setdefault(int(k), [])
                planes.append(lin[k - 1] / ln[k - 1])
                del planes[:-3]
        Az = A @ z
        active = np.flatnonzero((np.abs(Az - lba) < 1e-7) | (np.abs(Az - uba) < 1e-7))
        return z, A, active

    def _end_correction(self, st: dict, new: dict, A: np.ndarray, active: np.ndarray):
        """The least-W-norm change that removes ``new``'s end residual (with ``st``'s end
        Jacobian) and keeps the QP's active rows to first order."""
        nv = self.pb.nv
        Ca = A[active]
        Ca = Ca[Ca[:, nv + 1] == 0][:, :nv]
        Ja = np.vstack([st["J_end"], Ca])
        Z = self._w_solve(Ja.T)
        S = Ja @ Z
        S += 1e-12 * np.trace(S) * np.eye(len(S))
        return Z @ np.linalg.solve(S, np.r_[-new["r_end"], np.zeros(len(Ca))])

    def step(self, st: dict, polish: bool = False) -> tuple[dict, bool, float]:
        """One iteration from ``st``: the new state (``st`` when refused), taken or not, and
        the ratio of actual to predicted merit change."""
        pb = self.pb
        self.iterations += 1
        z, A, active = self._solve(st, polish)
        d, t, te = z[: pb.nv], z[pb.nv], z[pb.nv + 1]
        w_t = 0.0 if polish else 1.0
        merit = self.merit if not polish else self._polish_merit
        phi = merit(st)
        model = (w_t * (st["T"] + st["gT"] @ d + 0.5 * d @ st["HT"] @ d)
                 + self.mu * max(0.0, t - self.Bm))  # fmt: skip
        model += self.mu_e * (0.0 if polish else max(0.0, te - self.end_tol))
        if phi - model <= 1e-9 * max(1.0, abs(phi)):  # nothing left to gain: stationary
            return st, False, math.nan
        for alpha in (1.0, 0.5, 0.25):  # shorter along the step where a pair came too close
            new = pb.evaluate(np.clip(st["x"] + alpha * d, pb.lo, pb.hi))
            ok_floor = pb.floor_ok(st, new)
            if ok_floor:
                break
            pb.watch(new)
        e_lin, end_lin = (1 - alpha) * st["e"] + alpha * t, (1 - alpha) * st["end"] + alpha * te
        model = w_t * (st["T"] + alpha * st["gT"] @ d + 0.5 * alpha**2 * d @ st["HT"] @ d)
        model += self.mu * max(0.0, e_lin - self.Bm)
        model += self.mu_e * ((1 - alpha) * st["end"] if polish
                              else max(0.0, end_lin - self.end_tol))  # fmt: skip
        pred = phi - model
        if ok_floor and new["end"] > self.end_tol:
            corr = pb.evaluate(np.clip(new["x"] + self._end_correction(st, new, A, active),
                                       pb.lo, pb.hi))  # fmt: skip
            if merit(corr) < merit(new) and pb.floor_ok(st, corr):
                new = corr
        ratio = (phi - merit(new)) / pred
        ok = ratio > 0.1 and ok_floor
        import os
        if os.environ.get("DBG"):
            sh = lambda q: float(np.maximum(self.pb.h - 0.001 - q["c"], 0).sum())
            print(f"   dbg alpha {alpha} T {st['T']:.6f}->{new['T']:.6f} e {st['e']:.3e}->{new['e']:.3e} (t {t:.3e}) end {st['end']:.3e}->{new['end']:.3e} (te {te:.3e}) short {sh(st):.3e}->{sh(new):.3e} cmin {st['c'].min():.4f}->{new['c'].min():.4f} h {self.pb.h} pred {pred:.3e} act {phi - merit(new):.3e}")
        pb.watch(new)
        if ok and new["end"] <= max(self.end_tol, 1e-3):
            self.best_e = min(self.best_e, new["e"])
        return (new if ok else st), ok, ratio

    def _polish_merit(self, st: dict) -> float:
        short = float(np.maximum(self.pb.h - 0.001 - st["c"], 0).sum())
        return self.mu * max(0.0, st["e"] - self.Bm) + self.mu_e * st["end"] + self.kappa * short

    def run(self, st: dict, *, iterations: int, optimise: int, deadline: float,
            stall: float = 0.005, log=None) -> tuple[dict, str]:  # fmt: skip
        """Steps until the band and the end are met (at most ``iterations``), then at most
        ``optimise`` more while the time surrogate falls by more than ``stall`` (a share) over
        three taken steps. Returns the state and ``"met"``, ``"iterations"``, ``"time"``,
        ``"stalled"``."""
        recent: list[float] = []
        searched = polished = 0
        while True:
            if self.feasible(st) and (polished >= optimise or time.perf_counter() > deadline):
                return st, "met"
            if not self.feasible(st) and searched >= iterations:
                return st, "iterations"
            if time.perf_counter() > deadline:
                return st, "time"
            was_feasible = self.feasible(st)
            new, ok, ratio = self.step(st)
            if math.isnan(ratio):
                return st, ("met" if was_feasible else "stalled")
            polished += was_feasible
            searched += not was_feasible
            if log:
                log(f"band {searched + polished:3d}: largest {math.degrees(st['e']):7.3f} -> "
                    f"{math.degrees(new['e']):7.3f} deg, end {math.degrees(new['end']):.2e} deg, "
                    f"T {st['T']:.3f} -> {new['T']:.3f}, ratio {ratio:.3f}, rho "
                    f"{self.rho:.3g}, {'taken' if ok else 'refused'}")  # fmt: skip
            if ok:
                if was_feasible and self.feasible(new):
                    recent.append((st["T"] - new["T"]) / st["T"])
                st = new
                if ratio > 0.75:
                    self.rho /= 3
                    self.turn = min(2 * self.turn, math.pi)
                if len(recent) >= 3 and sum(recent[-3:]) < stall:
                    return st, "met"
            else:
                self.rho *= 4
                self.turn /= 2
                if self.rho > 1e12:
                    return st, ("met" if self.feasible(st) else "stalled")

    def polish(self, st: dict, *, tol_rad: float, iterations: int = 8,
               deadline: float = math.inf) -> dict:  # fmt: skip
        """Gauss-Newton steps of least W-norm on the end residual, the band rows held, until
        its largest component is below ``tol_rad``."""
        saved, self.end_tol = self.end_tol, tol_rad
        for _ in range(iterations):
            if st["end"] <= tol_rad or time.perf_counter() > deadline:
                break
            new, ok, _ = self.step(st, polish=True)
            if ok:
                st = new
                self.rho = max(self.rho / 3, 1e-6)
            else:
                self.rho *= 4
        self.end_tol = saved
        return st


# ---- the band, certified between samples ----------------------------------------------------


def _magnus_from(chain: Chain, path, s0, R0, s1) -> np.ndarray:
    """Attitudes at ``s1`` (K,) from ``R0`` (K, 3, 3) at ``s0``: one fourth-order Magnus step
    each (two Gauss points), the numeric momentum map."""
    h = s1 - s0
    mid = (s0 + s1) / 2
    S = np.r_[mid - _G * h, mid + _G * h]
    A = momentum_maps(chain, path(S)).A_omega
    u = np.einsum("kij,kj->ki", A, path(S, 1) * np.r_[h, h][:, None])
    u1, u2 = u[: len(s0)], u[len(s0) :]
    return R0 @ rotvec_to_matrix((u1 + u2) / 2 + _MAGNUS_C * np.cross(u1, u2))


def _attitudes(chain: Chain, path, s: np.ndarray) -> np.ndarray:
    """Attitudes (relative to ``s[0]``) at the increasing ``s``, one Magnus step between each
    two."""
    K = len(s) - 1
    steps = _magnus_from(chain, path, s[:-1], np.broadcast_to(np.eye(3), (K, 3, 3)), s[1:])
    R = np.empty((len(s), 3, 3))
    R[0] = np.eye(3)
    for k in range(K):
        R[k + 1] = R[k] @ steps[k]
    return R


def _angles(R: np.ndarray) -> np.ndarray:
    return np.linalg.norm(matrix_to_rotvec(R), axis=-1)


def certify_band(chain: Chain, path, band_rad: float, *, steps: int = 512,
                 target_rad: float = math.radians(0.05), max_checks: int = 200_000) -> Result:  # fmt: skip
    """Whether the base stays within ``band_rad`` of its start attitude along the whole of
    ``path`` (s ∈ [0, 1]), certified as the clearance is (:mod:`~smsrs_plan.planning.motion_check`).

    The attitude φ after Magnus steps on a grid of ``steps`` intervals, their integration error
    estimated by the same on every second point (the largest difference, added to every φ);
    between two checked points a, b (w apart) ``φ ≤ (φ_a + φ_b + w·Ω)/2``, ``Ω ≥ |ω|`` on the
    interval: ``|ω| ≤ |h|/λ_min(I_sys)`` (``h = H q'``, zero momentum), ``|h|`` within
    ``(|h_a| + |h_b| + w·ḣ)/2`` and λ_min above ``(λ_a + λ_b − w·İ)/2`` (and above the modules'
    own inertias), ``ḣ``, ``İ`` the bounds of
    :func:`~smsrs_plan.model.dynamics.momentum_rate_bounds` with ``|q'|`` bounded as in
    ``check_timed`` and ``|q''| ≤ path.derivative_bound(2)``. Intervals whose bound is not below
    the band by ``min(target_rad, half the margin at their ends)`` are halved.

    Returns ``success``, ``status`` (``certified``, ``exceeded``: a checked point is beyond
    the band, ``unsettled``), ``bound_rad`` (the certified largest excursion), ``sampled_max_rad``
    (the largest checked), ``integration_error_rad``, ``n_checks``."""
    geom = rate_bound_geometry(chain)
    A2 = path.derivative_bound(2)
    s = np.linspace(0.0, 1.0, steps + 1)
    R = _attitudes(chain, path, s)
    err = float(np.max(_angles(np.einsum("kji,kjl->kil", _attitudes(chain, path, s[::2]), R[::2]))))

    def state_at(t):
        j = np.clip(np.searchsorted(s, t, side="right") - 1, 0, steps)
        Rt = R[j].copy()
        inner = t > s[j]
        if inner.any():
            Rt[inner] = _magnus_from(chain, path, s[j[inner]], R[j[inner]], t[inner])
        Q, Qd = path(t), path(t, 1)
        mm = momentum_maps(chain, Q)
        hv = np.linalg.norm(np.einsum("kij,kj->ki", mm.H, Qd), axis=1)
        lam = np.linalg.eigvalsh(mm.inertia_kg_m2)[:, 0]
        return (band_rad - err - _angles(Rt))[:, None], np.column_stack([hv, lam, Qd])

    def drop(ta, tb, va, vb):
        w = tb - ta
        Vk = (va[:, 2:] + vb[:, 2:] + A2[None, :] * w[:, None]) / 2
        h_rate, I_rate = momentum_rate_bounds(geom, Vk, A2)
        lam = np.maximum(geom.inertia_floor_kg_m2, (va[:, 1] + vb[:, 1] - I_rate * w) / 2)
        return (w * (va[:, 0] + vb[:, 0] + h_rate * w) / (2 * lam))[:, None]

    run = _bisect(
        lambda X: X, state_at, s, drop, margin=0.0,
        slack=lambda ends: np.maximum(1e-9, np.minimum(target_rad, ends / 2)),
        min_width=1e-7, max_checks=max_checks,
    )  # fmt: skip
    sampled = band_rad - err - float(np.concatenate([np.ravel(c) for c in run.clearances]).min())
    status = {"collision": "exceeded"}.get(run.status, run.status)
    return Result(
        success=status == "certified", status=status,
        bound_rad=band_rad - run.lower if status == "certified" else math.inf,
        sampled_max_rad=sampled, integration_error_rad=err, n_checks=int(run.n_checks),
    )  # fmt: skip


# ---- the path -------------------------------------------------------------------------------


class HoldPathResult(Result):
    """Result of :func:`hold_attitude_path`.

    - ``success``; ``path`` (the :class:`~.smooth.SplinePath`, None without success),
      ``candidate`` (the last path tried); ``message``
    - ``band``: :func:`certify_band`'s result; ``check``: the clearance's
      (:func:`~.smooth.certify_spline`); ``within_limits``
    - ``attitude_error_deg``: the end attitude's distance from the start, integrated again along
      the path (:func:`~.smooth._independent_end`); ``largest_excursion_deg``: the smallest
      largest excursion the solver reached (on its grid) when it failed
    - ``duration_factor``: the time surrogate; ``iterations``, ``evaluations``, ``qp_calls``,
      ``status``, ``timing_s``
    """


def _base_spline(chain: Chain, q0, q1, waypoints_rad, n_control: int):
    if waypoints_rad is None or len(waypoints_rad) <= 2:
        return _sm.straight_spline(q0, q1, n_control)
    W = np.asarray(waypoints_rad, float)
    return _sm.fitted_spline(W, chain.velocity_max_rad_s, max(n_control, 4 * (len(W) - 1) + 6))


def _fine_end(pb: HoldProblem, x: np.ndarray, grid) -> np.ndarray:
    return attitude_profile(pb.maps, grid, pb.full(x), False)[0][-1]


def hold_attitude_path(
    chain: Chain,
    q_start_rad: np.ndarray,
    q_goal_rad: np.ndarray,
    *,
    band_deg: float = 1.0,
    waypoints_rad: np.ndarray | None = None,
    clearance_margin_m: float = 0.005,
    tol_deg: float = 1e-3,
    n_control: int = 10,
    n_steps: int = 64,
    n_clear: int = 96,
    time_limit_s: float = 60.0,
    compiled: bool | str = "cached",
    qp: str = "daqp",
    log=None,
) -> HoldPathResult:
    """A smooth joint path from ``q_start_rad`` to ``q_goal_rad`` (rad, both kept) near the free
    path (``waypoints_rad``: the straight segment when None or two rows, else the certified
    detour's waypoints) along which the base's attitude stays within ``band_deg`` of its start
    attitude at every s (certified) and ends within ``tol_deg`` of it, certified collision-free
    with ``clearance_margin_m`` (m) with s as its time, inside the joint limits; the method in
    the module docstring. ``n_control`` control points of a straight base path (a detour's fit
    has ``4·segments + 6``), ``n_steps`` Magnus steps, ``n_clear`` clearance samples;
    ``time_limit_s`` bounds the whole; ``compiled`` as :func:`~.smooth.smooth_attitude_path`'s;
    ``qp`` the CasADi ``conic`` plugin of the steps; ``log`` a callable given one line per
    step. Returns a :class:`HoldPathResult`."""
    t0 = time.perf_counter()
    deadline = t0 + float(time_limit_s)
    q0, q1 = np.asarray(q_start_rad, float), np.asarray(q_goal_rad, float)
    band = math.radians(band_deg)
    with threadpool_limits(1, user_api="blas"):  # small matrices: threads only contend
        pb = HoldProblem(
            chain, _base_spline(chain, q0, q1, waypoints_rad, n_control), band_rad=band,
            margin_m=clearance_margin_m, n_steps=n_steps, n_clear=n_clear, buffer_m=0.002,
            compiled=compiled, qp=qp,
        )  # fmt: skip
        st = reactionless(pb, pb.core.x_base.copy(), target_rad=band, deadline=deadline, log=log)
        sqp = BandSQP(pb)
        st, status = sqp.run(pb.evaluate(st["x"]), iterations=60, optimise=25,
                             deadline=deadline, log=log)  # fmt: skip
        result = _finish(pb, sqp, st, status, q0, tol_deg, deadline, log)
    result["timing_s"] = {"total": time.perf_counter() - t0, "qp": pb.qps.seconds}
    return result


def _finish(pb, sqp, st, status, q0, tol_deg, deadline, log) -> HoldPathResult:
    """Polish, certify (more samples where a check fails, a few rounds) and the result."""
    chain, margin = pb.chain, pb.margin
    fine = _sm._Grid(pb.M1, pb.core.degree, 4 * pb.grid.n_steps, 2)
    band = check = None
    err = math.inf
    for _ in range(4):
        if status != "met":
            break
        for _ in range(3):  # defect correction: aim the solver's end where the fine one is off
            st = sqp.polish(st, tol_rad=math.radians(tol_deg) / 20, deadline=deadline)
            R_fine = _fine_end(pb, st["x"], fine)
            err = rotation_angle_deg(R_fine)
            if err <= tol_deg / 2:
                break
            R_coarse = attitude_profile(pb.maps, pb.grid, pb.full(st["x"]), False)[0][-1]
            pb.end_goal = R_fine.T @ R_coarse  # R_fine = R_coarse·Δ: aim the coarse at Δ⁻¹
            st = pb.evaluate(st["x"])
        path = pb.path(st["x"])
        check = _sm.certify_spline(chain, path, clearance_margin_m=margin)
        band = certify_band(chain, path, pb.band)
        if log:
            log(f"certify: end {err:.2g} deg, {check.message}; band {band.status}, bound "
                f"{math.degrees(band.bound_rad):.3f} deg")  # fmt: skip
        if check.success and band.success and err <= tol_deg:
            break
        if not check.success:  # where the clearance dipped between the samples: more samples
            pb.add_clearance_samples(check.s_at_min + np.linspace(-1.0, 1.0, 9) / 192)
            pb.h += 0.001
        if not band.success:  # the band between the solver's samples: a finer grid, less asked
            pb.grid.set_steps(2 * pb.grid.n_steps)
            sqp.Bf *= 0.9
            sqp.cuts.clear()
        st, status = sqp.run(pb.evaluate(st["x"]), iterations=40, optimise=0, deadline=deadline)
    return _result(pb, sqp, st, status, band, check, err, tol_deg)


def _result(pb, sqp, st, status, band, check, err, tol_deg) -> HoldPathResult:
    chain = pb.chain
    path = pb.path(st["x"])
    lo, hi = path.range_rad()
    within = bool(np.all(lo >= chain.q_min_rad) and np.all(hi <= chain.q_max_rad))
    err_independent = math.nan
    ok = bool(status == "met" and band is not None and band.success and check is not None
              and check.success and err <= tol_deg and within)  # fmt: skip
    if ok:
        err_independent = rotation_angle_deg(_sm._independent_end(chain, path))
        ok = err_independent <= 10 * tol_deg
    best = min(sqp.best_e, st["e"])
    if ok:
        message = (
            f"smooth path within {math.degrees(band.bound_rad):.3g} deg of the start attitude "
            f"at every point (certified; {math.degrees(band.sampled_max_rad):.3g} deg at most "
            f"where checked), ending {err:.2g} deg from it, certified collision-free "
            f"({check.message}), inside the joint limits"
        )
    elif status == "met" and check is not None and not check.success:
        message = f"the path holds the band but is not certified collision-free ({check.message})"
    else:
        why = {"time": "the time limit ran out", "stalled": "the iteration stalled"}.get(
            status, "the iterations ran out" if status == "iterations" else "the band is not "
            "certified between the samples"
        )  # fmt: skip
        message = (
            f"no path holds the base within {math.degrees(pb.band):g} deg: the smallest largest "
            f"excursion reached is {math.degrees(best):.3g} deg ({why})"
        )
    return HoldPathResult(
        success=ok, path=path if ok else None, candidate=path, message=message, band=band,
        check=check, within_limits=within, attitude_error_deg=float(err),
        attitude_error_independent_deg=float(err_independent),
        largest_excursion_deg=math.degrees(best), duration_factor=float(st["T"]),
        iterations=sqp.iterations, evaluations=pb.evaluations, qp_calls=pb.qps.calls,
        status=status,
    )  # fmt: skip
