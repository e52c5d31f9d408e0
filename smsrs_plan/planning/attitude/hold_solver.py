"""The solvers of a :class:`~.problem.HoldProblem`: each step a QP of CasADi's ``conic`` (DAQP,
a dual active-set solver for small dense problems).

- :func:`reactionless`: Levenberg-Marquardt on the base's rates (least squares of
  :func:`~.magnus.rates_along`), the clearance rows and the joint limits as the QP's
  constraints, until every attitude along the way is within the band: the path finds the
  reaction null space and the loops it needs to reach the goal through it.
- :class:`BandSQP`: an ℓ∞-penalty SQP (Fletcher's Sℓ∞QP) on the time surrogate. The largest
  attitude along the way is a variable ``t`` of the QP with the penalty ``μ·t``, bounded below
  by the solver's band; each attitude's norm is linearised along its direction, and along
  cutting planes that a step's own prediction adds and later steps keep; the end attitude's
  components within ``t_e`` (penalty ``μ_e·t_e``). After each trial step, a second-order
  correction of the end (least W-norm, keeping the QP's active rows to first order); a step
  whose trial brings a pair within the margin is tried at half and a quarter of its length.
  The merit counts an excursion only beyond a share of the band a little above the solver's
  (and the clearance only 1 mm below its rows), so the linearisation's error is no reason to
  refuse a step.

docs/design.md (§6, ``--base-attitude hold``) has the reasons and the measurements.
"""

from __future__ import annotations

import logging
import math
import time

import casadi as ca
import numpy as np

from ...model.kinematics import PointCall
from .problem import HoldIterate, HoldProblem, min_clearance

__all__ = ["BandSQP", "QPS", "QPs", "reactionless"]

log = logging.getLogger("smsrs_plan.attitude")

INF = 1e20  # CasADi's conic takes ±inf as "no bound"; a finite stand-in keeps the rows dense
QPS = "daqp"  # the conic plugin of every step
TURN_RAD = math.radians(10)  # the first fall the band SQP asks of an excursion


class _DenseQP:
    """min ½ zᵀHz + gᵀz s.t. lba ≤ A z ≤ uba, lbx ≤ z ≤ ubx: ``casadi.conic`` of dense
    matrices, called through its buffer (no conversion of the matrices)."""

    def __init__(self, solver: str, nz: int, nc: int):
        sp = {"h": ca.Sparsity.dense(nz, nz), "a": ca.Sparsity.dense(nc, nz)}
        self.f = ca.conic("hold_step", solver, sp, {"error_on_fail": False})
        self.names = self.f.name_in()
        self.call = PointCall(self.f)
        self.i_x = self.f.name_out().index("x")

    def __call__(self, H, g, A, lba, uba, lbx, ubx) -> np.ndarray:
        vals = {"h": H.T, "g": g, "a": A.T, "lba": lba, "uba": uba, "lbx": lbx, "ubx": ubx}
        args = [vals[k] if k in vals else np.zeros(self.f.nnz_in(k)) for k in self.names]
        return self.call(*args)[self.i_x]


class QPs:
    """The dense QPs of one solver, one per size (rows padded to a power of two, at least 32,
    so that few sizes are built); ``calls`` and ``seconds`` count them."""

    def __init__(self, solver: str = QPS):
        self.solver = solver
        self.cache: dict = {}
        self.calls = 0
        self.seconds = 0.0

    def solve(self, H, g, A, lba, uba, lbx, ubx) -> np.ndarray:
        nz, nc = H.shape[0], A.shape[0]
        size = max(32, 1 << max(nc - 1, 0).bit_length())
        if size > nc:
            A = np.vstack([A, np.zeros((size - nc, nz))])
            lba = np.r_[lba, np.full(size - nc, -INF)]
            uba = np.r_[uba, np.full(size - nc, INF)]
        if (nz, size) not in self.cache:
            self.cache[nz, size] = _DenseQP(self.solver, nz, size)
        t = time.perf_counter()
        z = self.cache[nz, size](H, g, A, lba, uba, lbx, ubx)
        self.seconds += time.perf_counter() - t
        self.calls += 1
        return z


# ---- phase 1: reactionless --------------------------------------------------------------------


def reactionless(pb: HoldProblem, qps: QPs, x: np.ndarray, *, target_rad: float,
                 iterations: int = 60, rho0: float = 0.1,
                 deadline: float = math.inf) -> HoldIterate:  # fmt: skip
    """Levenberg-Marquardt on Σ|u|² (the base's rates), each step a QP with the clearance rows
    (within 10 cm: the first steps are long) and the joint limits; a step that brings a pair
    closer than the margin is tried at half and a quarter of its length. Until every attitude
    is below ``target_rad``, the iterations or the deadline run out, or the damping grows past
    use. Returns the last iterate taken."""
    scale = math.sqrt(pb.grid.n_steps / 2)  # u ~ ω·h: Σ|u|² ~ the mean of |ω|² over s
    it = pb.rates(x)
    r, J = it.u.ravel() * scale, it.Ju * scale
    rho = rho0 * float(np.trace(J.T @ J)) / float(np.trace(pb.W))
    for k in range(iterations):
        if max(it.e, it.end) < target_rad or time.perf_counter() > deadline or rho > 1e12:
            break
        JtJ, g = J.T @ J, J.T @ r
        C, f = pb.rows(it, band_m=0.1)
        d = qps.solve(JtJ + rho * pb.W, g, C, f, np.full(len(f), INF), pb.lo - it.x,
                      pb.hi - it.x)  # fmt: skip
        for alpha in (1.0, 0.5, 0.25):
            new = pb.rates(np.clip(it.x + alpha * d, pb.lo, pb.hi))
            if pb.floor_ok(it, new):
                break
            pb.clearance.watch(new.c, pb.clearance.band / 2)
        rn, Jn = new.u.ravel() * scale, new.Ju * scale
        pred = -(alpha * g @ d + 0.5 * alpha**2 * d @ JtJ @ d)
        ratio = (r @ r - rn @ rn) / (2 * pred) if pred > 0 else -1.0
        ok = ratio > 0.05 and pb.floor_ok(it, new)
        pb.clearance.watch(new.c, pb.clearance.band / 2)
        log.debug("reactionless %d: largest %.3f -> %.3f deg, ratio %.3f, rho %.3g, %s", k,
                  math.degrees(it.e), math.degrees(new.e), ratio, rho, "taken" if ok else "refused")  # fmt: skip
        if ok:
            it, r, J = new, rn, Jn
            rho *= 0.3 if ratio > 0.75 and alpha == 1.0 else (1.0 if ratio > 0.25 else 2.0)
        else:
            rho *= 4
    return it


# ---- phase 2: the band ------------------------------------------------------------------------


class BandSQP:
    """Sℓ∞QP on the time surrogate with the band and the end attitude (module docstring).

    ``frac``: the band the QP asks for (a share of the problem's); ``merit_frac``: beyond which
    an excursion counts in the merit; ``end_tol_rad``: the end's tolerance while the time is
    optimised (the polish goes on below it); ``mu``, ``mu_end``: the penalties of the largest
    excursion and of the end's (per rad); ``kappa``: of the clearance shortfall (per m);
    ``rho``: the damping's start; ``turn_rad``: the most an excursion is asked to fall at once
    (doubled when the model predicts well, halved when a step is refused)."""

    def __init__(self, pb: HoldProblem, qps: QPs, *, frac=0.8, merit_frac=0.85,
                 end_tol_rad=3.5e-5, mu=100.0, mu_end=1000.0, kappa=1e4, rho=3000.0,
                 turn_rad=TURN_RAD):  # fmt: skip
        from scipy.linalg import cho_factor, cho_solve  # noqa: PLC0415 (only when a path is solved)

        self.pb, self.qps = pb, qps
        self.Bf, self.Bm = pb.band * frac, pb.band * merit_frac
        self.end_tol = end_tol_rad
        self.mu, self.mu_e, self.kappa = mu, mu_end, kappa
        self.rho, self.turn = rho, turn_rad
        factor = cho_factor(pb.W)
        self._w_solve = lambda Y: cho_solve(factor, Y)
        self.cuts: dict[int, list[np.ndarray]] = {}
        self.iterations = 0
        self.best_e = math.inf

    def _shortfall(self, it: HoldIterate) -> float:
        return float(np.maximum(self.pb.clearance.h - 0.001 - it.c, 0.0).sum())

    def merit(self, it: HoldIterate, polish: bool = False) -> float:
        """``T + μ·(e − B_m)⁺ + μ_e·(end − tol)⁺ + κ·shortfall``; polishing, the end counts whole
        and the time not at all."""
        end = self.mu_e * (it.end if polish else max(0.0, it.end - self.end_tol))
        return ((0.0 if polish else it.T) + self.mu * max(0.0, it.e - self.Bm) + end
                + self.kappa * self._shortfall(it))  # fmt: skip

    def feasible(self, it: HoldIterate) -> bool:
        """The band and the end met, no clearance sample within the margin."""
        return bool(it.e <= self.Bm and it.end <= self.end_tol
                    and min_clearance(it.c) >= self.pb.clearance.margin)  # fmt: skip

    def _band_rows(self, it: HoldIterate, polish: bool):
        """``[n·G_k, −1, 0] z ≤ −n·θ_k`` for the attitudes along the way (every one above 0.3 of
        the largest along its direction, and the cutting planes kept); the end's components
        within ``t_e`` (``|r_end + J_end δ|∞ ≤ t_e``: a tangent alone lets the end turn
        sideways), or, polishing, ``J_end δ = −r_end``. Returns A, lba, uba."""
        th, G, nrm = it.th, it.G, it.nrm
        big = np.flatnonzero(nrm[:-1] > 0.3 * max(it.e, self.Bf))
        ks = np.array(list(big) + [k for k, planes in self.cuts.items() for _ in planes], int)
        D = np.array([th[k] / nrm[k] for k in big]
                     + [p for planes in self.cuts.values() for p in planes]).reshape(-1, 3)  # fmt: skip
        A = np.hstack([np.einsum("ki,kix->kx", D, G[ks]), -np.ones((len(ks), 1)),
                       np.zeros((len(ks), 1))])  # fmt: skip
        lba, uba = np.full(len(ks), -INF), -np.einsum("ki,ki->k", D, th[ks])
        Je, r = it.J_end, it.r_end
        if polish:
            A = np.vstack([A, np.hstack([Je, np.zeros((3, 2))])])
            return A, np.r_[lba, -r], np.r_[uba, -r]
        A = np.vstack([A, np.hstack([Je, np.zeros((3, 1)), -np.ones((3, 1))]),
                       np.hstack([Je, np.zeros((3, 1)), np.ones((3, 1))])])  # fmt: skip
        return A, np.r_[lba, np.full(3, -INF), -r], np.r_[uba, -r, np.full(3, INF)]

    def _solve(self, it: HoldIterate, polish: bool):
        """The QP's step z = (δ, t, t_e), its rows and which are active; cutting planes are
        added (and kept) where the step's predicted attitude leaves t (at most four rounds)."""
        pb, nv = self.pb, self.pb.x_base.size
        H = np.zeros((nv + 2, nv + 2))
        H[:nv, :nv] = self.rho * pb.W + (0.0 if polish else it.HT)
        H[nv, nv] = H[nv + 1, nv + 1] = 1e-3
        g = np.r_[np.zeros(nv) if polish else it.gT, self.mu, self.mu_e]
        t_lo = self.Bm if polish else max(self.Bf, it.e - self.turn)
        lbx = np.r_[pb.lo - it.x, t_lo, max(0.0, it.end - self.turn)]
        ubx = np.r_[pb.hi - it.x, self.Bm if polish else INF, INF]
        C, f = pb.rows(it, band_m=pb.clearance.band)
        Cc = np.hstack([C, np.zeros((len(C), 2))])
        for _ in range(4):
            Ab, lb, ub = self._band_rows(it, polish)
            A = np.vstack([Ab, Cc])
            lba, uba = np.r_[lb, f], np.r_[ub, np.full(len(Cc), INF)]
            z = self.qps.solve(H, g, A, lba, uba, lbx, ubx)
            lin = it.th[:-1] + np.einsum("kix,x->ki", it.G[:-1], z[:nv])
            ln = np.linalg.norm(lin, axis=1)
            bad = np.flatnonzero(ln > z[nv] * 1.02 + 1e-9)
            if bad.size == 0:
                break
            for k in bad:  # a cutting plane of the ball at the predicted attitude
                planes = self.cuts.setdefault(int(k), [])
                planes.append(lin[k] / ln[k])
                del planes[:-3]
        Az = A @ z
        active = np.flatnonzero((np.abs(Az - lba) < 1e-7) | (np.abs(Az - uba) < 1e-7))
        return z, A, active

    def _end_correction(self, it: HoldIterate, new: HoldIterate, A, active) -> np.ndarray:
        """The least-W-norm change that removes ``new``'s end residual (with ``it``'s end
        Jacobian) and keeps the QP's active rows to first order."""
        nv = self.pb.x_base.size
        Ca = A[active]
        Ca = Ca[Ca[:, nv + 1] == 0][:, :nv]
        Ja = np.vstack([it.J_end, Ca])
        Z = self._w_solve(Ja.T)
        S = Ja @ Z
        S += 1e-12 * np.trace(S) * np.eye(len(S))
        return Z @ np.linalg.solve(S, np.r_[-new.r_end, np.zeros(len(Ca))])

    def _model(self, it: HoldIterate, d, t, te, alpha: float, polish: bool) -> float:
        """The merit the QP's model predicts along ``alpha`` of its step."""
        T = 0.0 if polish else it.T + alpha * it.gT @ d + 0.5 * alpha**2 * d @ it.HT @ d
        e_lin = (1 - alpha) * it.e + alpha * t
        end = (1 - alpha) * it.end if polish else max(0.0, (1 - alpha) * it.end + alpha * te
                                                      - self.end_tol)  # fmt: skip
        return T + self.mu * max(0.0, e_lin - self.Bm) + self.mu_e * end

    def step(self, it: HoldIterate, polish: bool = False) -> tuple[HoldIterate, bool, float]:
        """One iteration from ``it``: the new iterate (``it`` when refused), taken or not, and
        the ratio of the merit's actual to predicted fall (NaN: nothing left to gain)."""
        pb = self.pb
        self.iterations += 1
        z, A, active = self._solve(it, polish)
        nv = pb.x_base.size
        d, t, te = z[:nv], z[nv], z[nv + 1]
        phi = self.merit(it, polish)
        if phi - self._model(it, d, t, te, 1.0, polish) <= 1e-9 * max(1.0, abs(phi)):
            return it, False, math.nan
        for alpha in (1.0, 0.5, 0.25):
            new = pb.evaluate(np.clip(it.x + alpha * d, pb.lo, pb.hi))
            if pb.floor_ok(it, new):
                break
            pb.clearance.watch(new.c, pb.clearance.band / 2)
        ok_floor = pb.floor_ok(it, new)
        pred = phi - self._model(it, d, t, te, alpha, polish)
        if ok_floor and new.end > self.end_tol:
            corr = pb.evaluate(np.clip(new.x + self._end_correction(it, new, A, active),
                                       pb.lo, pb.hi))  # fmt: skip
            if self.merit(corr, polish) < self.merit(new, polish) and pb.floor_ok(it, corr):
                new = corr
        ratio = (phi - self.merit(new, polish)) / pred
        ok = ratio > 0.1 and ok_floor
        pb.clearance.watch(new.c, pb.clearance.band / 2)
        if ok and new.end <= max(self.end_tol, 1e-3):
            self.best_e = min(self.best_e, new.e)
        return (new if ok else it), ok, ratio

    def run(self, it: HoldIterate, *, iterations: int, optimise: int, deadline: float,
            stall: float = 0.005) -> tuple[HoldIterate, str]:  # fmt: skip
        """Steps until the band and the end are met (at most ``iterations``), then at most
        ``optimise`` more while the time surrogate falls by more than ``stall`` (a share) over
        three taken steps. Returns the iterate and ``"met"``, ``"iterations"``, ``"time"`` or
        ``"stalled"``."""
        recent: list[float] = []
        searched = optimised = 0
        while True:
            feasible = self.feasible(it)
            if feasible and (optimised >= optimise or time.perf_counter() > deadline):
                return it, "met"
            if not feasible and searched >= iterations:
                return it, "iterations"
            if time.perf_counter() > deadline:
                return it, "time"
            new, ok, ratio = self.step(it)
            optimised += feasible
            searched += not feasible
            if math.isnan(ratio):
                return it, ("met" if feasible else "stalled")
            log.debug("band %d: largest %.3f -> %.3f deg, end %.2e deg, T %.3f -> %.3f, ratio "
                      "%.3f, rho %.3g, %s", searched + optimised, math.degrees(it.e),
                      math.degrees(new.e), math.degrees(new.end), it.T, new.T, ratio, self.rho,
                      "taken" if ok else "refused")  # fmt: skip
            if ok:
                if feasible and self.feasible(new):
                    recent.append((it.T - new.T) / it.T)
                it = new
                if ratio > 0.75:
                    self.rho /= 3
                    self.turn = min(2 * self.turn, math.pi)
                if len(recent) >= 3 and sum(recent[-3:]) < stall:
                    return it, "met"
            else:
                self.rho *= 4
                self.turn /= 2
                if self.rho > 1e12:
                    return it, ("met" if feasible else "stalled")

    def polish(self, it: HoldIterate, *, tol_rad: float, iterations: int = 8,
               deadline: float = math.inf) -> HoldIterate:  # fmt: skip
        """Gauss-Newton steps of least W-norm on the end residual, the band rows held, until
        its largest component is below ``tol_rad``."""
        saved, self.end_tol = self.end_tol, tol_rad
        for _ in range(iterations):
            if it.end <= tol_rad or time.perf_counter() > deadline:
                break
            new, ok, _ = self.step(it, polish=True)
            if ok:
                it = new
                self.rho = max(self.rho / 3, 1e-6)
            else:
                self.rho *= 4
        self.end_tol = saved
        return it
