"""The SQP that solves an :class:`~.problem.AttitudeProblem`.

Each step minimises the objective's quadratic model damped by ``ρ W`` under the linearised
equality rows, asking at most ``turn`` of the attitude error at once (a homotopy towards the
goal), the clearance rows in play and the box bounds (:func:`qp_step`); it is taken when the
merit ``w·T + μ‖r‖ + κ·shortfall`` falls by a share of what the model predicts and no sample
comes closer than the margin; a refused step gets the second-order correction, else ρ grows and
the turn asked shrinks. When the time no longer improves, Gauss-Newton steps of least W-norm
finish the attitude alone (the polish). docs/design.md §6 has the reasons.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np

from .problem import AttitudeProblem, Iterate, min_clearance

__all__ = ["SQP", "Status", "StepRecord", "qp_step"]

log = logging.getLogger("smsrs_plan.attitude")

Status = Literal["converged", "time", "iterations", "stalled"]


def qp_step(K, g, J, e, C, f, C_lin, b_lin, x):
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


class StepRecord(NamedTuple):
    """One iteration: whether it polished, |r| (rad) and the time surrogate before and after,
    the smallest sampled clearance after (m), whether the step was taken."""

    polish: bool
    r_before: float
    r_after: float
    T_before: float
    T_after: float
    clearance_min_m: float
    accepted: bool


@dataclass
class _Weights:
    """What the iteration adapts: the damping ρ, the merit's weights μ (attitude) and κ
    (clearance shortfall), the turn asked of the attitude rows (rad)."""

    rho: float
    mu: float
    kappa: float
    turn: float


@dataclass
class _Trial:
    """A step tried from an iterate: the candidate, the model's predicted and the merit's actual
    decrease ratio, whether it is taken, and what the step saw (for the record)."""

    new: Iterate
    ratio: float
    ok: bool
    rows: int
    step_max: float


@dataclass
class _Phase:
    """Optimising the time (and the attitude), or polishing the attitude alone; the time's
    recent decreases decide when to switch."""

    polish: bool
    recent: list[float] = field(default_factory=list)


class SQP:
    """The iteration of the module docstring on ``problem``, its first turn asked ``turn_rad``;
    :meth:`run` may be called again (a polish after the goal moved, more clearance samples),
    counting ``iterations`` and ``evaluations`` and recording every step in ``history``."""

    def __init__(self, problem: AttitudeProblem, *, turn_rad: float):
        self.pb = problem
        self.nv = problem.x_base.size
        eye = np.eye(self.nv)
        self.C_lin = np.vstack([eye, -eye])
        self.b_lin = np.r_[problem.lo, -problem.hi]
        self.turn0 = turn_rad
        self.evaluations = 0
        self.iterations = 0
        self.history: list[StepRecord] = []

    def _evaluate(self, x: np.ndarray) -> Iterate:
        self.evaluations += 1
        return self.pb.evaluate(x)

    def _merit(self, it: Iterate, w_t: float, wts: _Weights) -> float:
        return w_t * it.T + wts.mu * it.r_norm + wts.kappa * self.pb.clearance.shortfall(it.c)

    def run(
        self, x: np.ndarray, *, tol_rad: float, optimise: bool, max_iterations: int,
        deadline: float,
    ) -> tuple[Iterate, Status]:  # fmt: skip
        """Iterate from x until the attitude is within ``tol_rad`` and every sample keeps
        margin + buffer (``"converged"``), the ``deadline`` (perf_counter) passes (``"time"``),
        ``max_iterations`` are spent or the turn asked vanishes (``"stalled"``); with
        ``optimise`` False, the polish alone. Returns the last iterate and the status."""
        pb = self.pb
        it = self._evaluate(x)
        rho = 0.1 * float(np.max(np.diag(it.HT))) / float(np.max(np.diag(pb.W)))
        wts = _Weights(rho=rho, mu=10.0, kappa=1e4, turn=self.turn0)
        phase = _Phase(polish=not optimise)
        status: Status = "iterations"
        for _ in range(max_iterations):
            if it.r_norm <= tol_rad and min_clearance(it.c) >= pb.clearance.h - 1e-6:
                status = "converged"
                break
            if time.perf_counter() > deadline:
                status = "time"
                break
            self.iterations += 1
            trial = self._try(it, wts, phase.polish, tol_rad)
            self._record(it, trial, wts, phase.polish)
            if trial.ok:
                self._advance(it, trial.new, phase)
                it = trial.new
                if trial.ratio > 0.75:
                    wts.rho /= 3
                    wts.turn = min(2 * wts.turn, math.pi)
            else:
                wts.rho *= 4
                wts.turn /= 2
                if wts.turn < 1e-10:
                    status = "stalled"
                    break
        return it, status

    @staticmethod
    def _advance(it: Iterate, new: Iterate, phase: _Phase) -> None:
        """After a taken step: polish once the time no longer improves (or the budget of this
        phase is spent) and the attitude is nearly met."""
        if phase.polish:
            return
        phase.recent.append(it.T - new.T)
        stalled = len(phase.recent) >= 3 and sum(phase.recent[-3:]) < 3e-3 * new.T
        if new.r_norm < 1e-3 and (stalled or len(phase.recent) > 60):
            phase.polish = True

    def _try(self, it: Iterate, wts: _Weights, polish: bool, tol_rad: float) -> _Trial:
        """One step from ``it``: the QP, the merit's weights raised to its multipliers, the
        candidate and, when it is refused, the second-order correction."""
        pb, rows = self.pb, self.pb.clearance
        nr, c = it.r_norm, it.c
        beta = min(1.0, wts.turn / nr) if nr > 0 else 1.0
        w_t = 0.0 if polish else 1.0
        rows.watch(c, rows.band)
        C, f = rows.rows(c, it.Gc)
        Kmat = w_t * it.HT + wts.rho * pb.W if not polish else pb.W
        d, eta, mu_c = qp_step(Kmat, w_t * it.gT, it.J, -beta * it.r, C, f, self.C_lin,
                               self.b_lin, it.x)  # fmt: skip
        wts.mu = max(wts.mu, 1.5 * float(np.abs(eta).max()))
        if mu_c.size:
            wts.kappa = max(wts.kappa, 1.5 * float(mu_c.max()))
        V = rows.shortfall(c)
        V_lin = V - float(np.maximum(f, 0).sum()) + float(np.maximum(f - C @ d, 0).sum())
        pred = (
            -w_t * (it.gT @ d + 0.5 * d @ it.HT @ d) + wts.mu * beta * nr + wts.kappa * (V - V_lin)
        )
        phi = self._merit(it, w_t, wts)
        floor = min(rows.margin, min_clearance(c))  # no sample may come closer than this
        new = self._evaluate(np.clip(it.x + d, pb.lo, pb.hi))
        ratio = (phi - self._merit(new, w_t, wts)) / pred if pred > 0 else -1.0
        ok = ratio > 0.05 and min_clearance(new.c) >= floor
        if not ok and pred > 0 and min_clearance(new.c) >= floor and new.r_norm > tol_rad:
            # second-order correction: the attitude the step's linearisation missed, removed by
            # a least-norm step with the same Jacobian (the Maratos effect)
            d_c, _, _ = qp_step(pb.W, np.zeros(self.nv), it.J, -new.r, C, f - C @ d,
                                self.C_lin, self.b_lin, new.x)  # fmt: skip
            soc = self._evaluate(np.clip(new.x + d_c, pb.lo, pb.hi))
            ratio_soc = (phi - self._merit(soc, w_t, wts)) / pred
            if ratio_soc > 0.05 and min_clearance(soc.c) >= floor:
                new, ratio, ok = soc, ratio_soc, True
        rows.watch(new.c, rows.band / 2)
        return _Trial(new, ratio, ok, len(f), float(np.abs(d).max()))

    def _record(self, it: Iterate, trial: _Trial, wts: _Weights, polish: bool) -> None:
        new = trial.new
        cmin = min_clearance(new.c)
        if log.isEnabledFor(logging.DEBUG):
            log.debug(
                f"{'polish' if polish else 'opt':6s} |r| {math.degrees(it.r_norm):10.4g} -> "
                f"{math.degrees(new.r_norm):10.4g} deg T {it.T:.4f} -> {new.T:.4f} cmin "
                f"{cmin * 1e3:7.2f} mm rows {trial.rows:4d} turn {math.degrees(wts.turn):6.2f} "
                f"rho {wts.rho:.2g} ratio {trial.ratio:.3f} step {trial.step_max:.3g} "
                f"{'ok' if trial.ok else 'rejected'}"
            )
        self.history.append(StepRecord(polish, it.r_norm, new.r_norm, it.T, new.T, cmin, trial.ok))
