"""The SQP that solves an :class:`~.problem.AttitudeProblem`.

Each step minimises the objective's quadratic model damped by ``ρ W`` under the linearised
equality rows, asking at most ``turn`` of the attitude error at once (a homotopy towards the
goal), the clearance rows in play and the box bounds (:func:`qp_step`: DAQP through CasADi's
``conic``; where the clearance rows admit no δ, their elastic form with the merit's weight,
and a step whose attitude rows cannot hold is refused); it is taken when the
merit ``w·T + μ‖r‖ + κ·shortfall`` falls by a share of what the model predicts and no sample
comes closer than the margin; a refused step gets the second-order correction, else ρ grows and
the turn asked shrinks. When the time no longer improves, Gauss-Newton steps of least W-norm
finish the attitude alone (the polish). docs/design.md §6 has the reasons.
"""

from __future__ import annotations

import functools
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal, NamedTuple, Protocol

import casadi as ca
import numpy as np

from .problem import AttitudeProblem, Iterate, min_clearance

__all__ = ["AttitudeSolver", "QPStep", "SQP", "Status", "StepRecord", "qp_step"]

log = logging.getLogger("smsrs_plan.attitude")

Status = Literal["converged", "time", "iterations", "stalled"]


class QPStep(NamedTuple):
    """The answer of a QP step: δ, the multipliers of the equality rows and of the rows C
    (non-negative), and the violation of a row the solver accepts as met (its tolerance)."""

    d: np.ndarray
    eta: np.ndarray
    mu: np.ndarray
    tol: float = 0.0


QPSolve = Callable[..., "QPStep | None"]


@functools.lru_cache(maxsize=64)
def _conic(nv: int, rows: int) -> ca.Function:
    """CasADi's DAQP (a dual active-set QP solver for dense problems) for ``nv`` variables and
    ``rows`` general rows."""
    shapes = {"h": ca.Sparsity.dense(nv, nv), "a": ca.Sparsity.dense(rows, nv)}
    options: dict[str, Any] = {"daqp": {"primal_tol": _QP_TOL}, "error_on_fail": False}
    return ca.conic("attitude_qp", "daqp", shapes, options)


_QP_TOL = 1e-9  # a row's violation DAQP accepts (m of clearance, rad of attitude or bound)


def qp_step(K, g, J, e, C, f, lo, hi, x, penalty: float = 0.0) -> QPStep | None:
    """min ½δᵀKδ + gᵀδ  s.t.  Jδ = e,  Cδ ≥ f,  lo ≤ x + δ ≤ hi (K positive definite), by
    DAQP through CasADi's ``conic``. When the rows C admit no δ and ``penalty`` > 0, their
    elastic form: ``Cδ + σ ≥ f``, σ ≥ 0, ``penalty·Σσ`` added (the merit's weight of the
    clearance shortfall); None when even that fails (the attitude rows cannot hold)."""
    step = _daqp(K, g, J, e, C, f, lo - x, hi - x)
    if step is not None or not (penalty > 0 and len(C)):
        return step
    nv, nr = len(g), len(C)
    K_e = np.block([[K, np.zeros((nv, nr))], [np.zeros((nr, nv)), _SLACK_CURVATURE * np.eye(nr)]])
    J_e, C_e = np.hstack([J, np.zeros((len(J), nr))]), np.hstack([C, np.eye(nr)])
    lo_e, hi_e = np.r_[lo - x, np.zeros(nr)], np.r_[hi - x, np.full(nr, np.inf)]
    step = _daqp(K_e, np.r_[g, np.full(nr, penalty)], J_e, e, C_e, f, lo_e, hi_e)
    return None if step is None else QPStep(step.d[:nv], step.eta, step.mu, step.tol)


_SLACK_CURVATURE = 1e-9  # keeps the elastic QP strictly convex, as DAQP needs


def _daqp(K, g, J, e, C, f, lbx, ubx) -> QPStep | None:
    """The QP with its objective divided by K's largest diagonal entry (the same minimiser; the
    damped Hessian reaches 1e17 on a motion of nearly no length), multipliers scaled back."""
    A = np.vstack([J, C])
    S = _conic(len(g), len(A))
    scale = float(np.max(np.diag(K)))
    sol = S(h=K / scale, g=g / scale, a=A, lba=np.r_[e, f],
            uba=np.r_[e, np.full(len(f), np.inf)], lbx=lbx, ubx=ubx)  # fmt: skip
    if not S.stats()["success"]:
        return None
    lam = scale * np.asarray(sol["lam_a"]).ravel()  # CasADi's sign: negative at a lower bound
    d = np.asarray(sol["x"]).ravel()
    return QPStep(d, lam[: len(e)], np.maximum(-lam[len(e) :], 0.0), _QP_TOL)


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


class AttitudeSolver(Protocol):
    """What the entry needs of a solver of an :class:`~.problem.AttitudeProblem` (built as
    ``solver(problem, turn_rad=...)``): :meth:`SQP.run`, and its counters and record."""

    iterations: int
    evaluations: int
    history: list

    def run(
        self, x: np.ndarray, *, tol_rad: float, optimise: bool, max_iterations: int,
        deadline: float,
    ) -> tuple[Iterate, Status]: ...  # fmt: skip


class SQP:
    """The iteration of the module docstring on ``problem``, its first turn asked ``turn_rad``;
    :meth:`run` may be called again (a polish after the goal moved, more clearance samples),
    counting ``iterations`` and ``evaluations`` and recording every step in ``history``."""

    def __init__(self, problem: AttitudeProblem, *, turn_rad: float, qp: QPSolve = qp_step):
        self.pb = problem
        self.nv = problem.x_base.size
        self.qp = qp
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
        step = self.qp(Kmat, w_t * it.gT, it.J, -beta * it.r, C, f, pb.lo, pb.hi, it.x, wts.kappa)
        if step is None:  # the linearised rows admit no step: refused, as a poor one is
            return _Trial(it, -1.0, False, len(f), math.nan)
        d, eta, mu_c, tol = step
        wts.mu = max(wts.mu, 1.5 * float(np.abs(eta).max()))
        if mu_c.size:
            wts.kappa = max(wts.kappa, 1.5 * float(mu_c.max()))
        V = rows.shortfall(c)
        V_lin = V - float(np.maximum(f, 0).sum()) + float(np.maximum(f - C @ d - tol, 0).sum())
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
            new, ratio, ok = self._second_order(it, new, ratio, C, f - C @ d, phi, pred, floor,
                                                w_t, wts)  # fmt: skip
        rows.watch(new.c, rows.band / 2)
        return _Trial(new, ratio, ok, len(f), float(np.abs(d).max()))

    def _second_order(self, it, new, ratio, C, f, phi, pred, floor, w_t, wts):
        """The candidate after the second-order correction, if the merit takes it: else
        ``new`` as it was (and not taken)."""
        pb = self.pb
        step = self.qp(pb.W, np.zeros(self.nv), it.J, -new.r, C, f, pb.lo, pb.hi, new.x, wts.kappa)
        if step is None:
            return new, ratio, False
        soc = self._evaluate(np.clip(new.x + step.d, pb.lo, pb.hi))
        ratio_soc = (phi - self._merit(soc, w_t, wts)) / pred
        if ratio_soc > 0.05 and min_clearance(soc.c) >= floor:
            return soc, ratio_soc, True
        return new, ratio, False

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
